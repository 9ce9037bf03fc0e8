"""The live path: replay → LSL/TCP → kinencode live → LSL/TCP → a reader equals the offline alteration; robustness.

LSL is restricted to this machine: LSLAPICFG points at tests/lsl_api.cfg (``[multicast] ResolveScope = machine``,
``ListenAddress = 127.0.0.1``, IPv4 only) before pylsl is first used; TCP binds 127.0.0.1.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ["LSLAPICFG"] = str(Path(__file__).with_name("lsl_api.cfg"))  # before any LSL call

import queue
import re
import socket
import threading

import numpy as np
import pytest
from conftest import HANG_S

from kinencode.alter.registry import online_alterer
from kinencode.live import (
    END,
    FILLED,
    REACH,
    STALLED,
    TAIL,
    LineBuffer,
    LiveConfig,
    LiveEngine,
    LiveMonitor,
    LiveSession,
    parse_line,
    replay,
    replay_signal,
    segment_reaches,
)
from kinencode.live.protocol import parse_extras

TAG = f"kt{os.getpid()}"


@pytest.fixture(scope="module")
def trials(toy_study):
    return [t for t in toy_study if t.label == 0][:3]


def offline(bundle, vel, dt, config, p_wire=None):
    """The offline reference: the bundle's alterer over each live cut's velocity samples, then finish().

    Returns per reach (candidates cancelled live included, in order) the altered velocities, c and, when positions
    ``p_wire`` are given, the altered positions from the cut's first position, computed as the alterer does.
    """
    out = []
    for a, e, cancelled in segment_reaches(vel, dt, config, bundle.horizon, with_cancelled=True):
        p_start = None if p_wire is None else p_wire[a]
        alt = online_alterer(bundle, config.method_for(bundle), config.e_des, config=config.online, p_start=p_start)
        v, p = [], []
        for x in vel[a:e + 1]:
            v.append(alt.push(x))
            p.append(alt.p_a.copy())
        if not cancelled:
            q = alt.p_a.copy()
            for x in alt.finish(e - a + 1):
                q = q + dt * x
                v.append(x)
                p.append(q)
        out.append({"v": np.array(v), "p": np.array(p), "c": np.array(alt.c_history[:len(v)]), "cut": (a, e),
                    "cancelled": cancelled})
    return out


def _check_reaches(got: dict[int, np.ndarray], refs, key, scale=1.0, c=None):
    """Each live reach equals its offline reference (the rests are longer than the settling, so no offset is
    carried)."""
    assert sorted(got) == list(range(len(refs))), (sorted(got), len(refs))
    full = 0
    for r, ref in enumerate(refs):
        g = got[r]
        n_human = ref["cut"][1] - ref["cut"][0] + 1
        assert n_human <= len(g) <= len(ref[key]), (r, len(g), len(ref[key]))  # a tail may be cut by a new onset
        np.testing.assert_allclose(g, ref[key][:len(g)] / scale, rtol=1e-12, atol=1e-12)
        if c is not None:
            np.testing.assert_array_equal(c[r], ref["c"][:len(g)])
        full += len(g) == len(ref[key])
    assert full >= len(refs) - 1


# --- end to end ---------------------------------------------------------------------------------------------------

def test_lsl_end_to_end_equals_offline(toy_bundle, trials):
    import pylsl

    config = LiveConfig(kind="velocity", unit="m")
    values, dt = replay_signal(trials, "velocity", rest_s=0.8)
    name = f"{TAG}_e2e"
    received = _Lines()
    stop = threading.Event()
    last_in = threading.Event()  # the session answered the last input: the replay's outlet may go

    def on_sample(s):
        if s.seq == len(values) - 1:
            last_in.set()

    with LiveSession(toy_bundle, config, source="lsl", stream=f"{name}_in", name=name, robot="panda",
                     on_sample=on_sample) as session:
        def reader():
            info = pylsl.resolve_byprop("name", f"{name}_altered", 1, HANG_S)[0]
            inlet = pylsl.StreamInlet(info, max_buflen=10, max_chunklen=1)
            inlet.open_stream(HANG_S)
            ready.set()
            while not stop.is_set():
                s, ts = inlet.pull_sample(0.05)
                if s is not None:
                    received.add([(s, ts)])

        ready = threading.Event()
        th = threading.Thread(target=reader, daemon=True)
        th.start()
        assert ready.wait(HANG_S)
        assert session.wait_for_output_client(HANG_S)  # the session's outlet has the reader: no output is lost
        replay(values, dt, transport="lsl", kind="velocity", name=f"{name}_in", speed=2.0, wait_s=HANG_S,
               until=last_in)
        assert received.wait_for(len(values))  # every input answered
        stop.set()
        th.join(HANG_S)
        joints = session.q
    # The session ends cleanly and streamed joint angles.
    assert session.error is None and joints is not None
    assert len(received) == len(values)
    rows = np.array([s for s, _ in received])
    np.testing.assert_array_equal(rows[:, 7], np.arange(len(values)))  # every input answered once, in order
    refs = offline(toy_bundle, values, dt, config)
    got = {int(r): rows[rows[:, 5] == r, :3] for r in np.unique(rows[:, 5]) if r >= 0}
    cs = {int(r): rows[rows[:, 5] == r, 3] for r in np.unique(rows[:, 5]) if r >= 0}
    _check_reaches(got, refs, "v", c=cs)
    # Between reaches the output is the input (up to the decaying offset, which is 0 in velocity after settling).
    idle = rows[:, 5] < 0
    assert np.all(rows[idle, 3] == 1.0) and np.all(np.isnan(rows[idle, 4]))
    # Time stamps are the input's: the altered sample k answers input k.
    ts = np.array([t for _, t in received])
    assert np.all(np.diff(ts) > 0)


class _Lines(list):
    """Lines read from the session's output, with a condition set at every new line."""

    def __init__(self) -> None:
        super().__init__()
        self.arrived = threading.Condition()

    def add(self, lines: list[str]) -> None:
        with self.arrived:
            self.extend(lines)
            self.arrived.notify_all()

    def wait_for(self, n: int) -> bool:
        """Block until ``n`` lines have arrived (only a hang reaches the cap)."""
        with self.arrived:
            return self.arrived.wait_for(lambda: len(self) >= n, HANG_S)


