"""plant.storage: atomic writing with the umask, TOML, the cache folder and hashes."""
import hashlib
import math
import os
import stat
import tomllib
from pathlib import Path

import pytest

from plant import PAPER, PlantParams
from plant.storage import (atomic_write_bytes, atomic_write_text, atomic_writer, cache_dir,
                           deferred_interrupts, digest, interrupt, read_toml, toml_document,
                           toml_value)


def _mode(p) -> int:
    return stat.S_IMODE(Path(p).stat().st_mode)


@pytest.fixture
def umask027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def test_files_get_the_umask_mode_and_folders_are_created(tmp_path, umask027):
    text = atomic_write_text(tmp_path / "a" / "b" / "t.txt", "héllo\n")
    assert text.read_text(encoding="utf-8") == "héllo\n" and _mode(text) == 0o640
    lib = atomic_writer(tmp_path / "x.so", lambda tmp: Path(tmp).write_bytes(b"\0"),
                        mode=0o755)
    assert _mode(lib) == 0o750
    plant_file = PAPER.to_toml(tmp_path / "p.toml")
    assert _mode(plant_file) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "p.toml", "x.so"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "r.json"
    atomic_write_bytes(target, b"old")

    def fail(tmp):
        Path(tmp).write_bytes(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_writer(target, fail)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_an_interrupt_inside_the_critical_block_is_raised_when_it_ends():
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            interrupt(KeyboardInterrupt())
            reached = True               # deferred: the block runs to its end
    assert reached
    with pytest.raises(KeyboardInterrupt):
        interrupt(KeyboardInterrupt())   # outside the block: raised at once


@pytest.mark.parametrize("value", [True, False, 0, -7, 2 ** 62, 0.1, 1e-5, -0.0, 1e300,
                                   math.inf, -math.inf, "plain", 'quote " and \\ slash',
                                   "tab\tnew\nline", "del\x7fbell\x07", "ünïcode",
                                   [1.5, 2.5], (), ["a", [1, 2]]])
def test_toml_value_reads_back_to_the_same_value(value):
    back = tomllib.loads(f"k = {toml_value(value)}\n")["k"]
    expected = list(value) if isinstance(value, tuple) else value
    assert back == expected and type(back) is type(expected)
    if isinstance(value, float):
        assert math.copysign(1.0, back) == math.copysign(1.0, value)


def test_toml_value_nan_and_refused_types():
    assert math.isnan(tomllib.loads(f"k = {toml_value(math.nan)}")["k"])
    with pytest.raises(ValueError, match="cannot write"):
        toml_value({"a": 1})
    with pytest.raises(ValueError, match="cannot write"):
        toml_value(None)


def test_toml_document_reads_back_as_its_parts():
    text = toml_document({"name": "x", "dt": 0.001}, {"params": {"m": 6.0}},
                         {"disturbances": [{"kind": "impulse", "time": 1.0},
                                           {"kind": "step", "time": 2.0}]},
                         comment="a comment")
    assert text.startswith("# a comment\n") and text.endswith("\n")
    assert tomllib.loads(text) == {"name": "x", "dt": 0.001, "params": {"m": 6.0},
                                   "disturbances": [{"kind": "impulse", "time": 1.0},
                                                    {"kind": "step", "time": 2.0}]}
    assert toml_document({}, {}, {"disturbances": []}) == "\n"


def test_a_plant_file_round_trips_with_an_odd_name_and_infinite_limit(tmp_path):
    odd = PlantParams(name='rig "ü" \\ 2', force_limit=math.inf)
    back = PlantParams.from_toml(odd.to_toml(tmp_path / "odd.toml"))
    assert back == odd


@pytest.mark.parametrize("content, needle", [
    (b"M = \n", "not a valid TOML plant file"),
    (b"M = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deep"),
    (b"name = \"\xff\"\n", "not UTF-8"),
])
def test_read_toml_names_the_file_and_the_problem(tmp_path, content, needle):
    path = tmp_path / "lab.toml"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=needle) as exc:
        read_toml(path, "plant file")
    assert str(exc.value).startswith(f"{path}: ") and "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="cannot read this scenario file"):
        read_toml(tmp_path / "missing.toml", "scenario file")


def test_digest_is_sha256_over_zero_terminated_parts():
    ref = hashlib.sha256(b"ab\0" + b"\x00\x01\0" + b"3\0").hexdigest()
    assert digest("ab", b"\x00\x01", 3) == ref
    assert digest("ab", "c") != digest("a", "bc")
    assert digest() == hashlib.sha256(b"").hexdigest()


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("CARTPOLE_CACHE_DIR")
    assert cache_dir() == tmp_path / "xdg" / "cartpole-control"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "cartpole-control"
    assert not (tmp_path / "home").exists()          # named, not created


def test_every_cache_lives_under_the_one_folder(monkeypatch, tmp_path):
    from analysis.common.result_cache import cache_root

    monkeypatch.setenv("CARTPOLE_CACHE_DIR", str(tmp_path))
    assert cache_root().parent == tmp_path
