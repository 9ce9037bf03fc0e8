"""End-to-end latency of the live path (``live.end_to_end_p99``) and a memory soak.

On 127.0.0.1, in two processes as when deployed: a device process publishes trials at 100 Hz (the replay) and
reads the altered and the joint streams (a robot's or an avatar's reader); the session, alone in this process,
alters them (corrector when the bundle has one, IK on). The latency of a sample is its arrival at the reader minus
the moment the device pushed the input sample it answers (``time.monotonic``, the system's one monotonic clock in
both processes); filled and stall-flushed samples, which answer no input push, are left out.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import threading
import time
from typing import Any

import numpy as np

from kinencode.alter.registry import lookup
from kinencode.bench.records import Record, memory_mb, record
from kinencode.live.config import LiveConfig
from kinencode.live.protocol import parse_extras
from kinencode.live.replay import replay, replay_signal
from kinencode.live.sample import FILLED, STALLED
from kinencode.live.session import LiveSession

__all__ = ["bench_live", "measure_latency", "rss_mb", "run", "session_work", "soak", "soak_records"]


def _read_outputs(transport: str, where: dict[str, Any], lsl_config: str | None, ready, stop, conn,
                  device: dict[str, Any] | None = None) -> None:
    """The reader process: every altered sample (seq, time stamp, arrival) and joint sample (LSL: the altered sample's
    time stamp; TCP: its seq; and the arrival) until ``stop``, sent back through ``conn``. With ``device`` (the
    arguments of :func:`kinencode.live.replay.replay`), this process is also the motion-capture device: it publishes
    the input once its readers are connected, records when it pushed each sample, and stops by itself."""
    if lsl_config:
        os.environ["LSLAPICFG"] = lsl_config
    altered: list[tuple[int, float, float]] = []
    joints: list[tuple[float, float]] = []
    threads = []
    opened = []

    def lsl_reader(name: str, on_sample) -> None:
        import pylsl

        inlet = pylsl.StreamInlet(pylsl.resolve_byprop("name", name, 1, 20.0)[0], max_buflen=10, max_chunklen=1)
        inlet.open_stream(20.0)
        opened.append(name)
        while not stop.is_set():
            x, ts = inlet.pull_sample(0.05)
            if x is not None:
                on_sample(x, ts, time.monotonic())

    def tcp_reader(port: int, on_line) -> None:
        sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        sock.settimeout(0.05)
        opened.append(port)
        buf = b""
        while not stop.is_set():
            try:
                data = sock.recv(1 << 16)
            except TimeoutError:
                continue
            if not data:
                break
            now = time.monotonic()
            buf += data
            *lines, buf = buf.split(b"\n")
            for line in lines:
                on_line(parse_extras(line.decode()), now)
        sock.close()

    def on_altered_lsl(x, ts: float, now: float) -> None:
        if not int(x[6]) & (FILLED | STALLED):
            altered.append((int(x[7]), ts, now))

    def on_altered_tcp(ex: dict[str, float], now: float) -> None:
        if not int(ex["FLAGS"]) & (FILLED | STALLED):
            altered.append((int(ex["SEQ"]), 0.0, now))

    if transport == "lsl":
        targets = [(lsl_reader, where["altered"], on_altered_lsl)]
        if where["joints"] is not None:
            targets.append((lsl_reader, where["joints"], lambda x, ts, now: joints.append((ts, now))))
    else:
        targets = [(tcp_reader, where["altered"], on_altered_tcp)]
        if where["joints"] is not None:
            targets.append((tcp_reader, where["joints"], lambda ex, now: joints.append((float(ex["SEQ"]), now))))
    for fn, target, callback in targets:
        th = threading.Thread(target=fn, args=(target, callback), daemon=True)
        th.start()
        threads.append(th)
    deadline = time.monotonic() + 30
    while len(opened) < len(targets) and time.monotonic() < deadline:
        time.sleep(0.01)
    ready.set()
    pushed: list[tuple[int, float]] = []
    sent = 0
    if device is not None:
        time.sleep(0.3)  # let the readers' connections settle (LSL outlets accept asynchronously)
        sent = replay(on_push=lambda k, now: pushed.append((k, now)), **device)
        time.sleep(0.3)
        stop.set()
    stop.wait()
    for th in threads:
        th.join(5)
    conn.send({"altered": altered, "joints": joints, "pushed": pushed, "sent": sent})
    conn.close()


def rss_mb() -> float:
    """Resident memory of this process [MB] (Linux /proc; NaN elsewhere)."""
    return memory_mb("VmRSS")


def _trials(bundle, study, n: int = 20):
    if study is None:
        from kinencode.defaults import load_study

        study = load_study(None)
    pool = [t for t in study if t.label == 0] or list(study)  # the trials e_des = 1 alters
    return pool[:n]


def measure_latency(bundle, study=None, *, n_samples: int = 10_000, transport: str = "lsl", robot: str | None = "panda",
                    corrector: bool | None = None, kind: str = "position", rest_s: float = 0.5,
                    progress_every: float | None = None, ik_thread: bool = False) -> dict[str, Any]:
    """Replay → transport → live session → transport → reader, n_samples at the bundle's rate; latencies [ms] etc."""
    if transport == "lsl" and "LSLAPICFG" not in os.environ:
        from kinencode.live.transport_lsl import machine_only_config

        machine_only_config(session=f"kinencode-bench-{os.getpid()}")
    values, dt = replay_signal(_trials(bundle, study), kind, rest_s=rest_s)
    unit = "m" if transport == "lsl" else "mm"
    config = LiveConfig(kind=kind, unit=unit, method={None: None, True: "online_smooth_corrector",
                                                      False: "online_smooth"}[corrector])
    tag = f"kinencode_bench_{os.getpid()}_{time.monotonic_ns() % 10**6}"
    pushed = np.full(n_samples, np.nan)
    arrival = np.full(n_samples, np.nan)  # preallocated: the harness itself does not grow during a soak
    joint_arrival = np.full(n_samples, np.nan)

    session = LiveSession(bundle, config, source=transport, stream=f"{tag}_in", name=tag, robot=robot, port=0,
                          out_port=0, joint_port=0, ik_thread=ik_thread)
    rss0 = rss_mb()
    session.start()
    # The device (the replay) and the readers are a process of their own, as a motion-capture system and a robot
    # or an avatar would be: here, a replay or reader thread would wait for this process's interpreter lock (held,
    # e.g., by the ε̂ call that follows every tenth sample) before it could push or stamp, and the figure would be
    # the harness's. The session runs alone in this process, as it does when deployed.
    ctx = multiprocessing.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    parent_end, child_end = ctx.Pipe(duplex=False)
    where = ({"altered": f"{tag}_altered", "joints": f"{tag}_joints" if robot is not None else None}
             if transport == "lsl" else
             {"altered": session.ports["output"], "joints": session.ports.get("joints") if robot is not None else None})
    device = dict(values=values, dt=dt, transport=transport, unit=unit, kind=kind, name=f"{tag}_in",
                  port=session.ports.get("input", 0), loop=True, limit=n_samples)
    reader = ctx.Process(target=_read_outputs, args=(transport, where, os.environ.get("LSLAPICFG"), ready, stop,
                                                      child_end, device), daemon=True)
    t_start = time.monotonic()
    reader.start()
    try:
        if not ready.wait(30):
            raise RuntimeError("the live bench's reader process did not connect to the session's outputs")
        timeout = n_samples * dt + 60.0
        got = parent_end.recv() if parent_end.poll(timeout) else {"altered": [], "joints": [], "pushed": [], "sent": 0}
    finally:
        stop.set()
        reader.join(10)
        if reader.is_alive():
            reader.kill()
        session.stop()
    sent = int(got["sent"])
    for k, now in got["pushed"]:
        if 0 <= k < n_samples:
            pushed[k] = now
    seq_of_time: dict[float, int] = {}
    for seq, ts, now in got["altered"]:  # (seq, time stamp, arrival), filled and stalled samples already left out
        if 0 <= seq < n_samples and np.isnan(arrival[seq]):
            arrival[seq] = now
        seq_of_time[ts] = seq
    for key, now in got["joints"]:  # LSL: the altered sample's time stamp; TCP: its seq
        seq = seq_of_time.get(key) if transport == "lsl" else int(key)
        if seq is not None and 0 <= seq < n_samples and np.isnan(joint_arrival[seq]):
            joint_arrival[seq] = now
    wall = time.monotonic() - t_start
    lat = (arrival - pushed) * 1e3
    lat = lat[np.isfinite(lat)]
    joint_lat = (joint_arrival - pushed) * 1e3
    joint_lat = joint_lat[np.isfinite(joint_lat)]
    st = session.stats.as_dict()
    joints = {} if robot is None or not len(joint_lat) else {
        "joints_received": int(len(joint_lat)), "joints_median_ms": float(np.median(joint_lat)),
        "joints_p99_ms": float(np.percentile(joint_lat, 99)), "joints_max_ms": float(joint_lat.max())}
    return {**joints, "samples": int(sent), "received": int(len(lat)), "median_ms": float(np.median(lat)),
            "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max()), "transport": transport,
            "robot": robot, "corrector": lookup(session.engine.method).corrector is not None,
            "method": session.engine.method, "ik": robot is not None, "kind": kind,
            "rate_hz": 1.0 / dt, "wall_s": wall, "rss_start_mb": rss0, "rss_end_mb": rss_mb(), "stats": st}