def _tcp_collect(port: int, stop: threading.Event, lines: _Lines, ready: threading.Event):
    sock = socket.create_connection(("127.0.0.1", port), timeout=HANG_S)
    sock.settimeout(0.05)  # a look at ``stop`` every 50 ms while no line comes
    ready.set()
    buf = b""
    while not stop.is_set():
        try:
            data = sock.recv(1 << 16)
        except TimeoutError:
            continue
        if not data:
            break
        buf += data
        *done, buf = buf.split(b"\n")
        lines.add([d.decode() for d in done])
    sock.close()


def _start_tcp(bundle, config, **kw):
    session = LiveSession(bundle, config, source="tcp", robot=None, port=0, out_port=0, **kw).start()
    lines = _Lines()
    stop, ready = threading.Event(), threading.Event()
    th = threading.Thread(target=_tcp_collect, args=(session.ports["output"], stop, lines, ready), daemon=True)
    th.start()
    assert ready.wait(HANG_S)
    assert session.wait_for_output_client(HANG_S)  # the session took the reader: no output is sent before
    return session, lines, stop, th


def _parse_out(lines):
    xyz = np.array([parse_line(x)[:3] for x in lines])
    ex = [parse_extras(x) for x in lines]
    return xyz, {k: np.array([e[k] for e in ex]) for k in ("C", "EPS", "REACH", "FLAGS", "SEQ")}


def test_tcp_end_to_end_positions_in_mm_equal_offline(toy_bundle, trials):
    config = LiveConfig(kind="position", unit="mm")
    values, dt = replay_signal(trials, "position", rest_s=1.6)  # rests longer than the settling, see _check_reaches
    session, lines, stop, th = _start_tcp(toy_bundle, config)
    try:
        replay(values, dt, transport="tcp", unit="mm", port=session.ports["input"], speed=2.0,
               wait_s=HANG_S)
        assert lines.wait_for(len(values))
    finally:
        session.stop()  # closes the output: the reader gets every line the session sent, then EOF
        th.join(HANG_S)
        stop.set()
    xyz, ex = _parse_out(lines)
    assert len(xyz) == len(values) and session.stats.malformed == 0
    np.testing.assert_array_equal(ex["SEQ"], np.arange(len(values)))
    wire = (values / 1e-3) * 1e-3  # what the server reads: mm on the wire, metres inside
    vel = np.diff(wire, axis=0) / dt
    refs = offline(toy_bundle, vel, dt, config, p_wire=wire)
    reach = ex["REACH"].astype(int)
    got = {r: xyz[reach == r] for r in np.unique(reach) if r >= 0}
    _check_reaches(got, refs, "p", scale=1e-3, c={r: ex["C"][reach == r] for r in got})
    # Each reach's output ends with the END flag.
    for r in got:
        assert int(ex["FLAGS"][reach == r][-1]) & END


