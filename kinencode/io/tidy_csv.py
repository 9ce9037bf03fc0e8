"""The tidy CSV interchange format (docs/design.md): one row per sample, SI units, trial metadata as constant
columns."""

from __future__ import annotations

import csv
import gzip
import io
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from kinencode.errors import InputError
from kinencode.io.atomic import atomic_write
from kinencode.trials import Trial, TrialSet

__all__ = ["read_csv", "write_csv"]

_BASE = ("trial", "participant", "label", "t")
_POS = ("x", "y", "z")
_VEL = ("vx", "vy", "vz")
_START = ("x0", "y0", "z0")
# Columns a writer adds for altered trials; they vary within a trial, so they are per-sample extras.
SAMPLE_EXTRAS = ("c", "eps", "alpha_x", "alpha_y", "alpha_z")


def _parse_value(text: str) -> Any:
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (np.floating,)):
        return repr(float(value))
    return str(value)


def _open_text(path: Path):
    # A ".csv.gz" study (the embedded default) reads like a plain one; "utf-8-sig" drops the byte-order mark that
    # Excel and Nexus write, and newline="" lets the csv module take CRLF line ends.
    raw = gzip.open(path, "rb") if path.suffix.lower() == ".gz" else path.open("rb")
    try:
        start = raw.peek(2)[:2] if hasattr(raw, "peek") else b""
    except (EOFError, OSError, zlib.error) as e:
        raw.close()
        raise InputError(f"{path}: {_decode_problem(e)}") from None
    if start in (b"\xff\xfe", b"\xfe\xff"):
        raw.close()
        raise InputError(f"{path}: the file is UTF-16 text; kinencode reads UTF-8 CSV (save it as UTF-8)")
    return io.TextIOWrapper(raw, encoding="utf-8-sig", newline="")


def _decode_problem(e: BaseException) -> str:
    """What a read failure of the bytes under the CSV says about the file, in one line."""
    if isinstance(e, EOFError):
        return "truncated: the compressed stream ends before its end marker (an interrupted copy or download?)"
    if isinstance(e, (gzip.BadGzipFile, zlib.error)):
        return f"not a readable gzip file ({e})"
    if isinstance(e, UnicodeDecodeError):
        return f"not UTF-8 text (a {e.object[e.start:e.start + 1]!r} byte); is it a CSV file?"
    return " ".join(str(e).split())


def _label(text: str, path: Path, trial_id: str, line: str) -> int | None:
    """A label cell: 1 (encodes), 0 (does not) or empty (unknown); anything else names the file, trial and line."""
    text = text.strip()
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if value not in (0.0, 1.0):
        raise InputError(f"{path}: trial {trial_id}, line {line}: label {text!r} is not 0, 1 or empty")
    return int(value)


def _read_rows(reader, path: Path) -> tuple[list[str], dict[str, list[list[str]]], dict[str, list[int]]]:
    """(columns, rows by trial id in order, their line numbers): checks the header, then that every row has the
    header's cells. Rows stay lists (no dict per row: a 650-trial study has 65 000 of them)."""
    header = next(reader, None)
    if header is None:
        raise InputError(f"{path}: empty file, expected a header {','.join(_BASE + _POS)}")
    cols = [c.strip() for c in header]
    missing = [c for c in ("trial", "t") if c not in cols]
    if missing:
        hint = ""
        if len(cols) == 1 and ";" in cols[0]:
            hint = " (the columns are separated by ';': kinencode reads comma-separated CSV)"
        elif len(cols) == 1 and "\t" in cols[0]:
            hint = " (the columns are separated by tabs: kinencode reads comma-separated CSV)"
        shown = ", ".join(cols) if len(", ".join(cols)) <= 200 else ", ".join(cols)[:200] + "..."
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}{hint}; has {shown!r}")
    if not (all(c in cols for c in _POS) or all(c in cols for c in _VEL)):
        raise InputError(f"{path}: needs x,y,z (m) and/or vx,vy,vz (m/s) columns; has {', '.join(cols)}")
    width, trial_col = len(cols), cols.index("trial")
    rows: dict[str, list[list[str]]] = {}
    lines: dict[str, list[int]] = {}
    for row in reader:
        if not row:  # a blank line, skipped as csv.DictReader does
            continue
        if len(row) != width:
            lineno = reader.line_num
            if len(row) > width:
                raise InputError(f"{path}: line {lineno} has more cells than the header")
            raise InputError(f"{path}: line {lineno} has fewer cells than the header ({width})")
        key = row[trial_col]
        if key not in rows:
            rows[key], lines[key] = [], []
        rows[key].append(row)
        lines[key].append(reader.line_num)
    return cols, rows, lines


def _number_column(trows: list[list[str]], index: int) -> np.ndarray | None:
    """The column as floats when every cell is a finite number, else None (the caller then names the bad cell)."""
    try:
        out = np.array([r[index] for r in trows], dtype=float)
    except (TypeError, ValueError):
        return None
    return out if np.isfinite(out).all() else None


