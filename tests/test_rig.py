"""The rig: its message format, the links, the real-time runner's safety stops (on a
controlled clock and a scripted link, and on real UDP sockets with misbehaving rigs), the
simulated rig and LQG balancing it over UDP, and ``cartpole rig``."""
from __future__ import annotations

import math
import os
import signal
import socket
import struct
import threading
import zlib

import numpy as np
import pytest

from plant import Loop

from analysis.identification.logfile import read_log
from analysis.rig import protocol
from analysis.rig.links import UdpLink, open_link
from analysis.rig.runner import RIG_COLUMNS, Safety, rig_controller, run_on_rig, wait_until

DT = 0.01
SAFE = Safety(force_limit=50.0, track_limit=0.5)
#: On real sockets the machine's load sets the timing: a loose deadline and read timeout, so
#: that these tests judge the link's faults, not the load (the deadline has its own test).
SAFE_UDP = Safety(force_limit=50.0, track_limit=0.5, deadline=1.0, read_timeout=0.05,
                  watchdog=10)     # 0.1 s: two unanswered reads of 50 ms


def eventually(condition, within=30.0) -> bool:
    """Whether ``condition()`` holds once the rig's serving thread has caught up: polled
    until it does, for at most ``within`` seconds (a bound for a hang only: the machine's
    load delays the thread, it does not change what it does)."""
    import time

    end = time.monotonic() + within
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(1e-3)
    return True


# --------------------------------------------------------------------------------------------
# the message format
# --------------------------------------------------------------------------------------------
def test_record_sizes_are_the_documented_layout():
    # by hand from the table: magic 2 + kind 1 + flags/mask 1 + seq 4 (+ payload) + CRC 4
    assert protocol.RECORD_SIZES == {b"R": 12, b"M": 2 + 1 + 1 + 4 + 8 + 4 * 4 + 4,
                                     b"C": 2 + 1 + 1 + 4 + 4 + 4}
    rec = protocol.encode_measurement(7, 1.25, [0.5, math.nan, -0.25, math.nan])
    # the fields where the doc says, read with the standard library only
    magic, kind, mask, seq, t, x, xd, th, thd, crc = struct.unpack("<2scBId4fI", rec)
    assert (magic, kind, mask, seq, t, x, th) == (b"CP", b"M", 0b0101, 7, 1.25, 0.5, -0.25)
    assert crc == zlib.crc32(rec[:-4])


def test_records_round_trip():
    m = protocol.decode(protocol.encode_measurement(3, 2.5, [0.1, 0.0, -0.2, math.nan]))
    assert m.kind == protocol.MEASUREMENT and m.seq == 3 and m.t == 2.5
    np.testing.assert_allclose(m.y[:3], [0.1, 0.0, -0.2], rtol=1e-7)   # float32 on the wire
    assert math.isnan(m.y[3])
    c = protocol.decode(protocol.encode_command(9, -12.5))
    assert (c.kind, c.seq, c.u, c.stop) == (protocol.COMMAND, 9, -12.5, False)
    assert protocol.decode(protocol.encode_command(9, 0.0, stop=True)).stop
    r = protocol.decode(protocol.encode_request(2 ** 32 - 1))
    assert (r.kind, r.seq) == (protocol.REQUEST, 2 ** 32 - 1)
    with pytest.raises(ValueError, match="seq"):
        protocol.encode_request(-1)


def test_every_single_byte_corruption_is_refused():
    rec = protocol.encode_measurement(1, 0.5, [0.1, math.nan, 0.2, math.nan])
    for i in range(len(rec)):
        bad = bytearray(rec)
        bad[i] ^= 0x5A
        with pytest.raises(protocol.MalformedRecord):
            protocol.decode(bytes(bad))
    for cut in (rec[:-1], rec + b"\0", b"", b"CPX" + rec[3:]):
        with pytest.raises(protocol.MalformedRecord):
            protocol.decode(cut)


def test_stream_decoder_resynchronises_after_garbage():
    a = protocol.encode_measurement(1, 0.1, [0.1, math.nan, 0.2, math.nan])
    b = protocol.encode_command(2, 3.0)
    dec = protocol.StreamDecoder()
    stream = b"\x00\xffCP" + a + b"junk" + b[:5]
    recs = dec.feed(stream)
    assert [r.seq for r in recs] == [1]
    recs = dec.feed(b[5:])
    assert [(r.kind, r.seq, r.u) for r in recs] == [(protocol.COMMAND, 2, 3.0)]
    assert dec.malformed == 2          # two runs of garbage, each counted once