def lsl_floor(n_samples: int = 3_000, rate: float = 100.0) -> dict[str, float]:
    """liblsl alone on this machine, nothing of kinencode in between [ms]: samples pushed at ``rate`` on one outlet and
    read by the same reader process as the live chain's (``hop``), and relayed by a thread of this process that pulls
    each sample and pushes it on to a second outlet (what a live session does, minus the alteration), read the same
    way (``relay``). The live chain cannot be faster than ``relay``."""
    import pylsl

    if "LSLAPICFG" not in os.environ:
        from kinencode.live.transport_lsl import machine_only_config

        machine_only_config(session=f"kinencode-bench-{os.getpid()}")
    tag = f"kinencode_floor_{os.getpid()}_{time.monotonic_ns() % 10**6}"
    n_ch = 8  # the altered stream's layout: seq in the last channel, flags (0) before it
    first = pylsl.StreamOutlet(pylsl.StreamInfo(f"{tag}_a", "Bench", n_ch, rate, "double64", f"{tag}_a"))
    second = pylsl.StreamOutlet(pylsl.StreamInfo(f"{tag}_b", "Bench", n_ch, rate, "double64", f"{tag}_b"))
    stop_relay = threading.Event()
    relay_ready = threading.Event()

    def forward() -> None:
        inlet = pylsl.StreamInlet(pylsl.resolve_byprop("name", f"{tag}_a", 1, 10.0)[0], max_buflen=10, max_chunklen=1)
        inlet.open_stream(10.0)
        relay_ready.set()
        while not stop_relay.is_set():
            x, ts = inlet.pull_sample(0.05)
            if x is not None:
                second.push_sample(x, ts)

    relay = threading.Thread(target=forward, daemon=True)
    relay.start()
    ctx = multiprocessing.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    parent_end, child_end = ctx.Pipe(duplex=False)
    reader = ctx.Process(target=_read_outputs, args=("lsl", {"altered": f"{tag}_a", "joints": f"{tag}_b"},
                                                      os.environ.get("LSLAPICFG"), ready, stop, child_end), daemon=True)
    reader.start()
    relay_ready.wait(15)
    ready.wait(30)
    time.sleep(0.3)
    pushed = np.full(n_samples, np.nan)
    step, next_t = 1.0 / rate, time.monotonic()
    for k in range(n_samples):
        next_t += step
        time.sleep(max(0.0, next_t - time.monotonic()))
        pushed[k] = time.monotonic()
        first.push_sample([0.0] * (n_ch - 1) + [float(k)], pylsl.local_clock())
    time.sleep(0.3)
    stop.set()
    got = parent_end.recv() if parent_end.poll(30) else {"altered": [], "joints": []}
    reader.join(10)
    stop_relay.set()
    relay.join(5)
    hop, relayed = np.full(n_samples, np.nan), np.full(n_samples, np.nan)
    seq_of_time = {}
    for seq, ts, now in got["altered"]:
        if 0 <= seq < n_samples:
            hop[seq] = now
            seq_of_time[ts] = seq
    for ts, now in got["joints"]:
        seq = seq_of_time.get(ts)
        if seq is not None:
            relayed[seq] = now
    out: dict[str, float] = {}
    for name, arrival in (("hop", hop), ("relay", relayed)):
        lat = (arrival - pushed) * 1e3
        lat = lat[np.isfinite(lat)]
        out[f"lsl_{name}_median_ms"] = float(np.median(lat)) if len(lat) else float("nan")
        out[f"lsl_{name}_p99_ms"] = float(np.percentile(lat, 99)) if len(lat) else float("nan")
    return out


