"""A live session: an input transport feeding a :class:`LiveEngine`, the altered and joint streams going out.

Threads: one reads the input, runs the engine (the only one touching it) and, right after each altered sample went
out, solves that sample's IK and sends the joints (``ik_thread=True``: in a thread of its own, fed by a bounded queue
that drops the oldest pose); one does the TCP housekeeping (accepting output clients, flushing their buffers). Every
send is non-blocking. While a session runs, BLAS is limited to one thread (:mod:`kinencode._threads`). Why the IK
runs inline: docs/rationale.md, "live/session.py".
"""

from __future__ import annotations

import logging
import queue
import socket
import threading
import time
from collections.abc import Callable

import numpy as np

from kinencode._threads import one_blas_thread
from kinencode.errors import InputError
from kinencode.live.config import LiveConfig
from kinencode.live.engine import LiveEngine, warn_rate_limited
from kinencode.live.monitor import LiveMonitor, LiveStats
from kinencode.live.protocol import LineBuffer, format_joints, format_sample
from kinencode.live.sample import LiveSample
from kinencode.live.transport_lsl import ALTERED_CHANNELS
from kinencode.live.transport_tcp import TcpBroadcast, listen

__all__ = ["LiveSession"]

log = logging.getLogger("kinencode.live")


class LiveSession:
    """Wrist stream in, altered wrist stream (+ c, ε̂) and joint stream out.

    Args:
        bundle: the trained bundle.
        config: live settings (kind and unit of the transport, e_des, thresholds, ...).
        source: "lsl" (an inlet on the stream named ``stream``) or "tcp" (a line server on host:port).
        sink: "same" as the source, "lsl", "tcp" or "both".
        stream: name of the LSL wrist stream to read.
        name: prefix of the output streams: LSL ``<name>_altered`` / ``<name>_joints``.
        robot: robot/avatar whose joint angles are streamed (None: no IK).
        host: TCP interface (127.0.0.1 unless you mean to serve other machines).
        port: TCP input port (0: a free one, see ``ports``).
        out_port: TCP altered-output port.
        joint_port: TCP joint-output port.
        stall_s: no input for this long [s] during a reach ends it (see :meth:`LiveEngine.end_stream`).
        ik_iters: damped least-squares iterations per frame (warm-started from the previous posture).
        ik_thread: solve the IK in a thread of its own, fed by a bounded queue (the default solves it inline).
        queue_size: bound of that queue.
        on_sample: optional callback for every output sample (runs in the input thread: keep it short).
    """

    def __init__(self, bundle, config: LiveConfig = LiveConfig(), *, source: str = "lsl", sink: str = "same",
                 stream: str = "kinencode_wrist", name: str = "kinencode", robot: str | None = "panda",
                 host: str = "127.0.0.1", port: int = 7007, out_port: int = 7008, joint_port: int = 7009,
                 stall_s: float = 0.25, ik_iters: int = 4, ik_thread: bool = False, queue_size: int = 256,
                 on_sample: Callable[[LiveSample], None] | None = None) -> None:
        if source not in ("lsl", "tcp"):
            raise InputError(f"source must be 'lsl' or 'tcp', got {source!r}")
        sink = source if sink == "same" else sink
        if sink not in ("lsl", "tcp", "both"):
            raise InputError(f"sink must be 'same', 'lsl', 'tcp' or 'both', got {sink!r}")
        self.bundle, self.config, self.source, self.sink = bundle, config, source, sink
        self.stream, self.name, self.host, self.stall_s, self.ik_iters = stream, name, host, stall_s, ik_iters
        self.stats = LiveStats()
        self.monitor = LiveMonitor(config.monitor_samples)
        self.monitor.stats = self.stats
        self.engine = LiveEngine(bundle, config, monitor=self.monitor, stats=self.stats)
        self.on_sample = on_sample
        self._stop = threading.Event()
        self._holds_blas = False
        self._threads: list[threading.Thread] = []
        self._scale = config.scale
        self._dt = float(bundle.dt)
        self._last_out_t: float | None = None
        self._last_joint_t: float | None = None
        self.robot = self._ik = None
        if robot:
            from kinencode.robots.ik import StreamSolver
            from kinencode.robots.registry import load_robot

            self.robot = load_robot(robot)
            self._ik = StreamSolver(self.robot, iters=ik_iters, first_iters=100)
        self.ik_thread = ik_thread
        self._ik_q: queue.Queue = queue.Queue(maxsize=queue_size)
        self.error: BaseException | None = None
        # Outputs are created up front so that readers can connect before the input appears.
        self._lsl_out = self._lsl_joints = None
        self._tcp_out = self._tcp_joints = None
        if sink in ("lsl", "both"):
            from kinencode.live.transport_lsl import LslSink

            unit = str(config.unit) + ("" if config.kind == "position" else "/s")
            self._lsl_out = LslSink(f"{name}_altered", "Wrist", ALTERED_CHANNELS, 1.0 / self._dt, unit=unit)
            if self.robot is not None:
                self._lsl_joints = LslSink(f"{name}_joints", "JointAngles", (*self.robot.joint_names, "residual"),
                                           1.0 / self._dt)
        if sink in ("tcp", "both"):
            self._tcp_out = TcpBroadcast(host, out_port)
            if self.robot is not None:
                self._tcp_joints = TcpBroadcast(host, joint_port)
        self._listener = listen(host, port) if source == "tcp" else None

    # --- lifecycle -----------------------------------------------------------------------------------------------
    @property
    def ports(self) -> dict[str, int]:
        """The TCP ports actually bound (input, output, joints)."""
        out = {}
        if self._listener is not None:
            out["input"] = self._listener.getsockname()[1]
        if self._tcp_out is not None:
            out["output"] = self._tcp_out.port
        if self._tcp_joints is not None:
            out["joints"] = self._tcp_joints.port
        return out

    def start(self) -> LiveSession:
        """Start the threads, with BLAS on one thread until :meth:`stop` (:mod:`kinencode._threads`); returns self."""
        if not self._holds_blas:
            one_blas_thread.acquire()  # a spinning BLAS worker takes a core from the stream's threads
            self._holds_blas = True
        target = self._run_lsl if self.source == "lsl" else self._run_tcp
        self._spawn(target, "kinencode-live-input")
        if self.robot is not None and self.ik_thread:
            self._spawn(self._run_ik, "kinencode-live-ik")
        if self._tcp_out is not None:
            self._spawn(self._run_housekeeping, "kinencode-live-tcp")
        return self

    def _spawn(self, fn, name: str) -> None:
        def guarded():
            try:
                fn()
            except BaseException as e:  # a thread's failure is reported, never silent
                self.error = e
                log.exception("live session thread %s failed", name)
                self._stop.set()

        th = threading.Thread(target=guarded, name=name, daemon=True)
        th.start()
        self._threads.append(th)

    def stop(self) -> None:
        """Stop the threads and close the transports."""
        self._stop.set()
        for th in self._threads:
            th.join(timeout=5)
        for out in (self._tcp_out, self._tcp_joints):
            if out is not None:
                out.close()
        if self._listener is not None:
            self._listener.close()
        self._lsl_out = self._lsl_joints = None
        if self._holds_blas:
            one_blas_thread.release()
            self._holds_blas = False

    def wait(self, duration: float | None = None) -> None:
        """Block until ``duration`` [s] passed (None: until stopped or interrupted)."""
        end = None if duration is None else time.monotonic() + duration
        while not self._stop.is_set() and (end is None or time.monotonic() < end):
            time.sleep(0.05)
        if isinstance(self.error, (ValueError, OSError)):
            raise self.error  # bad input (a stream of the wrong shape or rate): the CLI's one-line error
        if self.error is not None:
            raise RuntimeError(f"live session failed: {self.error}") from self.error

    def __enter__(self) -> LiveSession:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- output --------------------------------------------------------------------------------------------------
    def _emit(self, samples: list[LiveSample]) -> None:
        scale, kind = self._scale, self.config.kind
        for s in samples:
            value = s.value(kind) / scale
            if self._lsl_out is not None:
                self._lsl_out.push((*value, s.c, s.eps, s.reach, s.flags, s.seq), s.t)
            if self._tcp_out is not None:
                dt = self._dt if self._last_out_t is None else max(0.0, s.t - self._last_out_t)
                self._tcp_out.send(format_sample(value, dt, c=s.c, eps=s.eps, reach=s.reach, flags=s.flags, seq=s.seq))
            self._last_out_t = s.t
            if self.robot is not None and not self.ik_thread:
                self._send_joints(s.t, s.seq, s.position)
            elif self.robot is not None:
                item = (s.t, s.seq, s.position)
                try:
                    self._ik_q.put_nowait(item)
                except queue.Full:  # the avatar needs the latest pose: drop the oldest
                    try:
                        self._ik_q.get_nowait()
                    except queue.Empty:
                        pass
                    self.stats.ik_dropped += 1
                    self._ik_q.put_nowait(item)
            if self.on_sample is not None:
                self.on_sample(s)

    @property
    def q(self) -> np.ndarray | None:
        """The last posture sent on the joint streams (None before the first, or without a robot)."""
        return None if self._ik is None else self._ik.q

    def _send_joints(self, t: float, seq: int, p: np.ndarray) -> None:
        """The IK of one altered wrist position [m], warm-started from the last posture, sent on the joint streams."""
        q, residual, reachable = self._ik.solve(p)
        if not reachable:
            self.stats.ik_unreachable += 1
        if self._lsl_joints is not None:
            self._lsl_joints.push((*q, residual), t)
        if self._tcp_joints is not None:
            dt = self._dt if self._last_joint_t is None else max(0.0, t - self._last_joint_t)
            self._tcp_joints.send(format_joints(q, dt, residual, seq))
        self._last_joint_t = t

    def _run_ik(self) -> None:
        while not self._stop.is_set():
            try:
                t, seq, p = self._ik_q.get(timeout=0.1)
            except queue.Empty:
                continue
            self._send_joints(t, seq, p)

    def wait_for_output_client(self, timeout: float | None = None) -> bool:
        """Block until a reader takes the altered stream on every output transport (a TCP client, an LSL inlet), or
        ``timeout`` [s]; whether one does on each."""
        end = None if timeout is None else time.monotonic() + timeout
        left = (lambda: None) if end is None else (lambda: max(0.0, end - time.monotonic()))
        ok = True
        if self._tcp_out is not None:
            ok = self._tcp_out.wait_clients(1, left())
        if self._lsl_out is not None:
            ok = ok and self._lsl_out.wait_for_consumers(left())
        return ok

    def _run_housekeeping(self) -> None:
        outs = [o for o in (self._tcp_out, self._tcp_joints) if o is not None]
        while not self._stop.is_set():
            for o in outs:
                o.accept()
                o.flush()
                o.poll_closed()
            time.sleep(0.01)

    # --- input ---------------------------------------------------------------------------------------------------
    def _feed(self, value: np.ndarray, t: float) -> None:
        """Engine + outputs for one input sample; an unexpected error is logged and counted, the stream goes on."""
        try:
            self._emit(self.engine.feed(value, t))
            self.engine.update_eps()  # the classifier call, after the sample went out
        except Exception:
            self.stats.errors += 1
            if self.stats.errors <= 3 or self.stats.errors % 1000 == 0:
                log.exception("error while altering a sample (%d so far): the reach is ended, the stream goes on",
                              self.stats.errors)
            try:
                self._emit(self.engine.end_stream("error"))
            except Exception:
                self.engine._restart()

    def _stall_check(self, last_arrival: float) -> None:
        if self.engine.active and time.monotonic() - last_arrival > self.stall_s:
            self._emit(self.engine.end_stream("stalled"))

    def _run_lsl(self) -> None:
        from kinencode.live.transport_lsl import LslSource

        src = LslSource(self.stream, rate=1.0 / self._dt)
        while not self._stop.is_set():
            if src.open(timeout=0.5):
                break
        else:
            return
        self.stats.connections += 1
        log.info("connected to LSL stream %r", self.stream)
        scale, last = self._scale, time.monotonic()
        poll = min(0.05, self.stall_s / 2)
        try:
            while not self._stop.is_set():
                sample, ts = src.pull(poll)
                if sample is None:
                    self._stall_check(last)
                    continue
                last = time.monotonic()
                self._feed(np.asarray(sample, np.float64) * scale, ts)
        finally:
            self._emit(self.engine.end_stream("stopped"))
            src.close()

    def _run_tcp(self) -> None:
        lst = self._listener
        lst.settimeout(0.1)
        while not self._stop.is_set():
            try:
                conn, peer = lst.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.stats.connections += 1
            log.info("TCP input client %s:%d connected", *peer[:2])
            try:
                self._serve_connection(conn)
            finally:
                conn.close()

    def _serve_connection(self, conn: socket.socket) -> None:
        conn.settimeout(min(0.05, self.stall_s / 2))
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        buf = LineBuffer()
        self.engine.new_stream()
        # A client's time starts now, never before what was already sent (a flushed tail runs ahead of the clock).
        t = max(time.monotonic(), self._last_out_t or 0.0)
        last = t
        scale = self._scale
        reason = "disconnected"
        while not self._stop.is_set():
            try:
                data = conn.recv(1 << 16)
            except TimeoutError:
                self._stall_check(last)
                continue
            except OSError:
                break
            if not data:
                break
            last = time.monotonic()
            samples, bad = buf.feed(data)
            if bad:
                self.stats.malformed += bad
                warn_rate_limited(self.stats.malformed, f"{bad} malformed TCP line(s) skipped")
            for x, y, z, dt in samples:
                t += dt
                self._feed(np.array((x, y, z)) * scale, t)
        else:
            reason = "stopped"
        samples, bad = buf.flush()
        self.stats.malformed += bad
        for x, y, z, dt in samples:
            t += dt
            self._feed(np.array((x, y, z)) * scale, t)
        self._emit(self.engine.end_stream(reason))
        log.info("TCP input client %s", reason)