# --------------------------------------------------------------------------------------------
# a controlled clock and a scripted link
# --------------------------------------------------------------------------------------------
class Clock:
    """A monotonic clock that moves only when slept on (plus ``overshoot`` per sleep, a
    scheduler's late wake-up)."""

    def __init__(self, overshoot=0.0):
        self.now = 100.0
        self.overshoot = overshoot

    def __call__(self):
        return self.now

    def sleep(self, s):
        self.now += s + self.overshoot


class ScriptedLink:
    """Answers reads from ``script(k, clock)`` (k = 0 for the warm-up read): a measurement
    ``(t, y)``, or ``None`` (nothing came: the read's timeout passes); records writes."""

    def __init__(self, clock, script):
        self.clock, self.script = clock, script
        self.k = 0
        self.writes = []
        self.counts = {"malformed": 0, "stale": 0, "out_of_order": 0}

    def read(self, timeout):
        got = self.script(self.k, self.clock)
        self.k += 1
        if got is None:
            self.clock.now += timeout
        return got

    def write(self, u):
        self.writes.append((self.k - 1, float(u)))

    def close(self):
        pass


def upright(k, clock, x=0.0):
    return 0.01 * k, np.array([x, math.nan, 0.01, math.nan])


class Gain:
    """u = -10 theta at DT, reading x and theta."""

    dt = DT
    reads = ("x", "theta")

    def __init__(self, cost=0.0, clock=None):
        self.cost, self.clock = cost, clock
        self.calls = 0

    def reset(self):
        self.calls = 0

    def __call__(self, t, y):
        self.calls += 1
        if self.clock is not None:
            self.clock.now += self.cost(self.calls) if callable(self.cost) else self.cost
        return -10.0 * y[2]


def run_scripted(script, tmp_path, *, ctrl=None, clock=None, duration=1.0, safety=SAFE,
                 **kw):
    clock = clock or Clock()
    link = ScriptedLink(clock, script)
    ctrl = ctrl or Gain()
    path = tmp_path / "run.csv"
    run = run_on_rig(ctrl, link, duration, safety=safety, log=path, clock=clock,
                     sleep=clock.sleep, spin=0.0, **kw)
    return run, link, path


def test_a_full_run_logs_every_sample_with_its_lateness(tmp_path):
    clock = Clock(overshoot=2e-4)
    run, link, path = run_scripted(upright, tmp_path, clock=clock, duration=0.5)
    assert run.completed and run.ended == "duration" and run.samples == 50
    assert len(run.t) == 50 and run.missed == 0
    np.testing.assert_allclose(run.u, -0.1)
    # each sample but the first woke 0.2 ms late (the clock's overshoot); the first is the
    # clock's start
    np.testing.assert_allclose(run.lateness[1:], 2e-4, atol=1e-9)
    log = read_log(path)
    np.testing.assert_allclose(log["t"], 0.01 * np.arange(1, 51))
    np.testing.assert_allclose(log["theta"], 0.01)
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["t", "x", "theta", "u", *RIG_COLUMNS]
    assert link.writes[-1][1] == 0.0                      # zero force at the end


def test_the_force_limit_clips_and_counts(tmp_path):
    big = lambda k, clock: (0.01 * k, np.array([0.0, math.nan, 1.0 + 0.01 * k, math.nan]))  # noqa: E731
    run, _, _ = run_scripted(big, tmp_path, duration=0.2,
                             safety=Safety(force_limit=10.5, track_limit=0.5))
    assert run.clipped == np.sum(10.0 * (1.0 + 0.01 * np.arange(1, 21)) > 10.5)
    assert np.abs(run.u).max() == 10.5


def test_a_link_that_stops_answering_stops_within_two_samples(tmp_path):
    script = lambda k, clock: upright(k, clock) if k <= 10 else None  # noqa: E731
    run, link, path = run_scripted(script, tmp_path)
    assert run.ended == "watchdog" and not run.completed
    assert run.samples == 12                 # samples 0..9 answered, 10 and 11 missed
    assert len(run.t) == 10 and run.missed == 2
    assert link.writes[-1] == (12, 0.0)      # zero force, once the second miss is seen
    assert [u for k, u in link.writes if k > 10] == [0.0]
    assert len(read_log(path)["t"]) == 10    # the log kept


def test_one_missed_sample_is_survived_with_a_watchdog_of_two(tmp_path):
    script = lambda k, clock: None if k == 5 else upright(k, clock)  # noqa: E731
    run, _, _ = run_scripted(script, tmp_path, duration=0.2)
    assert run.completed and run.missed == 1 and len(run.t) == 19


