"""A replay source: recorded trials published at their real rate over LSL or TCP, as a mocap system would.

Between trials the hand rests (``rest_s``); with position output it also moves back to the next trial's start
(a minimum-jerk return over ``return_s``), since positions cannot jump. Samples are stamped with their scheduled
time (LSL) or sent with the nominal delta_t (TCP), like a capture system's clock, however late the process is.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from kinencode.errors import InputError
from kinencode.io.mocap import TO_METRES
from kinencode.live.protocol import format_sample

__all__ = ["replay", "replay_signal"]


def replay_signal(trials: Sequence, kind: str = "position", *, rest_s: float = 1.0,
                  return_s: float = 0.8) -> tuple[np.ndarray, float]:
    """The continuous signal a replay publishes: (N, 3) positions [m] or velocities [m/s], and dt [s]."""
    if not trials:
        raise InputError("no trials to replay")
    dt = float(trials[0].dt)
    if any(abs(t.dt - dt) > 1e-12 for t in trials):
        raise InputError("the replayed trials must share one sampling time")
    n_rest = max(1, int(round(rest_s / dt)))
    parts = []
    if kind == "velocity":
        for tr in trials:
            parts += [np.zeros((n_rest, 3)), tr.velocity]
        parts.append(np.zeros((n_rest, 3)))
        return np.concatenate(parts), dt
    if kind != "position":
        raise InputError(f"kind must be 'position' or 'velocity', got {kind!r}")
    n_ret = max(2, int(round(return_s / dt)))
    s = np.linspace(0.0, 1.0, n_ret)
    jerk = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    for i, tr in enumerate(trials):
        if i:
            a, b = parts[-1][-1], tr.position[0]
            half = np.repeat(a[None], n_rest // 2, axis=0)
            parts += [half, a + jerk * (b - a), np.repeat(b[None], n_rest - n_rest // 2, axis=0)]
        else:
            parts.append(np.repeat(tr.position[:1], n_rest, axis=0))
        parts.append(tr.position)
    parts.append(np.repeat(trials[-1].position[-1:], n_rest, axis=0))
    return np.concatenate(parts), dt


def replay(values: np.ndarray, dt: float, *, transport: str = "lsl", unit: str = "m", kind: str = "position",
           name: str = "kinencode_wrist", host: str = "127.0.0.1", port: int = 7007, speed: float = 1.0,
           loop: bool = False, wait_s: float = 30.0, per_packet: int = 1, stop: threading.Event | None = None,
           on_push: Callable[[int, float], None] | None = None, limit: int | None = None,
           until: threading.Event | None = None) -> int:
    """Publish ``values`` (N, 3) [SI] in real time; returns the number of samples sent.

    Args:
        values: the signal (see :func:`replay_signal`).
        dt: sampling time [s].
        transport: "lsl" (an outlet named ``name``) or "tcp" (a client of host:port, one line per sample).
        unit: length unit on the wire (mm, cm, m).
        kind: "position" or "velocity" (LSL metadata only).
        speed: playback speed factor (1 = real time).
        loop: start over at the end (until ``stop`` or ``limit``).
        wait_s: how long to wait for a consumer (LSL) or the server (TCP) [s].
        per_packet: TCP only: samples written per packet.
        stop: set it to stop early.
        on_push: called with (sample index, time.monotonic()) right before each sample is sent.
        limit: stop after this many samples.
        until: LSL only: after the last sample, keep the outlet until this is set (at most ``wait_s``), e.g. when
            the consumer got the last sample; without it the outlet lingers 0.2 s.
    """
    values = np.asarray(values, np.float64)
    scale = TO_METRES[unit.lower()]
    stop = stop or threading.Event()
    total = limit if limit is not None else (None if loop else len(values))
    if transport == "lsl":
        send, done, close = _lsl_outlet(name, unit, kind, dt, scale, wait_s, until)
    elif transport == "tcp":
        send, done, close = _tcp_client(host, port, dt, scale, wait_s, stop, per_packet)
    else:
        raise InputError(f"transport must be 'lsl' or 'tcp', got {transport!r}")
    try:
        k = _paced(values, dt / speed, send, stop, total, on_push)
        done()
    finally:
        close()
    return k


_Sender = tuple[Callable[[int, np.ndarray], None], Callable[[], None], Callable[[], None]]
"""send(k, row [SI]), done() after the last sample, close() in any case."""


def _nothing() -> None:
    pass


def _lsl_outlet(name: str, unit: str, kind: str, dt: float, scale: float, wait_s: float,
                until: threading.Event | None) -> _Sender:
    """An LSL outlet named ``name`` with a consumer (or a TimeoutError after wait_s [s]); samples stamped on a
    schedule of dt [s] from the first."""
    import pylsl

    info = pylsl.StreamInfo(name, "Wrist", 3, 1.0 / dt, pylsl.cf_double64, name)
    chans = info.desc().append_child("channels")
    for ch in ("x", "y", "z"):
        c = chans.append_child("channel")
        c.append_child_value("label", ch)
        c.append_child_value("unit", unit + ("" if kind == "position" else "/s"))
    outlet = pylsl.StreamOutlet(info, chunk_size=1, max_buffered=10)
    if not outlet.wait_for_consumers(wait_s):
        raise TimeoutError(f"no consumer connected to LSL stream {name!r} within {wait_s} s")
    clock0 = pylsl.local_clock()

    def send(k: int, row: np.ndarray) -> None:
        outlet.push_sample((row / scale).tolist(), clock0 + k * dt)

    def done() -> None:
        if until is not None:
            until.wait(wait_s)  # the consumer has the last samples: the outlet may go
        else:
            time.sleep(0.2)  # let the last samples leave before the outlet is destroyed

    return send, done, _nothing


def _tcp_client(host: str, port: int, dt: float, scale: float, wait_s: float, stop: threading.Event,
                per_packet: int) -> _Sender:
    """A TCP connection to a live server on host:port (retried for wait_s [s]), ``per_packet`` lines a packet."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            sock = socket.create_connection((host, port), timeout=1.0)
            break
        except OSError:
            if time.monotonic() > deadline or stop.is_set():
                raise ConnectionError(f"no kinencode live server on {host}:{port}") from None
            time.sleep(0.1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    pending: list[bytes] = []

    def send(k: int, row: np.ndarray) -> None:
        pending.append(format_sample(row / scale, dt))
        if len(pending) >= per_packet:
            sock.sendall(b"".join(pending))
            pending.clear()

    def done() -> None:
        if pending:
            sock.sendall(b"".join(pending))

    return send, done, sock.close


def _paced(values: np.ndarray, period: float, send: Callable[[int, np.ndarray], None], stop: threading.Event,
           total: int | None, on_push: Callable[[int, float], None] | None) -> int:
    """Sample k sent at k·period [s] after the first (never early), until stop or ``total``; the number sent."""
    t0 = time.monotonic()
    k = 0
    while not stop.is_set() and (total is None or k < total):
        due = t0 + k * period
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        if on_push is not None:
            on_push(k, time.monotonic())
        send(k, values[k % len(values)])
        k += 1
    return k