# --- robustness ---------------------------------------------------------------------------------------------------

def test_the_segmenters_speed_filter_is_scipys_sosfilt_started_at_rest():
    """One sample at a time in plain floats, the speed is what scipy.signal.sosfilt gives for the whole signal,
    started at rest at the first sample's value (as the segmenter was written before, one sosfilt call a sample)."""
    import scipy.signal

    from kinencode.live.segment import ReachSegmenter

    rng = np.random.default_rng(2)
    v = np.cumsum(rng.normal(0.0, 0.05, (400, 3)), axis=0)
    seg = ReachSegmenter(0.01, smooth_hz=8.0)
    got = [(seg.update(x), seg.speed)[1] for x in v]
    speed = np.linalg.norm(v, axis=1)
    sos = scipy.signal.butter(2, 8.0 / 50.0, output="sos")
    expected, _ = scipy.signal.sosfilt(sos, speed, zi=scipy.signal.sosfilt_zi(sos) * speed[0])
    np.testing.assert_allclose(got, np.abs(expected), rtol=1e-13, atol=1e-15)


def test_line_parser_counts_malformed_lines_and_keeps_partial_ones():
    buf = LineBuffer()
    good, bad = buf.feed(b"X=1 Y=2 Z=3; 0.01\nX=1 Y=2; 0.01\ngarbage\nX=nan Y=0 Z=0; 0.01\nX=1 Y=2 Z=3; -0.01\nX=4 Y=")
    assert good == [(1.0, 2.0, 3.0, 0.01)] and bad == 4
    good, bad = buf.feed(b"5 Z=6; 0.01; C=0.5 SEQ=3\r\n\n")
    assert good == [(4.0, 5.0, 6.0, 0.01)] and bad == 0
    _, bad = buf.feed(b"x" * 5000)  # an endless line is dropped, the buffer stays bounded
    assert bad == 1 and buf.feed(b"\n") == ([], 0)


def test_tcp_malformed_lines_and_a_burst_of_1000_samples(toy_bundle, trials):
    config = LiveConfig(kind="position", unit="mm")
    session, lines, stop, th = _start_tcp(toy_bundle, config)
    values, dt = replay_signal(trials, "position", rest_s=3.0)
    assert len(values) >= 1000
    values = values[:1000]
    try:
        from kinencode.live.protocol import format_sample

        payload = [format_sample(v / 1e-3, dt) for v in values]
        garbage = [b"hello\n", b"X=1 Y=2 Z=; 0.01\n", b"X=1 Y=2 Z=3; 0.01 extra\n", b"\xff\xfe\n",
                   b"X=inf Y=0 Z=0; 0.01\n"]
        for i, g in enumerate(garbage):
            payload.insert(100 + 37 * i, g)
        sock = socket.create_connection(("127.0.0.1", session.ports["input"]))
        sock.sendall(b"".join(payload))  # 1000 samples (and 5 bad lines) in one write
        assert lines.wait_for(1000)
        sock.close()
    finally:
        session.stop()  # closes the output: the reader gets every line the session sent, then EOF
        th.join(HANG_S)
        stop.set()
    assert session.error is None
    assert session.stats.malformed == len(garbage)
    assert session.stats.samples_in == 1000
    _, ex = _parse_out(lines)
    seq = ex["SEQ"][ex["SEQ"] >= 0].astype(int)
    np.testing.assert_array_equal(seq, np.arange(1000))