def test_a_solve_past_the_deadline_stops_with_zero_force(tmp_path):
    clock = Clock()
    ctrl = Gain(cost=lambda n: 1.5 * DT if n == 6 else 1e-4, clock=clock)  # n from reset
    run, link, path = run_scripted(upright, tmp_path, ctrl=ctrl, clock=clock)
    assert run.ended == "deadline"
    assert run.samples == 6                  # the sixth call, sample 5, was late
    assert [u for _, u in link.writes] == [-0.1] * 5 + [0.0]
    assert run.u[-1] == 0.0 and len(read_log(path)["t"]) == 6


def test_late_answers_are_a_deadline_or_a_watchdog_stop(tmp_path):
    def late(k, clock):                       # from sample 3 on the answer takes 12 ms
        if k > 3:
            clock.now += 0.012
        return upright(k, clock)
    run, link, _ = run_scripted(late, tmp_path)
    assert run.ended == "deadline" and run.samples == 4
    assert link.writes[-1][1] == 0.0


def test_a_track_overrun_stops_at_once(tmp_path):
    drift = lambda k, clock: upright(k, clock, x=0.05 * k)  # noqa: E731 - passes 0.5 m at k 11
    run, link, path = run_scripted(drift, tmp_path)
    assert run.ended == "track" and run.samples == 11
    assert abs(run.x[-1]) > 0.5 and run.u[-1] == 0.0
    assert link.writes[-1][1] == 0.0 and len(link.writes) == 11
    assert len(read_log(path)["t"]) == 11


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_commands_zero_and_keeps_the_log(tmp_path, signum):
    def interrupt(k, clock):
        if k == 4:
            signal.raise_signal(signum)
        return upright(k, clock)
    before = signal.getsignal(signum)
    run, link, path = run_scripted(interrupt, tmp_path)
    assert run.ended == "signal" and signal.Signals(signum).name in run.message
    assert run.samples == 5 and link.writes[-1][1] == 0.0
    assert signal.getsignal(signum) is before
    assert len(read_log(path)["t"]) == 4


@pytest.mark.parametrize("bad", [math.nan, "raise"])
def test_a_failing_controller_is_a_safe_stop(tmp_path, bad):
    class Bad(Gain):
        def __call__(self, t, y):
            self.calls += 1
            if self.calls > 3:
                if bad == "raise":
                    raise RuntimeError("boom")
                return bad
            return 0.0
    run, link, path = run_scripted(upright, tmp_path, ctrl=Bad())
    assert run.ended == "controller" and link.writes[-1][1] == 0.0
    assert path.exists()


def test_a_controller_failing_before_the_run_sends_nothing_but_zero(tmp_path):
    class Broken(Gain):
        def __call__(self, t, y):
            raise RuntimeError("not built")
    run, link, path = run_scripted(upright, tmp_path, ctrl=Broken())
    assert run.ended == "controller" and "before the run" in run.message
    assert link.writes == [(0, 0.0)] and run.samples == 0 and path.exists()


def test_a_failing_link_keeps_the_log(tmp_path):
    def broken(k, clock):
        if k == 6:
            raise OSError("cable pulled")
        return upright(k, clock)
    run, _, path = run_scripted(broken, tmp_path)
    assert run.ended == "link" and "cable pulled" in run.message
    assert len(read_log(path)["t"]) == 5


def test_a_full_state_controller_on_encoders_is_refused_without_an_estimator(tmp_path):
    class Full(Gain):
        reads = None                      # reads every state
    run, link, _ = run_scripted(upright, tmp_path, ctrl=Full())
    assert run.ended == "controller" and "x_dot" in run.message


def test_bad_arguments_are_refused_before_any_work():
    class NoDt(Gain):
        dt = None
    link = ScriptedLink(Clock(), upright)
    with pytest.raises(ValueError, match="dt"):
        run_on_rig(NoDt(), link, 1.0, safety=SAFE)
    with pytest.raises(ValueError, match="duration"):
        run_on_rig(Gain(), link, -1.0, safety=SAFE)
    with pytest.raises(TypeError, match="safety"):
        run_on_rig(Gain(), link, 1.0, safety={"force_limit": 1})
    with pytest.raises(ValueError, match="spin"):
        run_on_rig(Gain(), link, 1.0, safety=SAFE, spin=DT)
    with pytest.raises(TypeError, match="RigLink"):
        run_on_rig(Gain(), object(), 1.0, safety=SAFE)
    with pytest.raises(ValueError, match="log"):
        run_on_rig(Gain(), link, 1.0, safety=SAFE, log="no/such/folder/run.csv")
    assert link.k == 0
    with pytest.raises(ValueError, match="track_limit"):
        Safety(force_limit=1.0, track_limit=0.0)
    with pytest.raises(ValueError, match="watchdog"):
        Safety(force_limit=1.0, track_limit=1.0, watchdog=0)
    with pytest.raises(TypeError, match="force_limit"):
        Safety(force_limit="1", track_limit=1.0)


