"""The trained artefacts as one versioned folder (docs/design.md, "Model bundle").

A bundle holds ε̂, the w̃ tables for adding (e_des = 1) and removing (e_des = 0) the information, the training
velocities the tables index (so online alteration needs nothing else), the optional corrector policy, and a
``manifest.json`` with the format version, the kinencode version, the configuration, the dataset's fingerprint,
the metrics, the creation time and a SHA-256 per file. Loading checks all of it; saving writes a temporary folder
renamed into place. :func:`kinencode.model.train.train_bundle` makes one.

A bundle may also carry results precomputed for one study (:data:`STORED_FILE`, the app's trial menu and the
Stimuli ranking; :mod:`kinencode.stimuli.precomputed` makes and reads them): recorded under the manifest's ``stored``
key with their own SHA-256 and the study's fingerprint, outside ``files``, so that adding or refreshing them
leaves the bundle's fingerprint as it is and a damaged file costs only the time they save, never the bundle.
"""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import kinencode
from kinencode import signals
from kinencode.alter.online import OnlineAlterer, OnlineConfig
from kinencode.errors import InputError
from kinencode.io.atomic import atomic_dir, atomic_write, check_parent, sha256
from kinencode.model.blending import WTable
from kinencode.model.plausibility import HumanRanges

if TYPE_CHECKING:  # torch: imported when a bundle is read or written, after its folder and manifest are checked
    from kinencode.model.encoder import Encoder
    from kinencode.model.person import PersonEncoder
    from kinencode.trials import TrialSet

__all__ = ["FORMAT_VERSION", "STORED_FILE", "Bundle", "BundleError", "check_bundle_out", "load_bundle", "read_stored",
           "save_bundle", "write_stored"]

FORMAT_VERSION = 1
STORED_FILE = "stored.json.gz"
"""The bundle file of the results precomputed for one study (gzip JSON; manifest key ``stored``)."""


class BundleError(InputError):
    """A bundle that cannot be used: missing, corrupt, from another format version, or inconsistent."""


