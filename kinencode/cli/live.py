"""`kinencode live run` and `kinencode live replay` (tyro-friendly signatures; the CLI module registers them)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from kinencode.alter.registry import online_methods
from kinencode.robots.registry import ROBOTS

__all__ = ["LiveMethodName", "live_replay", "live_run"]

LiveMethodName = Literal[("auto", *online_methods())]  # type: ignore[valid-type]
"""``--method``'s choices: auto and the online methods of :data:`kinencode.alter.registry.METHODS`, read when this
module is imported."""

RobotOrNone = Literal[(*ROBOTS, "none")]  # type: ignore[valid-type]
"""A name of :data:`kinencode.robots.registry.ROBOTS`, or "none" (no IK)."""


def live_run(
    bundle: Path | None = None,
    source: Literal["lsl", "tcp"] = "lsl",
    sink: Literal["same", "lsl", "tcp", "both"] = "same",
    stream: str = "kinencode_wrist",
    name: str = "kinencode",
    kind: Literal["position", "velocity"] = "position",
    unit: Literal["mm", "cm", "m"] | None = None,
    e_des: Literal[0, 1] = 1,
    method: LiveMethodName = "auto",
    robot: RobotOrNone = "panda",
    host: str = "127.0.0.1",
    port: int = 7007,
    out_port: int = 7008,
    joint_port: int = 7009,
    t0: int = 10,
    delta_t: int = 10,
    max_gap: int = 10,
    stall_s: float = 0.25,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.05),
    duration: float | None = None,
    machine_only: bool = False,
) -> None:
    """Alter a live wrist stream: LSL or TCP in; altered wrist (+ c, ε̂) and joint angles out, sample by sample.

    Args:
        bundle: the bundle folder (default: the embedded one).
        source: lsl (an inlet on the stream named --stream) or tcp (a line server on host:port).
        sink: where the outputs go: the same transport as the input, lsl, tcp or both.
        stream: name of the LSL wrist stream to read.
        name: prefix of the output streams (LSL <name>_altered and <name>_joints).
        kind: the input samples are wrist positions or velocities (the output is the same kind).
        unit: length unit on the wire; default m for LSL, mm for TCP (the line protocol's).
        e_des: 1 adds the information, 0 removes it.
        method: the online method that alters each reach (`kinencode alter --help` lists them): online_smooth is
            the smooth scheme (no kink at T0, at a change of c or when the correction engages), online the paper's
            Sec. III-C, *_corrector with the scheme's corrector for e_des; auto: online_smooth_corrector where the
            bundle has that corrector for e_des, online_smooth otherwise.
        robot: the arm or avatar whose joint angles are streamed; none: no IK.
        host: TCP interface; 127.0.0.1 unless you mean to serve other machines.
        port: TCP input port.
        out_port: TCP port of the altered stream.
        joint_port: TCP port of the joint stream.
        t0: T0 of the online scheme [samples].
        delta_t: ΔT of the online scheme [samples].
        max_gap: dropped input samples filled by interpolation; a longer gap ends the reach.
        stall_s: no input for this long [s] during a reach ends it.
        origin: with velocity input, the lab-frame position [m] the wrist path is integrated from (for the IK).
        duration: stop after this many seconds (default: run until Ctrl-C).
        machine_only: keep LSL on this machine (resolve scope machine, loopback only).
    """
    import logging

    from kinencode.alter.online import OnlineConfig
    from kinencode.defaults import load_bundle
    from kinencode.live.config import LiveConfig
    from kinencode.live.session import LiveSession

    if machine_only:
        from kinencode.live.transport_lsl import machine_only_config

        machine_only_config()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    b = load_bundle(bundle)
    config = LiveConfig(kind=kind, unit=unit or ("mm" if source == "tcp" else "m"), e_des=e_des,
                        online=OnlineConfig(t0=t0, delta_t=delta_t), max_gap=max_gap, origin=tuple(origin),
                        method=None if method == "auto" else method)
    session = LiveSession(b, config, source=source, sink=sink, stream=stream, name=name,
                          robot=None if robot == "none" else robot, host=host, port=port, out_port=out_port,
                          joint_port=joint_port, stall_s=stall_s)
    _run(session, f"LSL stream {stream!r}" if source == "lsl" else f"TCP {host}:{session.ports['input']}", duration)


def _run(session, where: str, duration: float | None) -> None:
    """Run a live session for ``duration`` [s] (None: until Ctrl-C), saying what it reads and writes, then its
    counters."""
    import dataclasses

    ports = ", ".join(f"{k} port {v}" for k, v in session.ports.items())
    print(f"kinencode live: reading {where}; method {session.engine.method}; outputs: {session.sink}"
          f"{' (' + ports + ')' if ports else ''}; Ctrl-C stops", flush=True)
    try:
        with session:
            session.wait(duration)
    except KeyboardInterrupt:
        pass
    print("kinencode live: " + ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(session.stats).items()))


def live_replay(
    data: Path | None = None,
    trial: tuple[str, ...] = (),
    transport: Literal["lsl", "tcp"] = "lsl",
    kind: Literal["position", "velocity"] = "position",
    unit: Literal["mm", "cm", "m"] | None = None,
    stream: str = "kinencode_wrist",
    host: str = "127.0.0.1",
    port: int = 7007,
    rest: float = 1.0,
    speed: float = 1.0,
    loop: bool = False,
    machine_only: bool = False,
    allow_truncated: bool = False,
) -> None:
    """Publish recorded trials at their real rate (LSL outlet or TCP client), to drive `kinencode live run`.

    Args:
        data: the study holding the trials (default: the embedded one).
        trial: trial ids to replay, in order; default: the first five not labelled as encoding.
        transport: lsl (an outlet named --stream) or tcp (connect to a live server at host:port).
        kind: publish positions or velocities.
        unit: length unit on the wire; default m for LSL, mm for TCP.
        stream: LSL stream name.
        host: TCP server host.
        port: TCP server port.
        rest: rest between trials [s] (with positions the hand also returns to the next start).
        speed: playback speed (1 = real time).
        loop: replay until Ctrl-C.
        machine_only: keep LSL on this machine (resolve scope machine, loopback only).
        allow_truncated: a C3D study cut short (fewer frames than it says): read the frames it holds, with a warning.
    """
    from kinencode.defaults import load_study
    from kinencode.live.replay import replay, replay_signal

    if machine_only:
        from kinencode.live.transport_lsl import machine_only_config

        machine_only_config()
    study = load_study(data, allow_truncated=allow_truncated)
    trials = [study.by_id(t) for t in trial] if trial else [t for t in study if t.label != 1][:5]
    values, dt = replay_signal(trials, kind, rest_s=rest)
    print(f"kinencode live replay: {len(trials)} trial(s), {len(values)} samples at {1 / dt:g} Hz over {transport}",
          flush=True)
    try:
        n = replay(values, dt, transport=transport, unit=unit or ("mm" if transport == "tcp" else "m"), kind=kind,
                   name=stream, host=host, port=port, speed=speed, loop=loop)
    except KeyboardInterrupt:
        return
    print(f"kinencode live replay: sent {n} samples")
