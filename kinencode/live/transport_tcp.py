"""TCP transport: a line server for the wrist input and broadcast servers for the outputs (127.0.0.1 by default).

Input: one client at a time (a second one waits in the backlog), lines as in :mod:`kinencode.live.protocol`.
Output: any number of clients; sockets are non-blocking and each client has a bounded send buffer, so a slow or
stuck reader loses its connection, never delays the input.
"""

from __future__ import annotations

import logging
import select
import socket
import threading

__all__ = ["TcpBroadcast", "listen"]

log = logging.getLogger("kinencode.live")

MAX_PENDING = 1 << 20
"""Bytes a client may lag behind before it is dropped."""


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port (port 0 picks a free one)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((host, port))
    s.listen(4)
    return s


class TcpBroadcast:
    """Sends lines to every connected client without ever blocking the caller."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self.sock = listen(host, port)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self._clients: dict[socket.socket, bytearray] = {}
        self._lock = threading.Lock()
        self._joined = threading.Condition(self._lock)
        self.dropped_clients = 0

    def accept(self) -> None:
        """Take pending connections (called by the session's housekeeping loop)."""
        while True:
            try:
                c, peer = self.sock.accept()
            except (BlockingIOError, OSError):
                return
            log.info("TCP output client %s:%d connected on port %d", *peer[:2], self.port)
            c.setblocking(False)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._clients[c] = bytearray()
                self._joined.notify_all()

    def wait_clients(self, n: int = 1, timeout: float | None = None) -> bool:
        """Block until at least ``n`` clients are connected (or ``timeout`` [s]); whether they are."""
        with self._joined:
            return self._joined.wait_for(lambda: len(self._clients) >= n, timeout)

    @property
    def n_clients(self) -> int:
        """Connected clients."""
        return len(self._clients)

    def send(self, data: bytes) -> None:
        """Queue ``data`` to every client and send what the sockets take now."""
        with self._lock:
            for c, pending in list(self._clients.items()):
                pending += data
                self._flush_one(c, pending)

    def flush(self) -> None:
        """Send pending bytes (housekeeping)."""
        with self._lock:
            for c, pending in list(self._clients.items()):
                if pending:
                    self._flush_one(c, pending)

    def _flush_one(self, c: socket.socket, pending: bytearray) -> None:
        try:
            n = c.send(pending)
            del pending[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop(c)
            return
        if len(pending) > MAX_PENDING:
            log.warning("TCP output client too slow (%d bytes behind): dropped", len(pending))
            self._drop(c)

    def _drop(self, c: socket.socket) -> None:
        self._clients.pop(c, None)
        self.dropped_clients += 1
        try:
            c.close()
        except OSError:
            pass

    def poll_closed(self) -> None:
        """Forget clients that hung up."""
        with self._lock:
            socks = list(self._clients)
        if not socks:
            return
        try:
            readable, _, _ = select.select(socks, [], [], 0)
        except (OSError, ValueError):
            return
        for c in readable:
            try:
                if not c.recv(4096):
                    with self._lock:
                        self._clients.pop(c, None)
                    c.close()
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                with self._lock:
                    self._drop(c)

    def close(self) -> None:
        """Close the server and every client."""
        with self._lock:
            for c in list(self._clients):
                try:
                    c.close()
                except OSError:
                    pass
            self._clients.clear()
        self.sock.close()