@dataclasses.dataclass
class Bundle:
    """ε̂, both w̃ tables and the training signals they index, with the manifest."""

    encoder: Encoder
    tables: dict[int, WTable]
    train_velocities: np.ndarray
    train_ids: tuple[str, ...]
    train_labels: np.ndarray
    validation_ids: tuple[str, ...]
    """The trials evaluate reports on: the test split (the paper's validation trials under ``--split paper``)."""
    manifest: dict[str, Any]
    references: dict[int, np.ndarray]
    correctors: dict[str, dict[int, Any]] = dataclasses.field(default_factory=lambda: {"paper": {}, "smooth": {}})
    """The trained correctors by scheme and e_des: ``correctors["paper"]`` the paper's DQN (Sec. IV, e_des = 1 only),
    ``correctors["smooth"]`` the smooth scheme's graded ones (:class:`kinencode.corrector.SmoothPolicy`)."""
    corrector_history: Any = None
    """The paper corrector's training history, written beside it as CSV and PNG when the bundle is saved (not loaded
    back)."""
    smooth_histories: dict[int, Any] = dataclasses.field(default_factory=dict)
    """Their training histories (not loaded back)."""
    person: PersonEncoder | None = None
    """The person encoder (``train --encoder person``; None: the paper's population ε̂). ``encoder`` is then its
    reading against the population's neutral mean; :meth:`for_person` reads against one person."""
    train_participants: tuple[str, ...] | None = None
    """The participant of each training trial (None in a bundle that predates them)."""
    stored: dict[str, Any] | None = None
    """Results precomputed for one study, to be written by :func:`save_bundle` (:mod:`kinencode.stimuli.precomputed`);
    a loaded bundle leaves it None and :func:`read_stored` reads its folder's."""
    path: Path | None = None
    """The folder the bundle was loaded from or saved to (None: only in memory)."""
    _sets: dict[int, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict, init=False, repr=False)
    _checked: set[tuple[int, int]] = dataclasses.field(default_factory=set, init=False, repr=False)
    _ranges: dict[tuple[float, float], HumanRanges] = dataclasses.field(default_factory=dict, init=False,
                                                                        repr=False)

    @property
    def split(self) -> dict[str, Any]:
        """The manifest's record of the split (protocol "paper" for a bundle that predates the three splits)."""
        ds = self.manifest["dataset"]
        return ds.get("split", {"protocol": "paper", "n_train": ds["n_train"], "n_select": ds["n_validation"],
                                "n_test": ds["n_validation"]})

    @property
    def select_ids(self) -> tuple[str, ...]:
        """The trials that chose (encoder stopping and run, candidate count); the test ids under ``paper``."""
        return tuple(self.manifest["dataset"].get("select_ids", self.validation_ids))

    @property
    def timings(self) -> dict[str, float]:
        """Wall seconds per stage of the training that made the bundle (manifest ``timings``,
        :data:`kinencode.model.train.STAGES` and ``total``); empty for a bundle trained before they were kept."""
        return dict(self.manifest.get("timings", {}))

    @property
    def encoder_kind(self) -> str:
        """Which encoder judges: "population" (the paper's ε̂) or "person" (:mod:`kinencode.model.person`)."""
        return str(self.manifest["config"].get("encoder_kind", "population"))

    def for_person(self, neutral: np.ndarray | None = None, lengths: np.ndarray | None = None, *,
                   participant: str | None = None) -> Bundle:
        """This bundle with ε̂ read against one person: their neutral reaches (N, T, 3) [m/s] when given, else a
        training participant's stored mean, else the population's. A population bundle is returned as it is."""
        if self.person is None:
            return self
        return dataclasses.replace(self, encoder=self.person.reading(participant, neutral, lengths), stored=None)

    def for_study_person(self, study: TrialSet, participant: str) -> Bundle:
        """:meth:`for_person` with the participant's neutral reaches in ``study`` (their label-0 trials, else all
        theirs: :func:`kinencode.model.person.neutral_mask`); a population bundle is returned as it is."""
        if self.person is None:
            return self
        from kinencode.model.person import neutral_mask

        mine = study.subset(study.participants == participant)
        own = mine.subset(neutral_mask(mine))
        return self.for_person(own.velocities(), own.lengths) if len(own) else self.for_person(participant=participant)

    @property
    def horizon(self) -> int:
        """Samples every stored signal is padded to."""
        return int(self.train_velocities.shape[1])

    @property
    def dt(self) -> float:
        """Sampling time [s] of the training data."""
        return float(self.manifest["config"]["dt"])

    @property
    def contrast(self) -> str:
        """Name of the contrast the encoder learned."""
        return str(self.manifest["config"]["contrast"])

    @property
    def fingerprint(self) -> str:
        """A short SHA-256 of the bundle's files: two bundles with the same one hold the same models."""
        files = self.manifest.get("files", {})
        return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]

    def sets(self, e_des: int) -> tuple[np.ndarray, np.ndarray]:
        """(D_¬e, D_e) training velocities (N, H, 3) [m/s] for e_des, in the order of that table's rows and columns.

        D_e holds the reference pool: the training trials labelled e_des that ε̂ also accepts (see train_bundle).
        """
        _check_e_des(e_des)
        # Cached: every alterer (one per live reach) would otherwise copy the training set anew.
        if e_des not in self._sets:
            self._sets[e_des] = (self.train_velocities[self.train_labels == 1 - e_des],
                                 self.train_velocities[self.references[e_des]])
        return self._sets[e_des]

    def training_ranges(self, percentiles: tuple[float, float] = (1.0, 99.0)) -> HumanRanges:
        """The human ranges (plausibility) of the training trials, both labels: what a method may judge its own
        candidates against without looking at the trials it is evaluated on. Computed once per percentiles."""
        if percentiles not in self._ranges:
            v = self.train_velocities
            self._ranges[percentiles] = HumanRanges.from_velocities(v, signals.signal_length(v), dt=self.dt,
                                                                    percentiles=percentiles)
        return self._ranges[percentiles]

    def pad(self, velocity: np.ndarray) -> np.ndarray:
        """A (T, 3) signal zero-padded (or cut) to the bundle's horizon."""
        return signals.pad(velocity, self.horizon)

    def alterer(self, e_des: int = 1, *, kind: type[OnlineAlterer], config: OnlineConfig = OnlineConfig(),
                corrector: Any = None, p_start: np.ndarray | None = None) -> OnlineAlterer:
        """A fresh streaming alterer of class ``kind`` over this bundle's w̃ table and sets for e_des, with the
        corrector policy given (None: none). A method's alterer, with its corrector, is
        :func:`kinencode.alter.registry.online_alterer`'s."""
        _check_e_des(e_des)
        ne, en = self.sets(e_des)
        # Assumption 1 is a property of D_¬e and T0, not of a movement: check it once per bundle, not per alterer.
        checked = (e_des, config.t0) in self._checked
        alterer = kind(self.tables[e_des], ne, en, dt=self.dt, config=config, corrector=corrector, p_start=p_start,
                       encoder=self.encoder, assumption_checked=checked)
        self._checked.add((e_des, config.t0))
        return alterer