def test_a_gap_is_filled_and_a_long_gap_ends_the_reach(toy_bundle, trials):
    config = LiveConfig(kind="velocity", max_gap=5)
    values, dt = replay_signal(trials[:1], "velocity", rest_s=0.5)
    cut = segment_reaches(values, dt, config, toy_bundle.horizon)[0]
    mid = (cut[0] + cut[1]) // 2
    # Dropped samples mid-reach (3 <= max_gap): filled by interpolation, the alterer stays on the real clock.
    eng = LiveEngine(toy_bundle, config)
    out = []
    for k, v in enumerate(values):
        if mid <= k < mid + 3:
            continue
        out += eng.feed(v, k * dt)
    assert eng.stats.gaps == 1 and eng.stats.filled == 3
    filled = [o for o in out if o.flags & FILLED]
    assert len(filled) == 3 and all(o.seq == -1 and o.flags & REACH for o in filled)
    np.testing.assert_allclose([o.t for o in filled], [(mid + i) * dt for i in range(3)])
    reach = [o for o in out if o.reach == 0]
    # The filled samples are the linear interpolation between the samples around the gap.
    ref_in = values.copy()
    for i in range(3):
        f = (i + 1) / 4
        ref_in[mid + i] = values[mid - 1] + f * (values[mid + 3] - values[mid - 1])
    ref = offline(toy_bundle, ref_in, dt, config)[0]
    np.testing.assert_allclose([o.velocity for o in reach], ref["v"][:len(reach)], rtol=1e-12, atol=1e-15)
    # A gap longer than max_gap: the reach ends there (its tail flushed at once), the stream restarts.
    eng = LiveEngine(toy_bundle, config)
    out = []
    for k, v in enumerate(values):
        if mid <= k < mid + 20:
            continue
        out += eng.feed(v, k * dt)
    assert eng.stats.gap_restarts == 1 and eng.stats.stalls == 1
    first = [o for o in out if o.reach == 0]
    assert first[-1].flags & END and first[-1].flags & STALLED
    assert all(o.t < (mid + 20) * dt for o in first if not o.flags & STALLED)


def test_a_disconnect_mid_reach_ends_it_cleanly_and_the_next_client_works(toy_bundle, trials):
    config = LiveConfig(kind="position", unit="mm")
    session, lines, stop, th = _start_tcp(toy_bundle, config)
    values, dt = replay_signal(trials[:1], "position", rest_s=0.5)
    cut = segment_reaches(np.diff(values, axis=0) / dt, dt, config, toy_bundle.horizon)[0]
    half = (cut[0] + cut[1]) // 2
    try:
        replay(values[:half], dt, transport="tcp", unit="mm", port=session.ports["input"], speed=4.0, wait_s=HANG_S)
        assert session.stats.wait_for(lambda: session.stats.stalls == 1, HANG_S)  # the client hung up mid-reach
        n_first = len(lines)
        replay(values, dt, transport="tcp", unit="mm", port=session.ports["input"], speed=4.0, wait_s=HANG_S)
        assert lines.wait_for(n_first + len(values))
    finally:
        session.stop()  # closes the output: the reader gets every line the session sent, then EOF
        th.join(HANG_S)
        stop.set()
    assert session.error is None and session.stats.connections == 2
    _, ex = _parse_out(lines)
    reach, flags = ex["REACH"].astype(int), ex["FLAGS"].astype(int)
    first = flags[reach == 0]
    assert first[-1] & END and np.all(first[ex["SEQ"][reach == 0] < 0] & STALLED)
    # The cut reach is complete: the human part up to the disconnect plus the whole tail.
    assert (first & REACH).sum() == half - 1 - cut[0] and (first & TAIL).sum() > 0
    assert session.stats.reaches >= 2 and (reach > 0).any()


def test_a_stalled_lsl_stream_ends_the_reach(toy_bundle, trials):
    config = LiveConfig(kind="velocity")
    values, dt = replay_signal(trials[:1], "velocity", rest_s=0.5)
    cut = segment_reaches(values, dt, config, toy_bundle.horizon)[0]
    name = f"{TAG}_stall"
    with LiveSession(toy_bundle, config, source="lsl", stream=f"{name}_in", name=name, robot=None, stall_s=0.2) as s:
        replay(values, dt, transport="lsl", kind="velocity", name=f"{name}_in", speed=4.0, limit=cut[0] + 30,
               wait_s=HANG_S)
        assert s.stats.wait_for(lambda: s.stats.stalls == 1, HANG_S)
        assert not s.engine.active
        snap = s.monitor.snapshot()
    assert s.error is None
    assert snap["reach"] == 0 and snap["flags"][-1] & END and snap["flags"][-1] & STALLED


