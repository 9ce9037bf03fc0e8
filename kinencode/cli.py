"""`kinencode …`: the command line (tyro subcommands, one function each).

Every command reads SI data through :mod:`kinencode.io`, defaults to the embedded study and bundle, and on bad
input exits with status 2 and one line naming the file, trial and problem, having written nothing.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Literal

import tyro

from kinencode import io

__all__ = ["entrypoint"]


def _default_study() -> Path:
    from kinencode_assets import DEFAULT_STUDY

    return DEFAULT_STUDY


def _default_bundle() -> Path:
    from kinencode_assets import DEFAULT_BUNDLE

    return DEFAULT_BUNDLE


def load_study(data: Path | None, *, marker: tuple[str, ...] = ()):
    """The study at ``data`` in any readable format, or the embedded synthetic study."""
    path = data if data is not None else _default_study()
    options = {"marker": list(marker) if len(marker) > 1 else marker[0]} if marker else {}
    return io.read(path, **options)


def _write_json(path: Path | None, payload) -> None:
    if path is None:
        return
    from kinencode.io._atomic import atomic_write

    with atomic_write(path) as f:
        json.dump(payload, f, indent=2, sort_keys=True)
        f.write("\n")


def synth(out: Path = Path("study.csv"), /, seed: int = 0, n_participants: int = 11) -> None:
    """Generate the synthetic study (the embedded default's model) as tidy CSV.

    Args:
        out: where to write the study (.csv or .csv.gz).
        seed: the same seed gives the same study, byte for byte.
        n_participants: number of participants (the original: 11).
    """
    from kinencode.synth import make_study

    study = make_study(seed, n_participants=n_participants)
    io.write(study, out)
    print(f"wrote {len(study)} trials ({int((study.labels == 1).sum())} encode, {int((study.labels == 0).sum())} do not) to {out}")


def convert(src: Path, dst: Path, /, marker: tuple[str, ...] = ()) -> None:
    """Convert a study between formats: any reader (CSV, Nexus CSV, C3D, .mat) to tidy CSV or C3D.

    Args:
        src: input file.
        dst: output file (.csv, .csv.gz or .c3d; a folder for several trials to C3D).
        marker: wrist marker name(s) for mocap input; several names give their centroid.
    """
    trials = load_study(src, marker=marker)
    io.write(trials, dst)
    print(f"wrote {len(trials)} trial(s) from {src} to {dst}")


COMMANDS = {"synth": synth, "convert": convert}


def entrypoint(argv: list[str] | None = None) -> None:
    """The console script: dispatch to a subcommand, turning expected errors into one clean line."""
    args = sys.argv[1:] if argv is None else argv
    try:
        tyro.extras.subcommand_cli_from_dict(COMMANDS, prog="kinencode", args=args,
                                             description="Encode information in the kinematics of reach-to-grasp movements.")
    except (ValueError, FileNotFoundError, KeyError, OSError) as e:
        cmd = next((a for a in args if a in COMMANDS), "")
        message = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"kinencode {cmd}: error: {message}".replace("  ", " "), file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    entrypoint()