def session_work(bundle, study=None, *, n_samples: int = 1_000, robot: str | None = "panda") -> dict[str, float]:
    """What the session does for one input sample without the transports (the engine's feed, the IK of each output
    sample, the due ε̂ after it) [ms]: back to back, and with the stream's own idle time (dt) before each sample, as
    it runs live. On a shared virtual machine the second is several times the first: between samples the core goes
    idle or serves others, and the same Python runs from cold caches."""
    from kinencode.live.engine import LiveEngine
    from kinencode.robots.ik import StreamSolver
    from kinencode.robots.registry import load_robot

    values, dt = replay_signal(_trials(bundle, study), "position", rest_s=0.5)
    out: dict[str, float] = {}
    for name, idle in (("warm", 0.0), ("after_idle", float(bundle.dt))):
        engine = LiveEngine(bundle, LiveConfig(kind="position", unit="m"))
        ik = StreamSolver(load_robot(robot)) if robot is not None else None
        spent = np.empty(n_samples)
        for k in range(n_samples):
            if idle:
                time.sleep(idle)
            t = time.perf_counter()
            for s in engine.feed(values[k % len(values)], k * dt):
                if ik is not None:
                    ik.solve(s.position)
            spent[k] = time.perf_counter() - t
            engine.update_eps()
        out[f"work_{name}_median_ms"] = float(np.median(spent) * 1e3)
        out[f"work_{name}_p99_ms"] = float(np.percentile(spent, 99) * 1e3)
    return out