def test_memory_is_bounded_over_a_long_stream(toy_bundle, trials):
    """An hour-like stream through the engine: per-reach state is dropped, the monitor and reach length are capped."""
    config = LiveConfig(kind="velocity", monitor_samples=300)
    monitor = LiveMonitor(300)
    eng = LiveEngine(toy_bundle, config, monitor=monitor)
    values, dt = replay_signal(trials, "velocity", rest_s=0.5)
    k = 0
    for _ in range(8):
        for v in values:
            eng.feed(v, k * dt)
            k += 1
    # A movement that never stops is cut at max_reach (4 × horizon by default).
    steady = np.array([0.0, 0.3, 0.0])
    lengths = []
    for _ in range(3 * eng.max_reach):
        eng.feed(steady, k * dt)
        k += 1
        if eng.alterer is not None:
            lengths.append(eng.alterer.t)
    assert max(lengths) <= eng.max_reach + toy_bundle.horizon
    assert len(monitor.snapshot()["t"]) <= 300
    assert eng.stats.reaches >= 8 * 3


def test_monitor_is_readable_from_another_thread(toy_bundle, trials):
    monitor = LiveMonitor()
    eng = LiveEngine(toy_bundle, LiveConfig(kind="velocity"), monitor=monitor)
    values, dt = replay_signal(trials[:2], "velocity", rest_s=0.5)
    seen = []
    done = threading.Event()

    def watch():
        while not done.is_set():
            seen.append(monitor.snapshot()["version"])

    th = threading.Thread(target=watch)
    th.start()
    for k, v in enumerate(values):
        eng.feed(v, k * dt)
    done.set()
    th.join()
    last = monitor.snapshot("last")
    assert last["reach"] == 0 and len(last["t"]) == len(last["c"]) > 0
    assert seen == sorted(seen)


def test_bench_live_records_p99_and_median(toy_bundle, toy_study):
    from kinencode.bench.live import bench_live

    rec, joints = bench_live(toy_bundle, toy_study, n_samples=300, robot="panda")
    assert rec["name"] == "live.end_to_end_p99" and rec["unit"] == "ms"
    d = rec["detail"]
    assert d["received"] >= 290 and 0 < d["median_ms"] <= rec["value"] and d["ik"]
    # The joint stream answers the same inputs. (That each altered sample gets its joints, in order, is tested
    # without the transports in test_the_joint_stream_is_the_ik_of_the_altered_stream_inline_or_threaded; here the
    # two streams arrive on two reader threads, whose order under load is the scheduler's: a loaded clean-clone run
    # measured the joints' median at 0.79 ms against the wrist's 1.88 ms.)
    assert joints["name"] == "live.joints.end_to_end_p99" and 250 <= d["joints_received"] <= d["received"]
    assert 0 < d["joints_median_ms"] <= joints["value"]
    # The same run measured liblsl alone (one hop, and a relay: the floor of the chain) and the IK-thread design.
    assert 0 < d["lsl_hop_median_ms"] <= d["lsl_hop_p99_ms"] and 0 < d["lsl_relay_median_ms"] <= d["lsl_relay_p99_ms"]
    assert 0 < joints["detail"]["ik_thread_joints_median_ms"] <= joints["detail"]["ik_thread_joints_p99_ms"]
    # And kinencode's own work per sample, back to back and after the stream's idle time, as it runs live.
    for name in ("warm", "after_idle"):
        assert 0 < d[f"work_{name}_median_ms"] <= d[f"work_{name}_p99_ms"] < rec["value"] * 10


@pytest.mark.parametrize("ik_thread", [False, True])
def test_the_joint_stream_is_the_ik_of_the_altered_stream_inline_or_threaded(toy_bundle, trials, ik_thread):
    """Inline (the default) or in a thread of its own, each altered sample's joints are the warm-started IK of its
    wrist position, in order, one per altered sample."""
    from kinencode.robots.ik import solve_trajectory

    got = []
    session = LiveSession(toy_bundle, LiveConfig(kind="velocity"), source="tcp", sink="tcp", robot="panda", port=0,
                          out_port=0, joint_port=0, ik_thread=ik_thread)
    sent = []
    session.on_sample = lambda s: sent.append(s.position.copy())
    original = session._send_joints
    all_sent = threading.Event()

    def send_joints(t, seq, p):
        original(t, seq, p)
        got.append(session.q.copy())
        if len(got) >= len(sent):
            all_sent.set()

    session._send_joints = send_joints
    values, dt = replay_signal(trials[:1], "velocity", rest_s=0.2)
    for k, v in enumerate(values):
        session._feed(v, k * dt)
    if ik_thread:
        session.start()
        assert all_sent.wait(HANG_S)  # the IK thread answered every sample
        session.stop()
    assert len(sent) > 20 and len(got) == len(sent)
    q = None
    for p, q_got in zip(sent, got):
        res = solve_trajectory(session.robot, p[None], q0=q, iters=session.ik_iters,
                               first_iters=100 if q is None else session.ik_iters)
        q = res.q[0]
        np.testing.assert_allclose(q_got, q, atol=1e-12)


