"""The synthetic study: a stand-in for the original recordings, the embedded default dataset.

The original data (PAPER_NOTES §5) are not redistributable; this module generates a study with the same design and
calibrated to the same aggregate figures, so that the whole pipeline can be run, tested and demonstrated.

Design (as the original): participants P006, P007, ... reach from :data:`kinencode.lab.START_POSITION` to grasp one
of two cubes (:data:`kinencode.lab.CUBE_POSITIONS`, "blue" and "yellow"). Each does 24 baseline trials (trial
numbers 1–24, 12 per cube in random order) and 36 conditioning trials (61–96) recorded in two blocks of 18:
the last block of the association phase (61–78, ``phase="association"``, ``subphase=3``) and the first of the
extinction phase (79–96, ``phase="extinction"``, ``subphase=1``), each with 9 CS+ and 9 CS− trials in random
order. The CS+ cube is the feared colour, counterbalanced (even participants fear blue, odd ones yellow).
Labels follow the paper's contrast: 1 for CS+ trials, 0 for baseline, None for CS−. Trials are then dropped at
random (seeded) to hit the original counts (261 baseline, 197 CS+, 191 CS−).

Kinematic model of one trial (all parameters in :class:`SynthConfig`):

* Normalised time ``s = t / D`` over the whole movement of duration ``D`` [s]. The speed along the path is a
  split bell ``(1 − x²)^m`` with ``x = (s − r) / r`` before the peak at ``r`` and ``(s − r) / (1 − r)`` after it
  (``m = 2``, ``r = 0.5`` is the minimum-jerk profile); the path fraction ``B(s)`` is its integral, a regularised
  incomplete beta function per half. The original's peak speed over its mean speed needs a narrow bell
  (``bell_order`` m ≈ 12) and its time of peak an early one (``peak_location`` r ≈ 0.41).
* Path: ``p(s) = p_start + Δ·B + 4·B·(1 − B)·(h·e_z + n)``: the straight displacement ``Δ`` to the grasp point
  plus a lift of height ``h`` and a small lateral/vertical path deviation ``n``, both largest mid-reach and both
  with zero velocity at the ends. The grasp point is the cube centre raised by ``grasp_height`` and moved back by
  ``grasp_setback``; laterally the wrist ends a fraction ``target_x_gain`` of the way from the two cubes' midline
  to the cube's centre (the hand closes around the cube from the side of the start).
* Participant level (drawn once per participant): log-duration offset (sd ``duration_between_sd``), lift height
  (gamma distributed, mean ``lift_mean``, sd ``lift_between_sd``), session drift, grasp offset (sd ``endpoint_between_sd``
  per axis), peak location (sd ``peak_between_sd``), practice rate (mean ``practice_mean``, sd ``practice_sd``)
  and fear effect. Trial level: log-duration (sd ``duration_within_sd``), lift (sd ``lift_within_sd``), grasp
  point (sd ``endpoint_within_sd``), peak location (sd ``peak_within_sd``), bell order (sd
  ``bell_order_within_sd``) and path deviation (sd ``path_noise_sd``), so no two trials share their first samples.
* Practice: the log-duration falls by ``practice · (1 − exp(−n / practice_tau))`` with the trial number ``n``, so
  conditioning trials are faster and shorter than baseline ones; with the same progress each participant's lift,
  grasp point and path deviation drift in a direction of their own (sds ``drift_*_sd``), as movements do over a
  session. Practice and drift are what make CS− separable from baseline (PAPER_NOTES §5: 0.86).
* Fear (heterogeneous): on CS+ trials the log-duration changes by the participant's fear effect, drawn
  N(``fear_mean``, ``fear_sd``) for most participants (faster, shorter) and set to ``fear_slow`` (slower, longer)
  for ``n_slow_fear`` of them (the first participants of a seeded permutation).
* Recording: sampled every ``dt`` by eq. (1) from the analytic path, then cut where the speed first exceeds
  ``start_threshold`` and after it last exceeds ``end_threshold`` [m/s], so recordings start and end in motion
  like the original's. Trials are built with :meth:`kinencode.trials.Trial.from_velocity` from the cut velocity
  and the first cut position, so positions and velocities obey eq. (1) exactly.

The same seed gives the same study, byte for byte in its CSV form. :func:`study_statistics` computes the §5
table rows (in mm and samples, as the paper's notes) for any study with ``phase``/``condition`` metadata.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.signal
import scipy.special

from kinencode import lab
from kinencode.trials import Trial, TrialSet
from kinencode.errors import InputError

__all__ = ["SynthConfig", "make_study", "study_statistics"]


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Parameters of the synthetic study (lengths in m, speeds in m/s, times in s unless stated).

    Args:
        n_participants: participants, named P006, P007, ...
        n_baseline: baseline trials kept in total (dropped at random from 24 per participant).
        n_cs_plus: CS+ trials kept in total (from 18 per participant).
        n_cs_minus: CS− trials kept in total (from 18 per participant).
        dt: sampling time (100 Hz).
        start_threshold: speed where a recording starts (24 mm/s).
        end_threshold: speed after which a recording ends (40 mm/s).
        duration_mean: whole-movement duration of a first trial, population median.
        duration_between_sd: sd of the participants' log-duration offsets.
        duration_within_sd: sd of the trial-to-trial log-duration noise.
        practice_mean: mean over participants of the practice shortening (log-duration, fully practised).
        practice_sd: its sd over participants.
        practice_tau: trial numbers for practice to reach 63 % of its effect.
        fear_mean: mean CS+ log-duration change of the faster-under-threat participants.
        fear_sd: its sd over those participants.
        fear_slow: CS+ log-duration change of the slower-under-threat participants.
        n_slow_fear: how many participants are slower under threat.
        peak_location: population mean of the time of peak over the whole movement's duration.
        peak_between_sd: sd over participants of the peak location.
        peak_within_sd: sd over trials of the peak location.
        bell_order: exponent ``m`` of the speed bell ``(1 − x²)^m`` (2 is minimum jerk; higher is narrower).
        bell_order_within_sd: sd over trials of ``m`` (peak speed at a given duration).
        lift_mean: mean lift height ``h`` over participants.
        lift_between_sd: sd of ``h`` over participants (gamma distributed, so never negative).
        lift_within_sd: sd of ``h`` over a participant's trials.
        grasp_height: grasp point above a cube's centre.
        grasp_setback: grasp point before a cube's centre (towards the start, along y).
        target_x_gain: lateral grasp point as a fraction of the way from the cubes' midline to the cube centre.
        endpoint_between_sd: sd over participants of the grasp point offset, per axis (x, y, z).
        endpoint_within_sd: sd over trials of the grasp point offset, per axis (x, y, z).
        path_noise_sd: sd of the mid-reach path deviation, per axis (x, y, z).
        drift_lift_sd: sd over participants of the session drift of the lift height (at full practice).
        drift_endpoint_sd: sd over participants of the session drift of the grasp point, per axis.
        drift_path_sd: sd over participants of the session drift of the path deviation, per axis.
    """

    n_participants: int = 11
    n_baseline: int = 261
    n_cs_plus: int = 197
    n_cs_minus: int = 191
    dt: float = 0.01
    start_threshold: float = 0.024
    end_threshold: float = 0.040
    duration_mean: float = 2.0
    duration_between_sd: float = 0.21
    duration_within_sd: float = 0.08
    practice_mean: float = 0.2
    practice_sd: float = 0.03
    practice_tau: float = 30.0
    fear_mean: float = -0.02
    fear_sd: float = 0.08
    fear_slow: float = 0.6
    n_slow_fear: int = 1
    peak_location: float = 0.41
    peak_between_sd: float = 0.03
    peak_within_sd: float = 0.06
    bell_order: float = 12.0
    bell_order_within_sd: float = 0.0
    lift_mean: float = 0.048
    lift_between_sd: float = 0.035
    lift_within_sd: float = 0.010
    grasp_height: float = 0.075
    grasp_setback: float = 0.005
    target_x_gain: float = 0.25
    endpoint_between_sd: tuple[float, float, float] = (0.016, 0.014, 0.013)
    endpoint_within_sd: tuple[float, float, float] = (0.007, 0.008, 0.007)
    path_noise_sd: tuple[float, float, float] = (0.006, 0.004, 0.004)
    drift_lift_sd: float = 0.03
    drift_endpoint_sd: tuple[float, float, float] = (0.02, 0.02, 0.02)
    drift_path_sd: tuple[float, float, float] = (0.03, 0.02, 0.02)

    def __post_init__(self) -> None:
        per = {"n_baseline": 24, "n_cs_plus": 18, "n_cs_minus": 18}
        for name, each in per.items():
            if not 1 <= getattr(self, name) <= each * self.n_participants:
                raise InputError(f"SynthConfig.{name} must be in [1, {each * self.n_participants}] "
                                 f"for {self.n_participants} participants, got {getattr(self, name)}")
        if not (self.start_threshold > 0 and self.end_threshold > 0):
            raise InputError("SynthConfig thresholds must be positive")
        if self.n_slow_fear > self.n_participants:
            raise InputError(f"SynthConfig.n_slow_fear ({self.n_slow_fear}) exceeds n_participants ({self.n_participants})")