def read_csv(path: str | Path, *, dt: float | None = None) -> TrialSet:
    """Read a tidy CSV [m, m/s, s]; errors name the file, the trial and the row."""
    path = Path(path)
    with _open_text(path) as f:
        reader = csv.reader(f)
        try:
            cols, rows, lines = _read_rows(reader, path)
        except (UnicodeDecodeError, EOFError, zlib.error, gzip.BadGzipFile, csv.Error) as e:
            where = f"near line {reader.line_num + 1}: " if reader.line_num else ""
            raise InputError(f"{path}: {where}{_decode_problem(e)}") from None
        has_pos = all(c in cols for c in _POS)
        has_vel = all(c in cols for c in _VEL)
    if not rows:
        raise InputError(f"{path}: no samples")

    at = {c: i for i, c in enumerate(cols)}
    numeric = set(_BASE[3:] + _POS + _VEL)
    meta_cols = [c for c in cols if c not in set(_BASE) | numeric | set(_START) | set(SAMPLE_EXTRAS)]
    label_at, participant_at = at.get("label"), at.get("participant")
    trials = []
    for trial_id, trows in rows.items():
        tlines = lines[trial_id]

        def column(name: str, trows: list[list[str]] = trows, tlines: list[int] = tlines,
                   trial_id: str = trial_id) -> np.ndarray:
            out = _number_column(trows, at[name])
            if out is not None:
                return out
            for r, line in zip(trows, tlines):  # the first cell that is not a finite number, named
                try:
                    value = float(r[at[name]])
                except (TypeError, ValueError):
                    raise InputError(f"{path}: trial {trial_id}, line {line}: column {name} is not a number: "
                                     f"{r[at[name]]!r}") from None
                if not math.isfinite(value):
                    raise InputError(f"{path}: trial {trial_id}, line {line}: column {name} is not finite (a gap?)")
            raise AssertionError("unreachable: a column that fails as a whole has a failing cell")

        t = column("t")
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            bad = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise InputError(f"{path}: trial {trial_id}, line {tlines[bad]}: time does not increase")
        # The rate is what a lab sets (100 Hz); rounding it undoes the float noise of the written times.
        trial_dt = dt if dt is not None else (
            1.0 / round(1.0 / float(np.median(np.diff(t))), 3) if len(t) > 1 else 0.01)
        meta: dict[str, Any] = {}
        for c in meta_cols:
            values = {r[at[c]] for r in trows}
            if len(values) != 1:
                raise InputError(f"{path}: trial {trial_id}: column {c!r} is not constant within the trial")
            v = values.pop()
            if v != "":
                meta[c] = _parse_value(v)
        first_label = trows[0][label_at] if label_at is not None else ""
        label = _label(first_label, path, trial_id, str(tlines[0]))
        if label_at is not None:
            first = first_label.strip()
            changed = next((i for i, r in enumerate(trows) if r[label_at].strip() != first), None)
            if changed is not None:
                raise InputError(f"{path}: trial {trial_id}, line {tlines[changed]}: the label changes within "
                                 f"the trial ({first_label!r}, then {trows[changed][label_at]!r})")
        participant = trows[0][participant_at] if participant_at is not None else ""
        pos = np.stack([column(c) for c in _POS], 1) if has_pos else None
        vel = np.stack([column(c) for c in _VEL], 1) if has_vel else None
        try:
            if pos is not None and vel is not None:
                trial = Trial(trial_id, participant, label, trial_dt, pos, vel, meta)
            elif pos is not None:
                trial = Trial.from_position(trial_id, participant, label, trial_dt, pos, **meta)
            else:
                p0 = [float(trows[0][at[c]]) if c in at and trows[0][at[c]] != "" else 0.0 for c in _START]
                trial = Trial.from_velocity(trial_id, participant, label, trial_dt, vel, p0, **meta)
        except ValueError as e:
            raise InputError(f"{path}: {e}") from None
        trials.append(trial)
    return TrialSet(trials, name=path.name)


def write_csv(trials: TrialSet | list[Trial], path: str | Path, *,
              extras: dict[str, dict[str, np.ndarray]] | None = None) -> Path:
    """Write trials as tidy CSV [m, m/s, s], atomically; ``extras[trial_id][column]`` adds per-sample columns."""
    trials = list(trials)
    if not trials:
        raise InputError(f"{path}: nothing to write (no trials)")
    meta_cols: list[str] = []
    for t in trials:
        for k in t.metadata:
            if k not in meta_cols and k not in _BASE + _POS + _VEL:
                meta_cols.append(k)
    extra_cols: list[str] = []
    for cols in (extras or {}).values():
        for k in cols:
            if k not in extra_cols:
                extra_cols.append(k)
    header = list(_BASE + _POS + _VEL) + extra_cols + meta_cols
    gz = str(path).lower().endswith(".gz")
    with atomic_write(path, "wb" if gz else "w", **({} if gz else {"newline": ""})) as raw:
        # No name and no time in the gzip header: the same trials give the same bytes.
        f = io.TextIOWrapper(gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0), newline="") if gz else raw
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for tr in trials:
            label = "" if tr.label is None else str(tr.label)
            ex = (extras or {}).get(tr.id, {})
            meta = [_format_value(tr.metadata[k]) if k in tr.metadata else "" for k in meta_cols]
            # Python floats: the csv module writes them as repr does, the shortest text that reads back exactly.
            times = [repr(round(i * tr.dt, 12)) for i in range(tr.n_samples)]
            samples = np.hstack([tr.position, tr.velocity]).astype(float).tolist()
            columns = [np.asarray(ex[k], dtype=float).tolist() if k in ex else None for k in extra_cols]
            head = [tr.id, tr.participant, label]
            for i in range(tr.n_samples):
                w.writerow(head + [times[i]] + samples[i] + [("" if c is None else c[i]) for c in columns] + meta)
        if gz:
            f.close()
    return Path(path)