def bench_live(bundle, study=None, repeats: int = 1, *, n_samples: int = 10_000, transports: tuple[str, ...] = ("lsl",),
               robot: str | None = "panda", compare: bool = True) -> list[dict[str, Any]]:
    """``live.end_to_end_p99`` [ms] (LSL; ``live.tcp.end_to_end_p99`` with "tcp" in transports), median in detail."""
    out = []
    for transport in transports:
        m = measure_latency(bundle, study, n_samples=n_samples, transport=transport, robot=robot)
        prefix = "live" if transport == "lsl" else f"live.{transport}"
        detail = {k: v for k, v in m.items() if k != "p99_ms"}
        if transport == "lsl" and compare:  # liblsl's own floor, measured right after on the same machine
            detail |= lsl_floor(max(n_samples // 5, min(n_samples, 500)), 1.0 / float(bundle.dt))
            # and kinencode's own work, warm and as it runs live
            detail |= session_work(bundle, study, n_samples=min(n_samples, 1_000), robot=robot)
        out.append(record(f"{prefix}.end_to_end_p99", m["p99_ms"], "ms", target_ms=1.0, **detail))
        if "joints_p99_ms" in m and not compare:
            out.append(record(f"{prefix}.joints.end_to_end_p99", m["joints_p99_ms"], "ms", target_ms=1.5,
                              what="input sample pushed -> its joint angles received (IK inline)", **detail))
        elif "joints_p99_ms" in m:
            # What dominates the joint stream: the same chain with the IK handed to a thread of its own (the
            # previous design), run right after on a fifth of the samples.
            threaded = measure_latency(bundle, study, n_samples=max(n_samples // 5, min(n_samples, 500)),
                                       transport=transport, robot=robot, ik_thread=True)
            out.append(record(f"{prefix}.joints.end_to_end_p99", m["joints_p99_ms"], "ms", target_ms=1.5,
                              what="input sample pushed -> its joint angles received (IK inline, after the wrist "
                                   "sample went out)", ik_thread_joints_p99_ms=threaded.get("joints_p99_ms"),
                              ik_thread_joints_median_ms=threaded.get("joints_median_ms"),
                              ik_thread_wrist_p99_ms=threaded["p99_ms"], **detail))
    return out


def soak(bundle, study=None, *, minutes: float = 10.0, transport: str = "lsl", robot: str | None = "panda",
         every_s: float = 30.0) -> dict[str, Any]:
    """Run the live chain at 100 Hz for ``minutes``; RSS [MB] sampled every ``every_s`` and the latency figures."""
    samples: list[tuple[float, float]] = []
    stop = threading.Event()

    def sampler() -> None:
        t0 = time.monotonic()
        while not stop.wait(every_s):
            samples.append((time.monotonic() - t0, rss_mb()))

    th = threading.Thread(target=sampler, daemon=True)
    th.start()
    rate = 1.0 / float(bundle.dt)
    try:
        m = measure_latency(bundle, study, n_samples=int(minutes * 60 * rate), transport=transport, robot=robot)
    finally:
        stop.set()
    m["rss_trace_mb"] = samples
    return m


def run(bundle, study, repeats: int, quick: bool) -> list[Record]:
    """The ``live`` group: end-to-end p99 over LSL and over TCP."""
    # --quick checks that the chain runs: fewer samples, and no floor or IK-thread comparison runs.
    return bench_live(bundle, study, transports=("lsl", "tcp"), n_samples=500 if quick else 8_000, compare=not quick)


def soak_records(bundle, study=None, *, minutes: float = 60.0, robot: str | None = "panda") -> list[Record]:
    """``live.soak.tcp`` and ``live.soak.lsl``: both transports soaked at once for ``minutes`` at the bundle's rate.

    The value is the number of input samples whose altered sample never arrived (the target is 0); the detail has
    samples in and out, the session's error counters, the latency figures and RSS [MB] at the start, the end and
    every 30 s (the whole process: both sessions and their readers).
    """
    results: dict[str, dict[str, Any]] = {}
    errors: dict[str, str] = {}

    def one(transport: str) -> None:
        try:
            results[transport] = soak(bundle, study, minutes=minutes, transport=transport, robot=robot)
        except Exception as e:  # noqa: BLE001 - a soak reports its failure as a figure, it does not hide it
            errors[transport] = f"{type(e).__name__}: {e}"

    threads = [threading.Thread(target=one, args=(t,), name=f"soak-{t}") for t in ("tcp", "lsl")]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    out = []
    for transport in ("tcp", "lsl"):
        if transport in errors:
            out.append(record(f"live.soak.{transport}", float("nan"), "samples lost", error=errors[transport],
                              minutes=minutes))
            continue
        m = results[transport]
        st = m["stats"]
        out.append(record(f"live.soak.{transport}", m["samples"] - m["received"], "samples lost", minutes=minutes,
                          samples_in=m["samples"], samples_out=m["received"], p99_ms=m["p99_ms"],
                          median_ms=m["median_ms"], max_ms=m["max_ms"],
                          session_stats=st, errors=st["errors"] + st["malformed"] + st["out_dropped"],
                          rss_start_mb=m["rss_start_mb"], rss_end_mb=m["rss_end_mb"], rss_trace_mb=m["rss_trace_mb"],
                          wall_s=m["wall_s"]))
    return out