# The original's trial numbers (PAPER_NOTES §5): baseline 1–24, conditioning 61–96 in two blocks of 18.
_BASELINE_NUMBERS = np.arange(1, 25)
_BLOCKS = (("association", 3, np.arange(61, 79)), ("extinction", 1, np.arange(79, 97)))


@dataclasses.dataclass(frozen=True)
class _Participant:
    name: str
    feared: str
    log_duration: float
    practice: float
    fear: float
    peak_location: float
    lift: float
    endpoint: np.ndarray
    drift: np.ndarray  # lift, grasp offset (x, y, z), path deviation (x, y, z) at full practice [m]


def _participants(cfg: SynthConfig, rng: np.random.Generator) -> list[_Participant]:
    n = cfg.n_participants
    log_d = np.log(cfg.duration_mean) + cfg.duration_between_sd * rng.standard_normal(n)
    practice = cfg.practice_mean + cfg.practice_sd * rng.standard_normal(n)
    fear = cfg.fear_mean + cfg.fear_sd * rng.standard_normal(n)
    fear[rng.permutation(n)[: cfg.n_slow_fear]] = cfg.fear_slow
    peak = cfg.peak_location + cfg.peak_between_sd * rng.standard_normal(n)
    shape = (cfg.lift_mean / cfg.lift_between_sd) ** 2
    lift = rng.gamma(shape, cfg.lift_mean / shape, n)
    endpoint = np.asarray(cfg.endpoint_between_sd) * rng.standard_normal((n, 3))
    drift_sd = np.array([cfg.drift_lift_sd, *cfg.drift_endpoint_sd, *cfg.drift_path_sd])
    drift = drift_sd * rng.standard_normal((n, len(drift_sd)))
    colours = sorted(lab.CUBE_POSITIONS)
    return [_Participant(f"P{6 + i:03d}", colours[i % 2], float(log_d[i]), float(practice[i]), float(fear[i]),
                         float(peak[i]), float(lift[i]), endpoint[i], drift[i]) for i in range(n)]