def _check_e_des(e_des: int) -> None:
    if e_des not in (0, 1):
        raise InputError(f"e_des must be 1 (encode) or 0 (remove), got {e_des!r}")


def check_bundle_out(path: str | Path) -> Path:
    """What :func:`save_bundle` checks of its folder before it writes, for a caller to check before training: the
    folder holding it exists, and it is new, empty or a bundle (anything else is refused, never deleted)."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or (any(path.iterdir()) and not (path / "manifest.json").is_file())):
        raise BundleError(f"{path}: exists and is not a kinencode bundle; choose another --out or remove it yourself")
    check_parent(path)
    return path


def save_bundle(bundle: Bundle, path: str | Path) -> Path:
    """Write the bundle folder atomically (a temporary folder renamed into place); returns its path.

    An existing folder is replaced only if it is empty or a bundle: anything else is refused, never deleted.
    """
    path = check_bundle_out(path)
    with atomic_dir(path) as tmp:
        np.savez_compressed(tmp / "encoder.npz", **bundle.encoder.state_dict())
        np.savez_compressed(tmp / "tables.npz", **{f"index_e{e}": t.index for e, t in bundle.tables.items()},
                            **{f"fallback_e{e}": t.fallback for e, t in bundle.tables.items()})
        extra = {} if bundle.train_participants is None else {"participants": np.array(bundle.train_participants)}
        np.savez_compressed(tmp / "train.npz", velocities=bundle.train_velocities, labels=bundle.train_labels,
                            ids=np.array(bundle.train_ids), validation_ids=np.array(bundle.validation_ids),
                            **{f"references_e{e}": m for e, m in bundle.references.items()}, **extra)
        if bundle.person is not None:
            np.savez_compressed(tmp / "person.npz", **bundle.person.state())
        for scheme, pool in bundle.correctors.items():
            for e, policy in pool.items():
                policy.save(tmp / _corrector_file(scheme, e))
        if bundle.corrector_history is not None:
            from kinencode.corrector.curve import write_training_curve

            write_training_curve(bundle.corrector_history, tmp)
        stored = bundle.stored
        if stored is None and bundle.path is not None and "stored" in bundle.manifest:
            try:
                stored = read_stored(bundle)  # a loaded bundle saved elsewhere keeps its results
            except BundleError:
                stored = None
        manifest = {k: v for k, v in bundle.manifest.items() if k != "stored"}
        manifest["files"] = {p.name: sha256(p) for p in sorted(tmp.iterdir())}
        if stored is not None:
            manifest["stored"] = _write_stored_file(tmp / STORED_FILE, stored)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        bundle.manifest = manifest
    bundle.path = path
    return path


_STORED_KEYS = ("study_fingerprint", "study_key", "kinencode_version", "code_fingerprint")
"""What the manifest's ``stored`` record repeats from the payload (beside ``file`` and ``sha256``)."""


