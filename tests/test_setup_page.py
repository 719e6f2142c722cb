"""The set-up page: one table of what each controller of a comparison is."""
from analysis.experiments.compare import Comparison, Row
from reports.pages.setup import SETUP_HEADER, setup_page


def test_the_setup_page_is_one_table_of_rate_measurements_knowledge_and_estimator():
    rows = (Row("paper", "PID", True, "balanced", controller_dt=0.01, measures="theta"),
            Row("20 Hz", "PID", True, "balanced", controller_dt=0.05, measures="theta"),
            Row("paper", "MPC", True, "balanced", controller_dt=0.01, measures="full state"),
            Row("20 Hz", "MPC", True, "balanced", controller_dt=0.05, measures="full state"),
            Row("encoders", "MPC", True, "balanced", controller_dt=0.01, estimator="EKF",
                measures="x, theta (encoders)"))
    cmp = Comparison(scenarios=(), controllers=("PID", "MPC"), rows=rows, trajectories={})
    pages = setup_page(cmp)
    assert len(pages) == 1
    text = " ".join(t.get_text() for t in pages[0].texts)
    for title in SETUP_HEADER:
        assert title.split()[0] in text
    # the MPC: 100 Hz but 20 Hz in the 20 Hz scenario, the EKF in front of it on encoders,
    # the nonlinear model, the friction model and the force limit known; the PID none of them
    assert "100 Hz; 20 Hz on 20 Hz" in text
    assert "EKF on encoders" in text and "nonlinear" in text
    assert text.count("knows") == 2 and "theta" in text


def test_the_scenario_overview_states_every_delay_of_the_measurement_and_the_command():
    from analysis.scenarios.scenario import Scenario
    from reports.pages.comparison import _overview_table

    plain = Scenario(name="plain")
    late = Scenario(name="late", compute_delay=0.005)
    stale = Scenario(name="stale", delay=0.02)
    header, rows, note = _overview_table((plain, late, stale))
    k = header.index("delays")
    assert [r[k] for r in rows] == ["-", "command 0.005 s", "measurement 0.02 s"]
    assert "latency" in note
    # no delay anywhere: no column of dashes, and the note says so
    header, rows, note = _overview_table((plain,))
    assert "delays" not in header and len(rows[0]) == len(header)
    assert note.endswith("no scenario has a delay")


def test_a_scenario_on_a_plant_file_names_the_file_not_its_folder(tmp_path):
    """``cartpole report --params FOLDER/rig.toml``: the overview's plant is ``rig.toml``
    (a report names no machine's folders); a preset and its overrides read as before."""
    from analysis.scenarios.scenario import Scenario, on_plant
    from plant import CTMS
    from reports.pages.comparison import _overview_table

    CTMS.to_toml(tmp_path / "rig.toml")
    moved = on_plant((Scenario(name="paper"),), tmp_path / "rig.toml")
    kept = Scenario(name="CTMS", preset="ctms", params={"force_limit": 10.0})
    header, rows, _ = _overview_table(moved + (kept,))
    k = header.index("plant")
    assert [r[k] for r in rows] == ["rig.toml", "ctms (force_limit=10)"]
