"""A live TCP client: stream a wrist into `kinencode live run` and read the altered wrist back.

This is what a game engine or an XR client does (docs/live.md). The example starts ``kinencode live run --source
tcp`` as a subprocess on free ports of 127.0.0.1, then, as the client:

- connects to the output port, where every input sample comes back altered, one for one:
  ``X=<mm> Y=<mm> Z=<mm>; <delta_t s>; C=<c> EPS=<ε̂> REACH=<k> FLAGS=<bits> SEQ=<n>``;
- connects to the input port and sends a recorded trial of the embedded study as a mocap system would, one line per
  sample, ``X=<mm> Y=<mm> Z=<mm>; <delta_t s>``, at ``--speed`` times real time, with the hand still before and
  after the reach (the engine cuts the reach from the stream by its speed);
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


def start_engine(e_des: int) -> tuple[subprocess.Popen, dict[str, int], threading.Event]:
    """`kinencode live run` on free TCP ports; its ports, and an event set once it has taken our output connection."""
    cmd = [sys.executable, "-m", "kinencode", "live", "run", "--source", "tcp", "--port", "0", "--out-port", "0",
           "--robot", "none", "--e-des", str(e_des), "--duration", str(10 * TIMEOUT_S)]
    engine = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    up = engine.stdout.readline()  # "kinencode live: reading TCP 127.0.0.1:P; outputs: tcp (input port P, …)"
    if not up.startswith("kinencode live: reading"):
        engine.kill()
        raise SystemExit(f"kinencode live run did not start: {up}{engine.stderr.read()}")
    print(up.strip())
    taken = threading.Event()

    def drain_log() -> None:  # the engine logs on stderr; read it so that its pipe never fills
        for line in engine.stderr:
            if "TCP output client" in line:
                taken.set()

    threading.Thread(target=drain_log, daemon=True).start()
    return engine, {k: int(v) for k, v in re.findall(r"(input|output) port (\d+)", up)}, taken


def read_lines(sock: socket.socket, n: int, lines: list[str], done: threading.Event) -> None:
    """Collect output lines until n have come (or the engine closes the connection)."""
    buf = b""
    while len(lines) < n:
        chunk = sock.recv(1 << 16)
        if not chunk:
            break
        buf += chunk
        *complete, buf = buf.split(b"\n")
        lines.extend(x.decode() for x in complete if x.strip())
    done.set()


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

    engine, ports, taken = start_engine(e_des)
    lines: list[str] = []
    done = threading.Event()
    try:
        output = socket.create_connection(("127.0.0.1", ports["output"]), timeout=TIMEOUT_S)
        if not taken.wait(TIMEOUT_S):  # what the engine sends before it took the connection would be lost
            raise SystemExit("the engine never took the output connection")
        threading.Thread(target=read_lines, args=(output, len(wrist_mm), lines, done), daemon=True).start()
        with socket.create_connection(("127.0.0.1", ports["input"]), timeout=TIMEOUT_S) as wrist_in:
            t0 = time.perf_counter()
            for i, (x, y, z) in enumerate(wrist_mm):
                wrist_in.sendall(f"X={x:.3f} Y={y:.3f} Z={z:.3f}; {person.dt}\n".encode())
                time.sleep(max(0.0, t0 + (i + 1) * person.dt / speed - time.perf_counter()))  # the client's clock
            if not done.wait(TIMEOUT_S):
                raise SystemExit(f"the engine answered {len(lines)} of {len(wrist_mm)} samples")
        output.close()
    finally:
        engine.send_signal(signal.SIGINT)  # Ctrl-C: the engine stops and prints its counts
        tail, _ = engine.communicate(timeout=TIMEOUT_S)
    print(tail.strip())

    rows = [OUT_LINE.match(line).groups() for line in lines]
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
    print(f"sent {len(wrist_mm)} samples of {person.id}, got {len(rows)} back; {int(in_reach.sum())} in a reach, "
          f"c down to {c.min():.3f}, ε̂ at its last sample {eps[-1] if len(eps) else float('nan'):.3f}; the altered "
          f"wrist up to {moved.max():.0f} mm from the person's; wrote {path}")


if __name__ == "__main__":
    tyro.cli(main)