def _write_stored_file(path: Path, payload: dict[str, Any]) -> dict[str, Any]:
    """Write the payload as gzip JSON at ``path`` (atomically); its manifest record."""
    data = gzip.compress(json.dumps(payload, sort_keys=True, allow_nan=True).encode(), mtime=0)
    with atomic_write(path, "wb") as f:
        f.write(data)
    return {"file": path.name, "sha256": hashlib.sha256(data).hexdigest(),
            **{k: payload[k] for k in _STORED_KEYS if k in payload}}


def write_stored(folder: str | Path, payload: dict[str, Any]) -> Path:
    """Add (or replace) a bundle folder's precomputed results: :data:`STORED_FILE` then ``manifest.json``, each
    written to a temporary file renamed into place (a crash between them leaves a file whose checksum the old
    manifest does not match: ignored, never trusted). The models and the bundle's fingerprint are untouched."""
    folder = Path(folder)
    bundle = load_bundle(folder)  # a real, intact bundle only
    record = _write_stored_file(folder / STORED_FILE, payload)
    manifest = dict(bundle.manifest, stored=record)
    with atomic_write(folder / "manifest.json") as f:
        f.write(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return folder / STORED_FILE


def read_stored(bundle: Bundle) -> dict[str, Any] | None:
    """The bundle's precomputed results (the payload :func:`write_stored` wrote), or None when it has none.

    Raises:
        BundleError: naming the file, when the manifest records them but the file is missing, does not match its
            checksum or cannot be read.
    """
    if bundle.stored is not None:
        return bundle.stored
    record = bundle.manifest.get("stored")
    if record is None or bundle.path is None:
        return None
    f = bundle.path / str(record.get("file", STORED_FILE))
    if not f.is_file():
        raise BundleError(f"{f}: missing (the manifest records precomputed results there)")
    data = f.read_bytes()
    if hashlib.sha256(data).hexdigest() != record.get("sha256"):
        raise BundleError(f"{f}: checksum does not match the manifest (corrupt, edited or half written)")
    try:
        payload = json.loads(gzip.decompress(data))
    except (OSError, EOFError, ValueError) as e:
        raise BundleError(f"{f}: corrupt or unreadable ({e})") from None
    if not isinstance(payload, dict):
        raise BundleError(f"{f}: corrupt (a JSON {type(payload).__name__}, not an object)")
    return payload


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    try:  # the file opened here, so that it is closed when numpy refuses it
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise BundleError(f"{path}: corrupt or unreadable ({e})") from None


def load_bundle(path: str | Path) -> Bundle:
    """Read and check a bundle folder; any problem is a :class:`BundleError` naming the file."""
    path = Path(path)
    mpath = path / "manifest.json"
    if not mpath.is_file():
        raise BundleError(f"{path}: not a kinencode bundle (no manifest.json)")
    try:
        manifest = json.loads(mpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BundleError(f"{mpath}: corrupt manifest ({e})") from None
    if not isinstance(manifest, dict):
        raise BundleError(f"{mpath}: corrupt manifest (a JSON {type(manifest).__name__}, not an object)")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION:
        raise BundleError(f"{path}: bundle format version {version!r}, this kinencode ({kinencode.__version__}) reads "
                          f"version {FORMAT_VERSION}; retrain it with `kinencode train`")
    for name, digest in manifest.get("files", {}).items():
        f = path / name
        if not f.is_file():
            raise BundleError(f"{f}: missing from the bundle")
        if sha256(f) != digest:
            raise BundleError(f"{f}: checksum does not match the manifest (corrupt or edited)")
    config = manifest["config"]
    from kinencode.corrector import Policy, SmoothPolicy
    from kinencode.model.encoder import Encoder, EncoderConfig

    try:
        encoder = Encoder.from_state_dict(_load_npz(path / "encoder.npz"), EncoderConfig(**config["encoder"]))
    except ValueError as e:
        raise BundleError(f"{path / 'encoder.npz'}: {e}") from None
    tables_npz = _load_npz(path / "tables.npz")
    train = _load_npz(path / "train.npz")
    v, labels, ids = train["velocities"], train["labels"], tuple(str(i) for i in train["ids"])
    if v.ndim != 3 or v.shape[2] != 3 or len(v) != len(labels) or len(ids) != len(v):
        raise BundleError(f"{path / 'train.npz'}: inconsistent shapes {v.shape}, {labels.shape}, {len(ids)} ids")
    tables, references = {}, {}
    for e in (1, 0):
        refs = train.get(f"references_e{e}")
        if refs is None or refs.shape != labels.shape or refs.dtype != bool or np.any(refs & (labels != e)):
            raise BundleError(f"{path / 'train.npz'}: missing or inconsistent reference pool for e_des={e}")
        references[e] = refs
        idx = tables_npz.get(f"index_e{e}")
        shape = (int(np.sum(labels == 1 - e)), int(np.sum(refs)))
        if idx is None or idx.shape != shape:
            raise BundleError(f"{path / 'tables.npz'}: table for e_des={e} has shape "
                              f"{None if idx is None else idx.shape}, the training set needs {shape}")
        if idx.size and int(idx.max()) >= config["grid_size"]:
            raise BundleError(f"{path / 'tables.npz'}: table for e_des={e} indexes past the "
                              f"{config['grid_size']}-value grid")
        np_ids = np.array(ids)
        tables[e] = WTable(e, idx, np.linspace(0.0, 1.0, config["grid_size"]), tuple(np_ids[labels == 1 - e]),
                           tuple(np_ids[refs]), tables_npz[f"fallback_e{e}"])
    kinds = {"paper": Policy, "smooth": SmoothPolicy}
    correctors = {scheme: {e: kind.load(path / _corrector_file(scheme, e)) for e in (1, 0)
                           if (path / _corrector_file(scheme, e)).is_file()} for scheme, kind in kinds.items()}
    person = _person(path, encoder) if config.get("encoder_kind", "population") == "person" else None
    who = tuple(str(p) for p in train["participants"]) if "participants" in train else None
    if who is not None and len(who) != len(ids):
        raise BundleError(f"{path / 'train.npz'}: {len(who)} participants for {len(ids)} training trials")
    return Bundle(encoder, tables, v, ids, labels, tuple(str(i) for i in train["validation_ids"]), manifest, references,
                  correctors, person=person, train_participants=who, path=path)


def _person(path: Path, encoder: Encoder) -> PersonEncoder:
    """The person encoder of a bundle trained with ``--encoder person`` (its ``person.npz``)."""
    from kinencode.model.person import PersonEncoder

    f = path / "person.npz"
    if not f.is_file():
        raise BundleError(f"{f}: missing (the manifest says the person encoder judges)")
    try:
        return PersonEncoder.from_state(encoder, _load_npz(f))
    except (KeyError, ValueError, InputError) as e:
        raise BundleError(f"{f}: {e}") from None


def _corrector_file(scheme: str, e_des: int) -> str:
    """The file of ``correctors[scheme][e_des]`` (the paper's e_des = 1 policy keeps its first name)."""
    if scheme == "paper":
        return "corrector.npz" if e_des == 1 else f"corrector_e{e_des}.npz"
    return f"{scheme}_corrector_e{e_des}.npz"