def test_a_loop_woken_periods_late_skips_the_passed_ticks(tmp_path):
    clock = Clock()
    ctrl = Gain(cost=lambda n: 0.025 if n == 3 else 0.0, clock=clock)   # sample 2: 25 ms
    run, link, _ = run_scripted(upright, tmp_path, ctrl=ctrl, clock=clock, duration=0.1,
                                safety=Safety(force_limit=50.0, track_limit=0.5,
                                              deadline=0.05))
    # sample 2 ends at 45 ms: tick 3 (30 ms) is skipped, tick 4 (40 ms) taken 5 ms late
    assert run.completed and run.overruns == 1
    assert len(run.t) == 9 and run.samples == 10
    assert run.lateness[3] == pytest.approx(0.005)


def test_wait_until_sleeps_then_spins():
    clock = Clock()
    slept = []

    def sleep(s):
        slept.append(s)
        clock.now += s

    class Spinning:
        def __call__(self):
            clock.now += 1e-5               # each look at the clock costs 10 us
            return clock.now
    woke = wait_until(clock.now + 0.01, Spinning(), sleep, 1e-3)
    assert slept and slept[0] == pytest.approx(0.01 - 1e-3 - 1e-5)
    assert 0 <= woke - (100.0 + 0.01) < 2e-5


# --------------------------------------------------------------------------------------------
# real UDP sockets, misbehaving rigs
# --------------------------------------------------------------------------------------------
class FaultyRig:
    """A UDP rig on 127.0.0.1 that answers requests through ``answer(n, rec) -> bytes or
    None`` (n counts requests from 0; the first is the runner's warm-up read)."""

    def __init__(self, answer):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.answer, self.n, self.commands = answer, 0, []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self._stop.is_set():
            try:
                data, sender = self.sock.recvfrom(256)
            except socket.timeout:
                continue
            rec = protocol.decode(data)
            if rec.kind == protocol.COMMAND:
                self.commands.append(rec)
                continue
            out = self.answer(self.n, rec)
            self.n += 1
            for chunk in ([] if out is None else [out] if isinstance(out, bytes) else out):
                self.sock.sendto(chunk, sender)

    def close(self):
        self._stop.set()
        self.thread.join()
        self.sock.close()


def measurement(rec, t):
    return protocol.encode_measurement(rec.seq, t, [0.0, math.nan, 0.01, math.nan])


def run_udp(answer, tmp_path, duration=1.0):
    rig = FaultyRig(answer)
    link = UdpLink(*rig.sock.getsockname())
    try:
        run = run_on_rig(Gain(), link, duration, safety=SAFE_UDP, log=tmp_path / "u.csv")
    finally:
        link.close()
        rig.close()
    return run, rig


def test_udp_garbage_is_counted_and_dropped_then_the_watchdog_stops(tmp_path):
    def answer(n, rec):
        if n == 0:
            return measurement(rec, 0.0)
        return [b"\x00garbage", measurement(rec, 0.01 * n)[:-1] + b"\x00"]   # bad CRC too
    run, rig = run_udp(answer, tmp_path)
    assert run.ended == "watchdog" and run.missed == 2 and len(run.t) == 0
    assert run.dropped["malformed"] >= 2
    assert rig.commands[-1].stop and rig.commands[-2].u == 0.0
    assert (tmp_path / "u.csv").exists()


def test_udp_late_answers_are_stale_and_dropped(tmp_path):
    held = []

    def answer(n, rec):                        # from request 3 on: the previous answer
        if n < 3:
            return measurement(rec, 0.01 * n)
        held.append(rec)
        return measurement(held[-2], 0.01 * n) if len(held) > 1 else None
    run, _ = run_udp(answer, tmp_path)
    assert run.ended == "watchdog" and len(run.t) == 2 and run.missed == 2
    assert run.dropped["stale"] >= 1


def test_udp_out_of_order_answers_are_dropped(tmp_path):
    def answer(n, rec):                       # the rig's time goes backwards from request 4
        return measurement(rec, 0.01 * n if n < 4 else 0.01 * (6 - n))
    run, _ = run_udp(answer, tmp_path)
    assert run.ended == "watchdog" and len(run.t) == 3 and run.missed == 2
    assert run.dropped["out_of_order"] == 2


