"""The original study's MATLAB files: ``VelocityData.<participant>(k)`` trial structs -> velocity-only trials.

``Vxyzf`` (T x 3 wrist velocity [mm/s]) becomes m/s, positions are integrated from the origin, dt = 0.01 s. Labels:
1 for CS+ trials of association subphase 3 and extinction subphase 1, 0 for baseline, None otherwise; metadata
``phase``, ``subphase``, ``condition``, ``trial_number``, ``movement_time``; ids ``{participant}_T{trial number:03d}``.
MAT v5 and v7.3 (HDF5) files are read, in the reader process of :mod:`kinencode.io.isolated`.

The full rules (the struct fields, repeated ids, the v7.3 layout): docs/design.md, "The original study's MATLAB files".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kinencode.errors import InputError
from kinencode.trials import Trial, TrialSet

__all__ = ["load_records", "read_mat"]

DT = 0.01
NATIVE = "kinencode.io.mat:load_records"
"""The task :mod:`kinencode.io.isolated` runs in its process: scipy.io.loadmat can crash on a damaged file."""
_FIELDS = ("Phase", "Subphase", "Condition", "Movement_Time", "Trial_Number", "Vxyzf")
_PHASES = ("baseline", "association", "extinction")


# --- v5 ---------------------------------------------------------------------------------------------------------

def _v5_value(x: Any) -> Any:
    """A loadmat (struct_as_record, unsqueezed) value as a plain Python value, string or array."""
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "US":
            return "".join(str(s) for s in x.ravel())
        if x.dtype == object and x.size == 1:
            return _v5_value(x.ravel()[0])
    return x


def _v5_trials(path: Path) -> dict[str, list[dict[str, Any]]]:
    import scipy.io

    try:
        mat = scipy.io.loadmat(str(path), squeeze_me=False, struct_as_record=True, chars_as_strings=True)
    except Exception as e:  # scipy raises ValueError, TypeError, OSError, zlib errors... on bad files
        raise InputError(f"{path}: not a readable MATLAB file: {' '.join(str(e).split())}") from None
    if "VelocityData" not in mat:
        have = ", ".join(k for k in mat if not k.startswith("__")) or "none"
        raise InputError(f"{path}: no variable 'VelocityData' (variables: {have})")
    vd = mat["VelocityData"]
    if vd.dtype.names is None or vd.size != 1:
        raise InputError(f"{path}: 'VelocityData' must be a 1x1 struct with one field per participant")
    out: dict[str, list[dict[str, Any]]] = {}
    for pid in vd.dtype.names:
        arr = vd[pid].ravel()[0] if vd[pid].size else None
        if isinstance(arr, np.ndarray) and arr.dtype == object and arr.size == 1:
            arr = arr.ravel()[0]
        if not isinstance(arr, np.ndarray) or arr.dtype.names is None:
            raise InputError(f"{path}: VelocityData.{pid} is not a struct array of trials")
        rows = []
        for rec in arr.ravel(order="F"):
            rows.append({name: _v5_value(rec[name]) for name in arr.dtype.names})
        out[pid] = rows
    return out


# --- v7.3 (HDF5) ------------------------------------------------------------------------------------------------

def _h5_attr(obj: Any, name: str) -> str:
    v = obj.attrs.get(name)
    if v is None:
        return ""
    if isinstance(v, (bytes, np.bytes_)):
        return v.decode()
    return str(v)


def _h5_value(f: Any, obj: Any) -> Any:
    """An HDF5 object of a v7.3 MAT file as a Python value: str, array, dict (scalar struct) or list of dicts."""
    import h5py

    if isinstance(obj, h5py.Group):
        if _h5_attr(obj, "MATLAB_class") not in ("struct", ""):
            raise InputError(f"unsupported MATLAB class {_h5_attr(obj, 'MATLAB_class')!r} at {obj.name}")
        members = {k: obj[k] for k in obj}
        is_array = members and all(isinstance(d, h5py.Dataset) and d.dtype == h5py.ref_dtype
                                   and _h5_attr(d, "MATLAB_class") != "cell" for d in members.values())
        if is_array:
            refs = {k: d[()] for k, d in members.items()}
            shape = next(iter(refs.values())).shape
            # MATLAB dims are reversed in HDF5: an element order of MATLAB's column-major = C order of the dataset.
            return [{k: _h5_value(f, f[r[idx]]) for k, r in refs.items()} for idx in np.ndindex(*shape)]
        return {k: _h5_value(f, d) for k, d in members.items()}
    cls = _h5_attr(obj, "MATLAB_class")
    data = obj[()]
    if obj.attrs.get("MATLAB_empty") is not None and int(np.ravel(obj.attrs["MATLAB_empty"])[0]):
        return "" if cls == "char" else np.zeros((0, 0))
    if cls == "char":
        return "".join(chr(int(c)) for c in np.asarray(data).T.ravel())
    if cls == "cell":
        return [_h5_value(f, f[r]) for r in np.asarray(data).T.ravel()]
    return np.asarray(data).T


def _v73_trials(path: Path) -> dict[str, list[dict[str, Any]]]:
    import h5py

    try:
        f = h5py.File(str(path), "r")
    except Exception as e:
        raise InputError(f"{path}: not a readable MATLAB v7.3 file: {' '.join(str(e).split())}") from None
    pid = None
    try:
        with f:
            if "VelocityData" not in f:
                have = ", ".join(k for k in f if not k.startswith("#")) or "none"
                raise InputError(f"{path}: no variable 'VelocityData' (variables: {have})")
            out: dict[str, list[dict[str, Any]]] = {}
            vd = f["VelocityData"]
            if not isinstance(vd, h5py.Group):
                raise InputError(f"{path}: 'VelocityData' must be a struct with one field per participant")
            for pid in vd:
                try:
                    val = _h5_value(f, vd[pid])
                except InputError as e:
                    raise InputError(f"{path}: VelocityData.{pid}: {e}") from None
                out[pid] = val if isinstance(val, list) else [val]
    except (ValueError, KeyError, TypeError, IndexError, OSError, RuntimeError) as e:
        # h5py reports a corrupt object as one of these (HDF5's "wrong B-tree signature"...); InputError is a
        # ValueError, and already names the file.
        if isinstance(e, InputError):
            raise
        where = f"VelocityData.{pid}: " if pid is not None else ""
        raise InputError(f"{path}: {where}not a readable MATLAB v7.3 file ({' '.join(str(e).split())})") from None
    return out


# --- common -----------------------------------------------------------------------------------------------------

def _numbers(v: Any) -> np.ndarray | None:
    """``v`` as a float array, or None when it is not numeric (a string, a struct, a cell of mixed things)."""
    if isinstance(v, (str, dict, list)):
        return None
    try:
        return np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return None


def _scalar(v: Any, path: Path, where: str, field: str) -> float:
    a = _numbers(v)
    a = a.ravel() if a is not None else None
    if a is None or a.size != 1:
        raise InputError(f"{path}: {where}: field {field} must be a number, got {_describe(v)}")
    return float(a[0])


def _integer(v: Any, path: Path, where: str, field: str) -> int:
    x = _scalar(v, path, where, field)
    if not (np.isfinite(x) and x == int(x)):
        raise InputError(f"{path}: {where}: field {field} must be a whole number, got {x:g}")
    return int(x)


def _describe(v: Any) -> str:
    """A value in a few words on one line, for a message (a whole array would span many lines)."""
    if isinstance(v, np.ndarray) and v.size != 1:
        return f"a {'x'.join(map(str, v.shape))} {v.dtype} array"
    text = " ".join(repr(v).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _trial(rec: dict[str, Any], pid: str, k: int, path: Path) -> tuple[int, dict[str, Any], np.ndarray, int | None]:
    where = f"VelocityData.{pid}({k + 1})"
    missing = [n for n in _FIELDS if n not in rec]
    if missing:
        raise InputError(f"{path}: {where}: missing field(s) {', '.join(missing)}; has {', '.join(map(str, rec))}")
    phase = str(rec["Phase"]).strip().lower()
    if phase not in _PHASES:
        raise InputError(f"{path}: {where}: unknown Phase {_describe(rec['Phase'])} "
                         "(expected BASELINE, ASSOCIATION or EXTINCTION)")
    number = _integer(rec["Trial_Number"], path, where, "Trial_Number")
    where = f"{where} (trial {number})"
    sub = _integer(rec["Subphase"], path, where, "Subphase")
    mt = _scalar(rec["Movement_Time"], path, where, "Movement_Time")
    if phase == "baseline":
        condition = ""
    else:
        cond = _scalar(rec["Condition"], path, where, "Condition")
        if cond not in (0.0, 1.0):
            raise InputError(f"{path}: {where}: Condition must be 1 (CS+) or 0 (CS-), got {cond}")
        condition = "CS+" if cond == 1.0 else "CS-"
    v = _numbers(rec["Vxyzf"])
    if v is None:
        raise InputError(f"{path}: {where}: Vxyzf must be a T x 3 matrix of numbers, got a "
                         f"{type(rec['Vxyzf']).__name__}")
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise InputError(f"{path}: {where}: Vxyzf must be a non-empty T x 3 matrix, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        frame = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        raise InputError(f"{path}: {where}: Vxyzf is not finite at sample {frame}")
    if phase == "baseline":
        label: int | None = 0
    elif condition == "CS+" and ((phase == "association" and sub == 3) or (phase == "extinction" and sub == 1)):
        label = 1
    else:
        label = None
    meta = {"phase": phase, "subphase": sub, "condition": condition, "trial_number": number, "movement_time": mt}
    return number, meta, v * 1e-3, label


def load_records(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """The trial structs of a MAT file, v5 (scipy) or v7.3 (h5py), as plain dicts by participant, in file order.

    What the reader process runs (:data:`NATIVE`)."""
    import h5py

    path = Path(path)
    return _v73_trials(path) if h5py.is_hdf5(str(path)) else _v5_trials(path)


def read_mat(path: str | Path) -> TrialSet:
    """Read the original study's ``VelocityData`` MAT file (v5 or v7.3) as velocity-only trials [m/s, m, s]."""
    from kinencode.io import isolated

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    # scipy.io.loadmat can crash on a damaged file (a segmentation fault): the file is read in a process of its own.
    by_participant = isolated.run(NATIVE, path, what="MATLAB", library="scipy.io/h5py")
    trials = []
    seen: set[str] = set()
    for pid, recs in by_participant.items():
        for k, rec in enumerate(recs):
            if not isinstance(rec, dict):
                raise InputError(f"{path}: VelocityData.{pid}({k + 1}) is {_describe(rec)}, not a trial struct")
            number, meta, v, label = _trial(rec, pid, k, path)
            base = f"{pid}_T{number:03d}"
            tid, rep = base, 1
            while tid in seen:
                rep += 1
                tid = f"{base}_{rep}"
            seen.add(tid)
            trials.append(Trial.from_velocity(tid, pid, label, DT, v, **meta))
    if not trials:
        raise InputError(f"{path}: VelocityData holds no trials")
    return TrialSet(trials, name=path.name)
