"""Lab Streaming Layer transport: an inlet for the wrist stream, outlets for the altered and the joint streams.

pylsl is imported lazily, so that a caller (a test, a benchmark) can point ``LSLAPICFG`` at a configuration first
(:func:`machine_only_config` writes one that keeps every LSL packet on this machine).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from kinencode.errors import InputError

__all__ = ["ALTERED_CHANNELS", "LslSink", "LslSource", "machine_only_config"]

ALTERED_CHANNELS = ("x", "y", "z", "c", "eps", "reach", "flags", "seq")
"""Channels of the altered stream: the wrist (the input's kind and unit), c, ε̂, reach number, flags, input index."""

MACHINE_ONLY = """\
; kinencode: Lab Streaming Layer restricted to this machine (loopback only).
[ports]
IPv6 = disable

[multicast]
ResolveScope = machine
ListenAddress = 127.0.0.1

[lab]
SessionID = {session}

[log]
level = -3
"""


def machine_only_config(path: str | Path | None = None, *, session: str = "kinencode", set_env: bool = True) -> Path:
    """Write an lsl_api.cfg that resolves on this machine only (``[multicast] ResolveScope = machine``, IPv4, the
    responder on 127.0.0.1); point LSLAPICFG at it.

    Without ``path`` the file is a new private one (mode 0600, a fresh random name in the temporary folder, created
    exclusively, so that no other user can plant a file or a symlink there first) and is removed at exit. A given
    ``path`` is written atomically (a temporary file renamed over it), so a symlink there is replaced, never followed.
    liblsl reads its configuration once, at its first use: call this before pylsl is first used. (liblsl 1.18 still
    opens the outlets' data acceptors on 0.0.0.0; with machine scope they are advertised to this host only.)
    """
    text = MACHINE_ONLY.format(session=session)
    if path is None:
        fd, name = tempfile.mkstemp(prefix="kinencode_lsl_", suffix=".cfg")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        path = Path(name)
        atexit.register(_remove, path)
    else:
        from kinencode.io.atomic import atomic_write

        path = Path(path)
        with atomic_write(path) as f:
            f.write(text)
    if set_env:
        os.environ["LSLAPICFG"] = str(path)
    return path


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


class LslSource:
    """An inlet on the wrist stream named ``name`` (3 channels)."""

    def __init__(self, name: str, *, rate: float | None = None, buffer_s: int = 10) -> None:
        self.name, self.rate, self.buffer_s = name, rate, buffer_s
        self.inlet = None

    def open(self, timeout: float) -> bool:
        """Resolve the stream and connect; False if it did not appear within ``timeout`` [s]."""
        import pylsl

        found = pylsl.resolve_byprop("name", self.name, 1, timeout)
        if not found:
            return False
        info = found[0]
        if info.channel_count() != 3:
            raise InputError(f"LSL stream {self.name!r} has {info.channel_count()} channels; the wrist stream needs 3")
        srate = info.nominal_srate()
        if self.rate and srate > 0 and abs(srate - self.rate) > 0.01 * self.rate:
            raise InputError(f"LSL stream {self.name!r} runs at {srate:g} Hz, the bundle at {self.rate:g} Hz; "
                             "resample the stream (the online scheme counts samples)")
        # Bounded: liblsl keeps at most buffer_s seconds of unread samples; one sample per chunk for latency.
        self.inlet = pylsl.StreamInlet(info, max_buflen=self.buffer_s, max_chunklen=1, recover=True)
        self.inlet.open_stream(timeout=max(timeout, 1.0))
        return True

    def pull(self, timeout: float):
        """(sample, time stamp) or (None, None) after ``timeout`` [s]."""
        return self.inlet.pull_sample(timeout=timeout)

    def close(self) -> None:
        """Drop the inlet."""
        if self.inlet is not None:
            self.inlet.close_stream()
            self.inlet = None


class LslSink:
    """An outlet of float64 channels; ``push`` never blocks (liblsl buffers at most ``buffer_s`` seconds)."""

    def __init__(self, name: str, stream_type: str, channels: tuple[str, ...], rate: float, *, unit: str = "",
                 source_id: str | None = None, buffer_s: int = 10) -> None:
        import pylsl

        info = pylsl.StreamInfo(name, stream_type, len(channels), rate, pylsl.cf_double64, source_id or name)
        chans = info.desc().append_child("channels")
        for ch in channels:
            c = chans.append_child("channel")
            c.append_child_value("label", ch)
            if unit and ch in ("x", "y", "z"):
                c.append_child_value("unit", unit)
        info.desc().append_child_value("manufacturer", "kinencode")
        self.outlet = pylsl.StreamOutlet(info, chunk_size=1, max_buffered=buffer_s)
        self.n = len(channels)

    def push(self, row, t: float) -> None:
        """Send one sample stamped t [s] (the input sample's time stamp)."""
        self.outlet.push_sample(np.asarray(row, np.float64).tolist(), t)

    def have_consumers(self) -> bool:
        """Some inlet is connected."""
        return self.outlet.have_consumers()

    def wait_for_consumers(self, timeout: float | None = None) -> bool:
        """Block until some inlet is connected (or ``timeout`` [s]; None: no limit); whether one is."""
        return bool(self.outlet.wait_for_consumers(1e9 if timeout is None else timeout))

    def close(self) -> None:
        """Destroy the outlet."""
        self.outlet = None
