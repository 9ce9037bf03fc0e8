"""A live TCP client: stream a wrist into `kinencode live run` and read the altered wrist back.

This is what a game engine or an XR client does (docs/live.md). The example starts ``kinencode live run --source
tcp`` as a subprocess on free ports of 127.0.0.1, then, as the client:

- connects to the output port, where every input sample comes back altered, one for one, its SEQ the input
  sample's number: ``X=<mm> Y=<mm> Z=<mm>; <delta_t s>; C=<c> EPS=<ε̂> REACH=<k> FLAGS=<bits> SEQ=<n>``;
- connects to the input port, holds the hand still until the engine answers (it sends nothing to an output
  client before it has taken it), then sends a recorded trial of the embedded study as a mocap system would, one
  line per sample, ``X=<mm> Y=<mm> Z=<mm>; <delta_t s>``, at ``--speed`` times real time, with the hand still
  before and after the reach (the engine cuts the reach from the stream by its speed);
- writes what came back as a CSV, and stops the engine with Ctrl-C's signal (it prints its counts).

    python examples/04_live_tcp_client.py --out live/
"""

from __future__ import annotations

import csv
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import tyro

import kinencode

TIMEOUT_S = 60.0
"""The longest the client waits for the engine (starting, answering) before it gives up [s]."""
OUT_LINE = re.compile(r"X=(\S+) Y=(\S+) Z=(\S+); (\S+); C=(\S+) EPS=(\S+) REACH=(\S+) FLAGS=(\S+) SEQ=(\S+)")


def start_engine(e_des: int) -> tuple[subprocess.Popen, dict[str, int]]:
    """`kinencode live run` on free TCP ports of 127.0.0.1, and its ports, once it listens."""
    cmd = [sys.executable, "-m", "kinencode", "live", "run", "--source", "tcp", "--port", "0", "--out-port", "0",
           "--robot", "none", "--e-des", str(e_des), "--duration", str(10 * TIMEOUT_S)]
    engine = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    up = engine.stdout.readline()  # "kinencode live: reading TCP 127.0.0.1:P; outputs: tcp (input port P, …)"
    if not up.startswith("kinencode live: reading"):
        engine.kill()
        raise SystemExit(f"kinencode live run did not start: {up}{engine.stderr.read()}")
    print(up.strip())
    # The engine logs on stderr: read it, so that its pipe never fills.
    threading.Thread(target=lambda: engine.stderr.read(), daemon=True).start()
    return engine, {k: int(v) for k, v in re.findall(r"(input|output) port (\d+)", up)}


class Answers:
    """The output lines, by SEQ (the input sample each answers), collected by a thread of their own."""

    def __init__(self, sock: socket.socket) -> None:
        self.by_seq: dict[int, tuple[str, ...]] = {}
        self.failed: OSError | None = None  # why the output connection ended early, if it did
        self.changed = threading.Condition()
        sock.settimeout(None)  # a slow engine is not an error here: wait_for bounds every wait
        threading.Thread(target=self._read, args=(sock,), daemon=True).start()

    def _read(self, sock: socket.socket) -> None:
        buf = b""
        try:
            while chunk := sock.recv(1 << 16):
                *complete, buf = (buf + chunk).split(b"\n")
                with self.changed:
                    for line in complete:
                        if m := OUT_LINE.match(line.decode()):
                            self.by_seq[int(m.group(9))] = m.groups()
                    self.changed.notify_all()
        except OSError as e:  # the engine went away: the waits below end, and say why
            with self.changed:
                self.failed = e
                self.changed.notify_all()

    def wait_for(self, seq: int, timeout: float) -> bool:
        """Block until the answer to input sample ``seq`` has come (or ``timeout`` [s]); whether it has."""
        with self.changed:
            self.changed.wait_for(lambda: seq in self.by_seq or self.failed is not None, timeout)
            if self.failed is not None and seq not in self.by_seq:
                raise SystemExit(f"the engine's output connection failed: {self.failed}")
            return seq in self.by_seq