def _schedule(person: _Participant, rng: np.random.Generator) -> list[dict[str, Any]]:
    """The participant's trials in order: metadata only."""
    colours = sorted(lab.CUBE_POSITIONS)
    other = next(c for c in colours if c != person.feared)
    rows: list[dict[str, Any]] = []
    targets = rng.permutation(np.repeat(colours, len(_BASELINE_NUMBERS) // 2))
    for n, target in zip(_BASELINE_NUMBERS, targets):
        rows.append(dict(trial_number=int(n), phase="baseline", subphase=1, condition="", target=str(target)))
    for phase, subphase, numbers in _BLOCKS:
        cs = rng.permutation(np.repeat(["CS+", "CS-"], len(numbers) // 2))
        for n, c in zip(numbers, cs):
            rows.append(dict(trial_number=int(n), phase=phase, subphase=subphase, condition=str(c),
                             target=person.feared if c == "CS+" else other))
    return rows


def _grasp_point(target: str, cfg: SynthConfig) -> np.ndarray:
    cube = lab.CUBE_POSITIONS[target]
    midline = np.mean([c[0] for c in lab.CUBE_POSITIONS.values()])
    return np.array([midline + cfg.target_x_gain * (cube[0] - midline), cube[1] - cfg.grasp_setback, cube[2] + cfg.grasp_height])


def _progress(s: np.ndarray, where: float, order: float) -> np.ndarray:
    """Path fraction B(s) covered at normalised time s in [0, 1] (clipped): the split bell of the module docstring.

    The speed dB/ds is ``(1 − x²)^order`` with ``x = (s − where) / where`` before the peak and
    ``(s − where) / (1 − where)`` after it; each half's integral is a regularised incomplete beta function.
    """
    s = np.clip(s, 0.0, 1.0)
    before = s < where
    x = np.where(before, (s - where) / where, (s - where) / (1.0 - where))
    half = scipy.special.betainc(order + 1.0, order + 1.0, (x + 1.0) / 2.0)
    covered = np.where(before, where * half, where / 2.0 + (1.0 - where) * (half - 0.5))
    return covered / 0.5


def _movement(person: _Participant, meta: dict[str, Any], cfg: SynthConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One reach: (velocity (T, 3) [m/s], first position (3,) [m]) of the recording, cut at the thresholds."""
    practised = 1.0 - np.exp(-meta["trial_number"] / cfg.practice_tau)
    log_d = (person.log_duration - person.practice * practised
             + (person.fear if meta["condition"] == "CS+" else 0.0) + cfg.duration_within_sd * rng.standard_normal())
    duration = float(np.exp(log_d))
    order = max(cfg.bell_order + cfg.bell_order_within_sd * rng.standard_normal(), 2.0)
    where = float(np.clip(person.peak_location + cfg.peak_within_sd * rng.standard_normal(), 0.2, 0.8))
    drift = practised * person.drift
    lift = max(person.lift + drift[0] + cfg.lift_within_sd * rng.standard_normal(), 0.0)
    end = (_grasp_point(meta["target"], cfg) + person.endpoint + drift[1:4]
           + np.asarray(cfg.endpoint_within_sd) * rng.standard_normal(3))
    deviation = drift[4:7] + np.asarray(cfg.path_noise_sd) * rng.standard_normal(3)

    frac = _progress(np.arange(int(np.ceil(duration / cfg.dt)) + 2) * cfg.dt / duration, where, order)[:, None]
    bump = 4.0 * frac * (1.0 - frac)
    position = (lab.START_POSITION + (end - lab.START_POSITION) * frac
                + bump * (deviation + np.array([0.0, 0.0, lift])))
    velocity = np.diff(position, axis=0) / cfg.dt  # eq. (1)
    speed = np.linalg.norm(velocity, axis=1)
    first = int(np.argmax(speed > cfg.start_threshold))
    last = len(speed) - 1 - int(np.argmax(speed[::-1] > cfg.end_threshold))
    return velocity[first: last + 1], position[first]


def make_study(seed: int = 0, *, n_participants: int = 11, config: SynthConfig | None = None) -> TrialSet:
    """The synthetic study: wrist velocities [m/s] and positions [m] at 100 Hz, labelled CS+ 1, baseline 0, CS− None."""
    cfg = config if config is not None else SynthConfig()
    if n_participants != cfg.n_participants:
        scale = n_participants / cfg.n_participants
        cfg = dataclasses.replace(cfg, n_participants=n_participants, n_baseline=max(1, round(cfg.n_baseline * scale)),
                                  n_cs_plus=max(1, round(cfg.n_cs_plus * scale)), n_cs_minus=max(1, round(cfg.n_cs_minus * scale)))
    rng = np.random.default_rng(seed)
    people = _participants(cfg, rng)
    trials: list[Trial] = []
    for person in people:
        for meta in _schedule(person, rng):
            velocity, p0 = _movement(person, meta, cfg, rng)
            label = 0 if meta["phase"] == "baseline" else (1 if meta["condition"] == "CS+" else None)
            tid = f"{person.name}_T{meta['trial_number']:03d}"
            trials.append(Trial.from_velocity(tid, person.name, label, cfg.dt, velocity, p0,
                                              participant_feared=person.feared, **meta))
    # Drop at random, per class, down to the original's counts.
    keep = np.ones(len(trials), dtype=bool)
    classes = np.array([_class_of(t) for t in trials])
    for cls, count in (("baseline", cfg.n_baseline), ("CS+", cfg.n_cs_plus), ("CS-", cfg.n_cs_minus)):
        idx = np.flatnonzero(classes == cls)
        keep[rng.choice(idx, size=len(idx) - count, replace=False)] = False
    return TrialSet([t for t, k in zip(trials, keep) if k], name=f"synthetic-study-{seed}")


def _class_of(t: Trial) -> str:
    phase = str(t.metadata.get("phase", "")).lower()
    if phase == "baseline":
        return "baseline"
    return str(t.metadata.get("condition", "")).upper()


def _single_peaked(speed: np.ndarray, prominence: float = 0.05) -> bool:
    peaks, _ = scipy.signal.find_peaks(speed, prominence=prominence * float(speed.max()))
    return len(peaks) <= 1


def study_statistics(trials: TrialSet) -> dict[str, dict[str, float]]:
    """The PAPER_NOTES §5 table per class ("baseline", "CS+", "CS-"): means and sds in samples, mm, mm/s.

    Per trial: ``samples`` (its length), ``peak_speed`` [mm/s], ``peak_time`` (index of the peak over the last
    index), ``net_x``/``net_y``/``net_z`` (last minus first position [mm]), ``highest_z`` (highest z above the
    first position [mm]), ``path_length`` [mm]. Each gives ``<name>_mean`` and ``<name>_sd`` (over trials), plus
    ``samples_min``/``samples_max``, ``n`` and ``single_peaked`` (the share of trials whose speed has one peak of
    prominence ≥ 5 % of its maximum). Per participant: ``<name>_between_sd`` (sd of the participants' means) and
    ``<name>_within_sd`` (pooled sd around them) for samples, peak speed and highest z.
    """
    out: dict[str, dict[str, float]] = {}
    classes = np.array([_class_of(t) for t in trials])
    for cls in ("baseline", "CS+", "CS-"):
        members = [t for t, c in zip(trials, classes) if c == cls]
        if not members:
            continue
        per: dict[str, list[float]] = {k: [] for k in ("samples", "peak_speed", "peak_time", "net_x", "net_y", "net_z",
                                                         "highest_z", "path_length")}
        single = []
        for t in members:
            speed = np.linalg.norm(t.velocity, axis=1) * 1e3
            net = (t.position[-1] - t.position[0]) * 1e3
            per["samples"].append(t.n_samples)
            per["peak_speed"].append(float(speed.max()))
            per["peak_time"].append(float(np.argmax(speed)) / max(t.n_samples - 1, 1))
            for axis, value in zip("xyz", net):
                per[f"net_{axis}"].append(float(value))
            per["highest_z"].append(float((t.position[:, 2].max() - t.position[0, 2]) * 1e3))
            per["path_length"].append(float(np.sum(np.linalg.norm(np.diff(t.position, axis=0), axis=1)) * 1e3))
            single.append(_single_peaked(speed))
        row: dict[str, float] = {"n": len(members), "single_peaked": float(np.mean(single)),
                                 "samples_min": float(min(per["samples"])), "samples_max": float(max(per["samples"]))}
        for k, values in per.items():
            row[f"{k}_mean"] = float(np.mean(values))
            row[f"{k}_sd"] = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        people = np.array([t.participant for t in members])
        for k in ("samples", "peak_speed", "highest_z"):
            values = np.asarray(per[k])
            groups = [values[people == p] for p in sorted(set(people.tolist()))]
            means = np.array([g.mean() for g in groups])
            row[f"{k}_between_sd"] = float(np.std(means, ddof=1)) if len(means) > 1 else 0.0
            resid = np.concatenate([g - g.mean() for g in groups])
            dof = len(values) - len(groups)
            row[f"{k}_within_sd"] = float(np.sqrt(np.sum(resid ** 2) / dof)) if dof > 0 else 0.0
        out[cls] = row
    return out