def test_udp_silence_stops_within_two_samples(tmp_path):
    run, rig = run_udp(lambda n, rec: measurement(rec, 0.01 * n) if n <= 20 else None,
                       tmp_path)
    # the 20 answers logged (an answer later than the read's 50 ms on a loaded machine would
    # be one fewer, and counted stale), then two unanswered reads
    assert run.ended == "watchdog" and run.t[-1] == pytest.approx(0.2)
    assert len(run.t) + run.dropped["stale"] == 20 and run.missed == 2 + run.dropped["stale"]
    assert rig.commands[-1].stop


def test_open_link_reads_urls():
    link = open_link("udp://127.0.0.1:9", timeout=0.001)
    assert link.address == ("127.0.0.1", 9) and link.timeout == 0.001
    assert link.read() is None                # nothing listens: no answer, no exception
    link.close()
    for bad in ("udp://127.0.0.1", "tcp://host:1", "udp://:5", "serial://"):
        with pytest.raises(ValueError, match="link"):
            open_link(bad)


def test_serial_link_frames_records_in_a_byte_stream():
    pytest.importorskip("serial", reason="the serial link needs pyserial (extra 'rig')")
    from analysis.rig.links import SerialLink

    master, slave = os.openpty()
    link = SerialLink(os.ttyname(slave), timeout=0.5)
    dec = protocol.StreamDecoder()

    def rig():
        got = []
        while not got:
            got = [r for r in dec.feed(os.read(master, 64)) if r.kind == protocol.REQUEST]
        rec = protocol.encode_measurement(got[0].seq, 1.5, [0.2, math.nan, -0.1, math.nan])
        os.write(master, b"\x13noise" + rec[:10])      # garbage, then a record in two parts
        os.write(master, rec[10:])
    thread = threading.Thread(target=rig, daemon=True)
    thread.start()
    try:
        t, y = link.read()
    finally:
        thread.join(2.0)
    assert t == 1.5 and y[0] == pytest.approx(0.2) and y[2] == pytest.approx(-0.1)
    assert link.counts["malformed"] == 1
    link.write(2.0)
    cmd = []
    while not cmd:
        cmd = dec.feed(os.read(master, 64))
    assert cmd[0].kind == protocol.COMMAND and cmd[0].u == 2.0
    link.close()
    os.close(master)
    os.close(slave)


# --------------------------------------------------------------------------------------------
# the simulated rig, in real time
# --------------------------------------------------------------------------------------------
#: Both real-time loops ask for a real-time priority (granted to root) and keep loose timing
#: limits (a 1 s deadline, a 0.1 s watchdog): these tests judge the balance and the
#: agreement, not the machine's load; the deadline and the watchdog have their own tests
#: above. (At normal priority on a machine loaded 8 times over, what fails is the LQG's
#: delay margin: the cart then runs off its track, and the track limit stops it.)
LOOSE = Safety(force_limit=500.0, track_limit=2.0, watchdog=10, deadline=1.0,
               read_timeout=0.05)
S0 = (0.0, 0.0, 0.05, 0.0)


def lqg_on_the_simulated_rig(params, tmp_path):
    from analysis.rig.simulated import SimulatedRig
    from plant import ENCODERS, CartPole

    plant = CartPole(params)
    with SimulatedRig(plant, ENCODERS, s0=S0, record=True, realtime=True) as rig:
        link = UdpLink(*rig.address, timeout=0.05)
        try:
            run = run_on_rig(rig_controller("LQG", plant, ENCODERS, DT), link, 5.0,
                             safety=LOOSE, log=tmp_path / "lqg.csv", realtime=True)
        finally:
            link.close()
        return plant, run, rig.history()


