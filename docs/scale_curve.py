"""Draw how both w̃ tables scale with the study (time and peak memory over 500 to 5 000 trials) from a bench JSON.

    .venv/bin/kinencode bench --only scale --json scale.json
    .venv/bin/python docs/scale_curve.py scale.json          # writes docs/scale_curve.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FIGURE = Path(__file__).with_suffix(".png")
"""Where the figure goes by default: beside this script."""


def main(bench_json: Path, out: Path = FIGURE) -> None:
    data = json.loads(Path(bench_json).read_text())
    records = data["records"] if isinstance(data, dict) else data
    sizes = sorted((r for r in records if r["name"].startswith("scale.tables_") and not r["detail"].get("shard")),
                   key=lambda r: r["detail"]["n_trials"])
    if not sizes:
        raise SystemExit(f"{bench_json}: no scale.tables_<n> records (run `kinencode bench --only scale`)")
    n = [r["detail"]["n_trials"] for r in sizes]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
    left.plot(n, [r["value"] for r in sizes], "o-")
    left.set(xlabel="trials in the study", ylabel="both tables [s]", title="time")
    right.plot(n, [r["detail"]["peak_rss_mb"] / 1024 for r in sizes], "o-", label="peak, whole process")
    right.plot(n, [r["detail"]["rss_before_tables_mb"] / 1024 for r in sizes], "s--", label="before the tables")
    right.set(xlabel="trials in the study", ylabel="resident memory [GB]", title="memory")
    right.legend()
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.suptitle("w̃ tables of synthetic studies (kinencode bench --only scale)", fontsize=10)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench_json", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".png"))
    args = parser.parse_args()
    main(args.bench_json, args.out)