def stream(wrist_in: socket.socket, answers: Answers, wrist_mm: np.ndarray, dt: float, speed: float) -> int:
    """Send the wrist path at ``speed`` times real time; returns the SEQ of its first sample.

    The engine takes an output connection on a clock of its own, and sends nothing to a client it has not taken
    yet. So the client first holds the hand still, one sample per period, until one of them is answered; the path
    proper starts after it (its first sample is SEQ = the number of samples sent before it)."""
    period = dt / speed
    line = f"X={wrist_mm[0, 0]:.3f} Y={wrist_mm[0, 1]:.3f} Z={wrist_mm[0, 2]:.3f}; {dt}\n".encode()
    sent = 0
    while not answers.by_seq:
        if sent * period > TIMEOUT_S:
            raise SystemExit("the engine never answered on its output port")
        wrist_in.sendall(line)
        sent += 1
        answers.wait_for(sent - 1, period)  # paces the still hand, and ends the wait as soon as one is answered
    t0 = time.perf_counter()
    for i, (x, y, z) in enumerate(wrist_mm):
        wrist_in.sendall(f"X={x:.3f} Y={y:.3f} Z={z:.3f}; {dt}\n".encode())
        time.sleep(max(0.0, t0 + (i + 1) * period - time.perf_counter()))  # the client's clock
    return sent


def main(out: Path = Path("live"), trial: str | None = None, e_des: int = 1, speed: float = 4.0,
         rest_s: float = 1.6) -> None:
    """Stream one trial through the live engine over TCP and write the altered samples.

    Args:
        out: the folder to write into (created if missing).
        trial: the trial to stream (default: the first trial labelled as not encoding e_des).
        e_des: 1 adds the information, 0 removes it.
        speed: how many times real time the client sends.
        rest_s: the hand still before and after the reach [s] (the engine needs a still hand to end a reach).
    """
    study = kinencode.load_study()
    person = study.by_id(trial) if trial else next(t for t in study if t.label == 1 - e_des)
    rest = int(round(rest_s / person.dt))
    wrist_mm = 1000 * np.concatenate([np.repeat(person.position[:1], rest, 0), person.position,
                                      np.repeat(person.position[-1:], rest, 0)])

    engine, ports = start_engine(e_des)
    try:
        with socket.create_connection(("127.0.0.1", ports["output"]), timeout=TIMEOUT_S) as output, \
                socket.create_connection(("127.0.0.1", ports["input"]), timeout=TIMEOUT_S) as wrist_in:
            answers = Answers(output)
            first = stream(wrist_in, answers, wrist_mm, person.dt, speed)
            if not answers.wait_for(first + len(wrist_mm) - 1, TIMEOUT_S):
                raise SystemExit(f"the engine answered {len(answers.by_seq)} of {first + len(wrist_mm)} samples")
    finally:
        engine.send_signal(signal.SIGINT)  # Ctrl-C: the engine stops and prints its counts
        print(engine.communicate(timeout=TIMEOUT_S)[0].strip())

    seqs = range(first, first + len(wrist_mm))
    missing = [s for s in seqs if s not in answers.by_seq]
    if missing:
        raise SystemExit(f"no answer to samples {missing}: the engine answers every sample once")
    rows = [answers.by_seq[s] for s in seqs]
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{person.id}_live.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seq", "x_in_mm", "y_in_mm", "z_in_mm", "x_mm", "y_mm", "z_mm", "c", "eps", "reach", "flags"])
        for (x, y, z, _, c, eps, reach, flags, seq), (xi, yi, zi) in zip(rows, wrist_mm):
            w.writerow([seq, f"{xi:.3f}", f"{yi:.3f}", f"{zi:.3f}", x, y, z, c, eps, reach, flags])
    c = np.array([float(r[4]) for r in rows])
    in_reach = np.array([int(r[6]) for r in rows]) >= 0
    moved = np.linalg.norm(np.array([[float(v) for v in r[:3]] for r in rows]) - wrist_mm, axis=1)
    eps = np.array([float(r[5]) for r in rows])[in_reach]
    print(f"sent {first} still samples until the engine answered, then {len(wrist_mm)} samples of {person.id}, each "
          f"answered; {int(in_reach.sum())} in a reach, c down to {c.min():.3f}, ε̂ at its last sample "
          f"{eps[-1] if len(eps) else float('nan'):.3f}; the altered wrist up to {moved.max():.0f} mm from the "
          f"person's; wrote {path}")


if __name__ == "__main__":
    tyro.cli(main)