@pytest.mark.slow
def test_lqg_from_encoders_balances_the_simulated_rig_and_agrees_with_simulate(tmp_path):
    """LQG from the encoders balances the simulated rig (the paper's plant with viscous
    friction only, b = 0.5 N s/m) for 5 s in real time over UDP.

    How "agrees" is judged. (1) The rig is the plant: its recorded true states are
    ``plant.Simulator`` stepped with its recorded forces, bit for bit, and every logged x and
    theta is the true state at the logged time within half an encoder count (plus float32
    rounding). (2) The closed loop is ``simulate``'s: at every logged sample the logged x and
    theta differ from ``simulate``'s run (same plant, controller and encoders) by at most two
    encoder counts plus twice the timing envelope, the largest difference that a command
    delayed by the run's measured timing error (the largest sampling offset plus the largest
    round trip, rounded up to plant steps) makes between two ``simulate`` runs. Twice, because
    on the rig that error varies from sample to sample, with either sign, where the envelope's
    delay is one constant.
    """
    from dataclasses import replace

    from analysis.evaluation.verdict import BALANCE_TOLERANCE
    from analysis.simulation.harness import simulate
    from plant import ENCODERS, PAPER, Simulator
    from plant.sensors import CART_ENCODER_RESOLUTION as QX, ROD_ENCODER_RESOLUTION as QT

    plant, run, hist = lqg_on_the_simulated_rig(replace(PAPER, friction="none", b=0.5),
                                                tmp_path)
    assert run.completed, run.message
    assert len(run.t) >= 0.9 * run.samples
    last = run.t > run.t[-1] - 1.0
    assert np.abs(run.theta[last]).max() < BALANCE_TOLERANCE and np.abs(run.x).max() < 0.5
    log = read_log(tmp_path / "lqg.csv")
    assert len(log["t"]) == len(run.t)

    # (1) the rig is the plant, the log its encoders
    sim = Simulator(plant, 1e-3, "rk4")
    sim.reset(hist[0, 1:5])
    replay = np.array([sim.step(u) for u in hist[1:, 5]])
    np.testing.assert_array_equal(replay, hist[1:, 1:5])
    # the state each answer measured (the first answer precedes the run: the held s0)
    k = np.maximum(np.searchsorted(hist[:, 0], run.t + 1e-9) - 1, 0)
    assert np.all(np.abs(run.x - hist[k, 1]) <= QX / 2 + 1e-7)
    assert np.all(np.abs(run.theta - hist[k, 3]) <= QT / 2 + 1e-6)

    # (2) the logged closed loop against simulate's
    def rollout(delay=None):
        return simulate(plant, rig_controller("LQG", plant, ENCODERS, DT), S0, 5.0, dt=1e-3,
                        integrator="rk4", sensor=ENCODERS,
                        loop=Loop(compute_delay=delay))
    t_run = run.t - hist[0, 0]
    timing = np.abs(t_run - DT * np.round(t_run / DT)).max() + run.read_time.max()
    traj, late = rollout(), rollout(max(timing, 1e-3))
    envelope = {}
    for i, q, logged in ((0, QX, run.x), (2, QT, run.theta)):
        gap = np.abs(logged - np.interp(t_run, traj.t, traj.s[:, i])).max()
        envelope[i] = np.abs(late.s[:, i] - traj.s[:, i]).max()
        bound = 2 * q + 2 * envelope[i]
        assert gap <= bound, (f"{'x' if i == 0 else 'theta'}: {gap:.3g} > {bound:.3g} "
                              f"(timing error {timing:.3g} s)")

    # (3) the log goes straight back into identify, which explains it as well as the rig's
    # true plant does (validate: the true parameters held, only the segments' initial states
    # fitted): the residual left is the log's (quantisation and the
    # real-time run's timing error, which a loaded machine makes larger than one count), not
    # the model's
    from analysis import validate
    from analysis.identification.fit import IdentificationSettings
    from analysis.identification.grey_box import identify

    settings = IdentificationSettings(fit=("M", "m", "l"), friction="none")
    ident = identify(log["t"], log["x"], log["theta"], log["u"], known=plant.params,
                     settings=settings)
    truth = validate(plant.params, log["t"], log["x"], log["theta"], log["u"],
                     settings=IdentificationSettings(friction="none"))
    # (5 s of balancing hardly excites the masses: m comes back within 10 %, not better, so
    # the parameters are not asserted here; test_identify checks their recovery)
    # per channel within half as much again as the truth's: the fit weighs the channels by
    # its own residuals, so it may trade one against the other (x 1.14 times the truth's in
    # one run); a ratio, not a count, so the run's timing error is on both sides of it
    assert ident.success, ident.message
    for ch in ("x", "theta"):
        assert ident.residual_rms[ch] <= 1.5 * truth.residual_rms[ch], (ch, ident, truth)


@pytest.mark.slow
def test_lqg_holds_the_paper_plant_up_on_the_simulated_rig(tmp_path):
    """On the paper's plant, with its friction dead zone, LQG (which does not know the dry
    friction) keeps the rod up for 5 s in real time, in the dead zone's limit cycle (about
    0.03 rad, as in ``simulate``'s run); the cycle's phase is where such runs part (their
    gap grows to the cycle's size within seconds), so the agreement is judged on the plant
    without it, above."""
    from analysis.evaluation.verdict import LIMIT_CYCLE_BOUND
    from plant import PAPER

    _, run, _ = lqg_on_the_simulated_rig(PAPER, tmp_path)
    assert run.completed, run.message
    assert np.abs(run.theta).max() < LIMIT_CYCLE_BOUND and np.abs(run.x).max() < 0.5


