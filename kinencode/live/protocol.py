"""The TCP line protocol of game engines and XR clients (the original project's avatar layer).

Input, one sample per line, several lines per packet allowed::

    X=<mm> Y=<mm> Z=<mm>; <delta_t s>

``delta_t`` is the time since the previous sample [s]. Anything after a second ``;`` is ignored, so the output
lines below are valid input too. Output lines add the extra channels after a second ``;``::

    X=<mm> Y=<mm> Z=<mm>; <delta_t s>; C=<c> EPS=<ε̂> REACH=<k> FLAGS=<bits> SEQ=<n>

and the joint stream sends ``J=<rad>,<rad>,...; <delta_t s>; RES=<m> SEQ=<n>``. Values are printed with ``repr``,
so they round-trip exactly. A line that does not parse, has a non-finite value or a negative delta_t is malformed:
counted and skipped by the caller, never fatal.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["LineBuffer", "MAX_LINE", "format_joints", "format_sample", "parse_line"]

MAX_LINE = 4096
"""A line longer than this [bytes] without a newline is dropped as malformed (bounds the buffer)."""

_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
_LINE = re.compile(rf"^\s*X\s*=\s*{_NUM}[\s,]+Y\s*=\s*{_NUM}[\s,]+Z\s*=\s*{_NUM}\s*;\s*{_NUM}\s*(?:;.*)?$")


def parse_line(line: str) -> tuple[float, float, float, float] | None:
    """(x, y, z, delta_t) of one protocol line, in the transport's units; None if malformed."""
    m = _LINE.match(line)
    if m is None:
        return None
    x, y, z, dt = (float(g) for g in m.groups())
    if dt < 0 or not np.isfinite((x, y, z, dt)).all():
        return None
    return x, y, z, dt


class LineBuffer:
    """Splits a byte stream into protocol lines across packets; bounded (see :data:`MAX_LINE`)."""

    def __init__(self) -> None:
        self._buf = b""

    def feed(self, data: bytes) -> tuple[list[tuple[float, float, float, float]], int]:
        """Parse the complete lines in ``data`` (plus what was left over); returns (samples, malformed count)."""
        buf = self._buf + data
        *lines, rest = buf.split(b"\n")
        bad = 0
        if len(rest) > MAX_LINE:
            rest = b""
            bad += 1
        self._buf = rest
        out = []
        for raw in lines:
            text = raw.decode("utf-8", "replace").strip()
            if not text:
                continue
            parsed = parse_line(text) if len(raw) <= MAX_LINE else None
            if parsed is None:
                bad += 1
            else:
                out.append(parsed)
        return out, bad

    def flush(self) -> tuple[list[tuple[float, float, float, float]], int]:
        """Parse a last line without newline (at end of stream)."""
        rest, self._buf = self._buf, b""
        return self.feed(rest + b"\n") if rest.strip() else ([], 0)


def format_sample(xyz, delta_t: float, *, c: float | None = None, eps: float | None = None, reach: int | None = None,
                  flags: int | None = None, seq: int | None = None) -> bytes:
    """One output line (values already in the transport's units)."""
    x, y, z = (float(a) for a in xyz)
    line = f"X={x!r} Y={y!r} Z={z!r}; {float(delta_t)!r}"
    if c is not None:
        line += f"; C={float(c)!r} EPS={float(eps)!r} REACH={int(reach)} FLAGS={int(flags)} SEQ={int(seq)}"
    return (line + "\n").encode()


def format_joints(q, delta_t: float, residual: float, seq: int) -> bytes:
    """One joint-stream line: the posture [rad], the IK residual [m] and the input sequence number."""
    return (f"J={','.join(repr(float(a)) for a in q)}; {float(delta_t)!r}; "
            f"RES={float(residual)!r} SEQ={int(seq)}\n").encode()


def parse_extras(line: str) -> dict[str, float]:
    """The ``KEY=value`` pairs after the second ``;`` of an output line (for readers and tests)."""
    parts = line.split(";", 2)
    if len(parts) < 3:
        return {}
    return {k: float(v) for k, v in (kv.split("=", 1) for kv in parts[2].split())}