def _live_chain(tmp_path, bundle, study, run_code: str) -> tuple[str, list[str], int]:
    """`kinencode live run` (the process ``run_code`` starts, given the bundle folder as argv[1]; it must pick free
    ports, print them, and stop by HANG_S at the latest) and `kinencode live replay` as processes: replay → TCP →
    live → TCP → this reader. The run's first line, the lines read, and the number of samples replayed."""
    import subprocess
    import sys

    from kinencode.io import write
    from kinencode.model.bundle import save_bundle

    bundle_dir = save_bundle(bundle, tmp_path / "bundle")
    data = tmp_path / "study.csv"
    write(study, data)
    ids = [t.id for t in study if t.label == 0][:2]
    env = dict(os.environ)
    run = subprocess.Popen([sys.executable, "-c", run_code, str(bundle_dir)], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    printed, log, reader_taken = queue.Queue(), [], threading.Event()

    def read_stdout():
        for line in run.stdout:
            printed.put(line)
        printed.put("")

    def read_log():
        for line in run.stderr:
            log.append(line)
            if "TCP output client" in line:
                reader_taken.set()

    for fn in (read_stdout, read_log):
        threading.Thread(target=fn, daemon=True).start()
    try:
        up = printed.get(timeout=HANG_S)
        assert up.startswith("kinencode live: reading"), up + "".join(log)
        ports = {k: int(v) for k, v in re.findall(r"(input|output) port (\d+)", up)}
        reader = socket.create_connection(("127.0.0.1", ports["output"]), timeout=HANG_S)
        assert reader_taken.wait(HANG_S), "".join(log)  # the command took the reader: no output is sent before
        rep = subprocess.run([sys.executable, "-c", "import sys; from kinencode.cli.live import live_replay; "
                              "live_replay(data=sys.argv[1], trial=tuple(sys.argv[2:]), transport='tcp', "
                              f"port={ports['input']}, speed=4.0, rest=0.5)", str(data), *ids], env=env,
                             capture_output=True, text=True, timeout=HANG_S)
        assert rep.returncode == 0, rep.stdout + rep.stderr
        n_sent = int(rep.stdout.strip().split()[-2])
        buf = b""
        reader.settimeout(HANG_S)  # only a hang reaches it: every line comes, or the command closes the socket
        while buf.count(b"\n") < n_sent:
            chunk = reader.recv(1 << 16)
            if not chunk:
                break
            buf += chunk
        reader.close()
    finally:
        run.terminate()
        run.wait(HANG_S)
    return up, [x for x in buf.decode().splitlines() if x], n_sent


def test_cli_functions_run_the_chain_over_tcp(toy_bundle, toy_study, tmp_path):
    """`kinencode live run` and `kinencode live replay` as processes: replay → TCP → live → TCP → a reader."""
    up, lines, n_sent = _live_chain(tmp_path, toy_bundle, toy_study,
                                    "import sys; from kinencode.cli.live import live_run; "
                                    "live_run(bundle=sys.argv[1], source='tcp', port=0, out_port=0, robot='none', "
                                    f"duration={HANG_S})")
    assert len(lines) >= n_sent
    _, ex = _parse_out(lines)
    assert (ex["REACH"] >= 0).any() and ex["SEQ"].max() == n_sent - 1
    # No method named: the smooth scheme, with its corrector where the bundle has one for e_des = 1.
    default = "online_smooth_corrector" if 1 in toy_bundle.correctors["smooth"] else "online_smooth"
    assert f"method {default};" in up


@pytest.fixture
def toy_online():
    """The registry with the toy online method added, and `kinencode live run`'s module re-read from it."""
    import importlib

    import toy_online as toy

    import kinencode.cli.live as live_cli
    from kinencode.alter.registry import METHODS

    toy.register()
    try:
        yield importlib.reload(live_cli), toy
    finally:
        del METHODS[toy.TOY_ONLINE.name]
        importlib.reload(live_cli)


def test_a_toy_online_method_of_the_registry_is_a_choice_of_live_run_and_alters_its_stream(
        toy_online, toy_bundle, toy_study, tmp_path, capsys):
    """One registry entry (an alterer class) is all a new online method needs to reach `kinencode live run`."""
    from kinencode.cli import entrypoint

    _, toy = toy_online
    with pytest.raises(SystemExit) as e:
        entrypoint(["live", "run", "--help"])
    assert e.value.code == 0 and "toy_half_stream" in capsys.readouterr().out
    tests = str(Path(__file__).parent)
    up, lines, n_sent = _live_chain(
        tmp_path, toy_bundle, toy_study,
        f"import sys; sys.path.insert(0, {tests!r}); import toy_online; toy_online.register(); "
        "from kinencode.cli import entrypoint; entrypoint(['live', 'run', '--bundle', sys.argv[1], '--method', "
        f"'toy_half_stream', '--source', 'tcp', '--port', '0', '--out-port', '0', '--robot', 'none', '--duration', "
        f"'{HANG_S}'])")
    assert "method toy_half_stream;" in up
    _, ex = _parse_out(lines)
    assert ex["SEQ"].max() == n_sent - 1
    # Every reach streams the toy's c: the person's movement (c = 1) before T0, then c = 0.5 to its end.
    t0 = 10
    reaches = [ex["C"][ex["REACH"] == r] for r in np.unique(ex["REACH"]) if r >= 0]
    assert any(len(c) > t0 for c in reaches)
    for c in reaches:
        np.testing.assert_array_equal(c, np.where(np.arange(len(c)) < t0, 1.0, toy.TOY_C))
    # The whole-trial run (evaluate's and the app's) goes through the same alterer.
    from kinencode.alter.registry import alter

    whole = alter(toy_bundle, toy_study.partition(1)[1][0], "toy_half_stream")
    np.testing.assert_array_equal(whole.c, np.where(np.arange(len(whole.c)) < t0, 1.0, toy.TOY_C))


def test_without_the_entry_live_run_refuses_the_toy_name(capsys):
    from kinencode.cli import entrypoint

    with pytest.raises(SystemExit) as e:
        entrypoint(["live", "run", "--method", "toy_half_stream", "--duration", "0"])
    assert e.value.code == 2 and "toy_half_stream" in capsys.readouterr().err


def test_lsl_in_tcp_out(toy_bundle, trials):
    """The output may go over the other transport: LSL wrist stream in, TCP lines out."""
    config = LiveConfig(kind="velocity", unit="m")
    values, dt = replay_signal(trials[:1], "velocity", rest_s=0.5)
    name = f"{TAG}_cross"
    session, lines, stop, th = None, _Lines(), threading.Event(), None
    last_in = threading.Event()  # the session answered the last input: the replay's outlet may go
    session = LiveSession(toy_bundle, config, source="lsl", sink="tcp", stream=f"{name}_in", name=name, robot=None,
                          out_port=0, on_sample=lambda s: s.seq == len(values) - 1 and last_in.set()).start()
    ready = threading.Event()
    th = threading.Thread(target=_tcp_collect, args=(session.ports["output"], stop, lines, ready), daemon=True)
    th.start()
    try:
        assert ready.wait(HANG_S)
        assert session.wait_for_output_client(HANG_S)
        replay(values, dt, transport="lsl", kind="velocity", name=f"{name}_in", speed=4.0, wait_s=HANG_S,
               until=last_in)
        assert lines.wait_for(len(values))
    finally:
        stop.set()
        th.join(HANG_S)
        session.stop()
    xyz, ex = _parse_out(lines[:len(values)])
    np.testing.assert_array_equal(ex["SEQ"], np.arange(len(values)))
    ref = offline(toy_bundle, values, dt, config)
    reach = ex["REACH"].astype(int)
    _check_reaches({r: xyz[reach == r] for r in np.unique(reach) if r >= 0}, ref, "v")