def test_the_simulated_rig_holds_the_rod_until_the_first_command():
    """On a clock the test moves: held, the rod stays at its start while the rig's time runs;
    the first command starts the run and the rod falls over the next 0.3 s; the stop command
    sets it up again. Each read's answer comes after the records sent before it (one socket,
    served in order), so the clock is read where the test means it to be."""
    from analysis.rig.simulated import SimulatedRig
    from plant import ENCODERS, PAPER, CartPole

    now = [0.0]
    with SimulatedRig(CartPole(PAPER), ENCODERS, s0=(0.0, 0.0, 0.2, 0.0),
                      clock=lambda: now[0]) as rig:
        link = UdpLink(*rig.address, timeout=10.0)
        t1, y1 = link.read()
        now[0] += 0.1
        t2, y2 = link.read()
        assert t2 == pytest.approx(t1 + 0.1) and rig.runs == 0
        assert y1[2] == y2[2] == pytest.approx(0.2, abs=ENCODERS.resolution[1])
        assert math.isnan(y1[1]) and math.isnan(y1[3])
        link.write(0.0)                      # the run starts: the rod falls
        link.read()
        now[0] += 0.3
        _, y3 = link.read()
        assert rig.runs == 1 and y3[2] > 0.25
        link.close()                         # the stop command sets the rod up again
        assert eventually(lambda: rig.state[2] == 0.2)
        assert rig.runs == 1


def test_the_simulated_rig_refuses_bad_settings():
    from analysis.rig.simulated import SimulatedRig
    from plant import PAPER, CartPole, Sensor

    with pytest.raises(ValueError, match="delay"):
        SimulatedRig(CartPole(PAPER), Sensor(outputs=("x", "theta"), delay=0.01))
    with pytest.raises(ValueError, match="port"):
        SimulatedRig(CartPole(PAPER), address=("127.0.0.1", 70000))
    with pytest.raises(TypeError, match="address"):
        SimulatedRig(CartPole(PAPER), address=8786)
    with pytest.raises(TypeError, match="sensor"):
        SimulatedRig(CartPole(PAPER), "encoders")


# --------------------------------------------------------------------------------------------
# cartpole rig
# --------------------------------------------------------------------------------------------
def test_rig_run_on_the_simulated_rig(tmp_path, capsys):
    from analysis.rig.simulated import SimulatedRig
    from plant import ENCODERS, PAPER, CartPole
    from reports.cli import main

    log = tmp_path / "run.csv"
    with SimulatedRig(CartPole(PAPER), ENCODERS) as rig:
        rc = main(["rig", "run", "--controller", "LQR", "--link", rig.url, "--duration",
                   "0.5", "--log", str(log), "--deadline", "0.2", "--watchdog", "10"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "ran the whole 0.5 s" in out and log.exists()
    assert len(read_log(log)["t"]) >= 40


def test_rig_serve_serves_and_says_where(capsys):
    from reports.cli import main

    assert main(["rig", "serve", "--port", "0", "--duration", "0.2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("serving paper on udp://127.0.0.1:") and "encoders" in out[0]
    assert out[1] == "served 0 requests and 0 commands; dropped 0 malformed records"


@pytest.mark.parametrize("argv", [["--port", "70000"], ["--duration", "nan"],
                                  ["--theta0", "nan"], ["--sensor", "sonar"]])
def test_rig_serve_bad_arguments_are_one_line_and_exit_2(capsys, argv):
    from reports.cli import main

    try:
        rc = main(["rig", "serve", "--duration", "0.1", *argv])
    except SystemExit as exc:               # argparse's own refusal (a bad choice)
        rc = exc.code
    assert rc == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv,word", [
    (["--link", "tcp://a:1"], "scheme"),
    (["--log", "run.txt"], "--log"),
    (["--duration", "-1"], "--duration"),
    (["--controller", "NoSuch"], "NoSuch"),
])
def test_rig_run_bad_arguments_are_one_line_and_exit_2(tmp_path, capsys, argv, word):
    from reports.cli import main

    args = {"--controller": "LQG", "--link": "udp://127.0.0.1:9", "--duration": "1",
            "--log": str(tmp_path / "r.csv")}
    args.update(dict(zip(argv[::2], argv[1::2])))
    rc = main(["rig", "run", *[v for kv in args.items() for v in kv]])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and word in err


@pytest.mark.slow
def test_rig_run_stops_on_sigint_with_zero_force_and_the_log(tmp_path):
    import subprocess
    import sys
    import time
    from pathlib import Path

    from analysis.rig.simulated import SimulatedRig
    from plant import ENCODERS, PAPER, CartPole

    root = Path(__file__).resolve().parent.parent
    log = tmp_path / "run.csv"
    with SimulatedRig(CartPole(PAPER), ENCODERS) as rig:
        proc = subprocess.Popen(
            [sys.executable, "-m", "reports.cli", "rig", "run", "--controller", "LQR",
             "--link", rig.url, "--duration", "60", "--log", str(log), "--deadline", "0.5",
             "--watchdog", "50"], cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        while rig.commands < 20 and proc.poll() is None:       # the run is under way
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert eventually(lambda: rig.state[2] == 0.05)    # the stop command came: set up
        assert rig.runs == 1
    assert proc.returncode == 130, out + err
    assert err.strip().splitlines() == ["cartpole rig run: interrupted; zero force sent, "
                                        "the log written"]
    assert len(read_log(log)["t"]) >= 19


# --- a rig whose actuator takes a voltage ----------------------------------------------------


def _voltage_params():
    from dataclasses import replace

    from plant import PAPER

    return replace(PAPER, friction="none", mu=0.0, b=0.5, actuator="voltage", k_v=8.0,
                   k_e=12.0)


def test_the_actuator_link_sends_the_voltage_that_applies_the_force():
    """F = k_v V - k_e x_dot (the plant file's actuator), so V = (F + k_e x_dot) / k_v with
    x_dot the backward difference of the last two positions read; zero force is 0 V."""
    from analysis.rig.links import ActuatorLink

    clock = Clock()
    reads = iter([(0.00, np.array([0.10, math.nan, 0.0, math.nan])),
                  (0.01, np.array([0.13, math.nan, 0.0, math.nan]))])
    inner = ScriptedLink(clock, lambda k, c: next(reads))
    link = ActuatorLink(inner, _voltage_params())
    link.read(0.01)
    link.write(40.0)                                # no velocity yet: (40 + 0) / 8
    link.read(0.01)                                 # x_dot = 0.03 / 0.01 = 3 m/s
    link.write(40.0)                                # (40 + 12 * 3) / 8 = 9.5 V
    link.write(0.0)
    assert [u for _, u in inner.writes] == [5.0, pytest.approx(9.5, abs=1e-12), 0.0]
    assert link.counts is inner.counts
    with pytest.raises(TypeError, match="params"):
        ActuatorLink(inner, "rig.toml")


def test_a_force_rig_behind_the_actuator_link_gets_the_force_unchanged():
    from dataclasses import replace

    from analysis.rig.links import ActuatorLink
    from plant import PAPER

    clock = Clock()
    inner = ScriptedLink(clock, upright)
    link = ActuatorLink(inner, replace(PAPER))
    link.read(0.01)
    link.write(-12.5)
    assert inner.writes[-1][1] == -12.5


def test_the_simulated_rig_applies_a_voltage_through_the_motor_law():
    """A voltage rig held at 2 V with the rod upright and the cart at rest: the first plant
    step's applied force is k_v V - k_e * 0 = 16 N."""
    from analysis.rig.simulated import SimulatedRig
    from plant import ENCODERS, CartPole

    now = [0.0]
    with SimulatedRig(CartPole(_voltage_params()), ENCODERS, s0=(0.0, 0.0, 0.0, 0.0),
                      record=True, clock=lambda: now[0]) as rig:
        link = UdpLink(*rig.address, timeout=10.0)
        link.read()
        link.write(2.0)
        link.read()                                 # served after the command: the run began
        now[0] += 0.05
        link.read()                                 # the rig steps to its time: 50 steps
        hist = rig.history()
        link.close()
    assert hist.shape[0] == 51
    assert hist[1, 5] == pytest.approx(16.0, abs=1e-9)          # x_dot = 0 at the first step
    k = hist.shape[0] - 1                                       # later: the back-EMF acts
    assert hist[k, 5] == pytest.approx(16.0 - 12.0 * hist[k - 1, 2], abs=1e-9)


def test_the_rigs_controller_is_the_comparisons_behind_the_same_estimator():
    """rig_controller puts a line-up controller behind the estimator its factory names, as
    the comparison does, and refuses one whose factory names none with the comparison's
    words: LQR-integral reads the velocities, which the encoders do not measure."""
    from controllers import Observed
    from plant import ENCODERS, PAPER, CartPole

    plant = CartPole(PAPER)
    lqr = rig_controller("LQR", plant, ENCODERS, DT)
    assert isinstance(lqr, Observed) and lqr.dt == DT
    with pytest.raises(ValueError) as info:
        rig_controller("LQR-integral", plant, ENCODERS, DT)
    assert str(info.value) == ("controller 'LQR-integral' reads x_dot, theta_dot, which the "
                               "sensor 'encoders' does not measure, and has no estimator "
                               "(put one in front: controllers.Observed)")
