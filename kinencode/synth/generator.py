"""The synthetic study: a stand-in for the original recordings, the embedded default dataset.

The original data (docs/method.md §5) are not redistributable; this module generates a study with the same design and
calibrated to the same aggregate figures, so that the whole pipeline can be run, tested and demonstrated.

Design (as the original): participants P006, P007, ... reach from :data:`kinencode.lab.START_POSITION` to grasp one
of two cubes (:data:`kinencode.lab.CUBE_POSITIONS`, "blue" and "yellow"). Each does 24 baseline trials (trial
numbers 1–24, 12 per cube in random order) and 36 conditioning trials (61–96) recorded in two blocks of 18:
the last block of the association phase (61–78, ``phase="association"``, ``subphase=3``) and the first of the
extinction phase (79–96, ``phase="extinction"``, ``subphase=1``), each with 9 CS+ and 9 CS− trials in random
order. The CS+ cube is the feared colour, counterbalanced (even participants fear blue, odd ones yellow).
Labels follow the paper's contrast: 1 for CS+ trials, 0 for baseline, None for CS−. Trials are then dropped at
random (seeded) to hit the original counts (261 baseline, 197 CS+, 191 CS−).

Kinematic model of one trial (all parameters in :class:`SynthConfig`, each with the docs/method.md §5/§5b figure it
was calibrated against; the §5b targets are :data:`RECORDED_PROFILE_MEAN`, :data:`RECORDED_PROFILE_SD` and
:data:`RECORDED_SMOOTHNESS`):

* Normalised time ``s = t / D`` over the whole movement of duration ``D`` [s]. The main submovement's speed along
  the straight line to the grasp point is a split bell ``(1 − x²)^m`` with ``x = (s − r) / r`` before the peak at
  ``r`` and ``(s − r) / (1 − r)`` after it (``m = 2``, ``r = 0.5`` is the minimum-jerk profile); its path fraction
  ``B(s)`` is the integral, a regularised incomplete beta function per half.
* Two curved axes, as a person's hand moves (§5b): the hand lifts early and lowers slowly, and drifts outwards
  before crossing inwards, then corrects outwards at the end.

  - Lift: ``z += h · L(s)``, an excursion ``L = s^a (1 − s)^b`` (scaled to a peak of 1) whose rise ``a`` is short
    and fall ``b`` long, so v_z peaks at about 30 % and descends over the whole second half. A fraction
    ``lift_kept`` of a trial's extra lift stays at the end (the grasp point is higher after a higher lift).
  - Outward drift: ``x += e · L_x(s / w)``, the same kind of excursion over the first ``w`` of the movement, away
    from the cubes' midline.
  - Terminal correction: the lateral leg overshoots inwards by ``c`` from ``s_c`` on (an excursion of the same
    kind) and the hand corrects outwards at the end, so the recordings end in outward motion, as the original's.
  - Settling: a late minimum-jerk lowering of ``settle`` onto the cube, from ``settle_onset`` for
    ``settle_duration``, with the main submovement's vertical leg made as much higher (net z unchanged).
  - A small mid-reach path deviation ``4·B·(1 − B)·n`` per axis, so no two trials share their first samples.
* The grasp point is the cube centre raised by ``grasp_height`` and moved back by ``grasp_setback``; laterally the
  wrist ends a fraction ``target_x_gain`` of the way from the two cubes' midline to the cube's centre.
* Participant level (drawn once per participant): log-duration offset (sd ``duration_between_sd``), lift height
  (gamma distributed, mean ``lift_mean``, sd ``lift_between_sd``), session drift, grasp offset (sd
  ``endpoint_between_sd`` per axis), peak location (sd ``peak_between_sd``), practice rate (mean ``practice_mean``, sd
  ``practice_sd``) and fear effect. Trial level: log-duration (sd ``duration_within_sd``), lift (sd ``lift_within_sd``)
  and its timing (log-sd ``lift_skew_within_sd`` of the rise/fall ratio), outward drift and correction sizes, grasp
  point (sd ``endpoint_within_sd``), peak location (sd ``peak_within_sd``), bell order (sd ``bell_order_within_sd``)
  and path deviation (sd ``path_noise_sd``).
* Practice: the log-duration falls by ``practice · (1 − exp(−n / practice_tau))`` with the trial number ``n``, so
  conditioning trials are faster and shorter than baseline ones; with the same progress each participant's lift,
  grasp point and path deviation drift in a direction of their own (sds ``drift_*_sd``), as movements do over a
  session. Practice and drift are what make CS− separable from baseline (docs/method.md §5: 0.86).
* Fear (heterogeneous): on CS+ trials the log-duration changes by the participant's fear effect, drawn
  N(``fear_mean``, ``fear_sd``) for most participants (faster, shorter) and set to ``fear_slow`` (slower, longer)
  for ``n_slow_fear`` of them (the first participants of a seeded permutation).
* Recording: the position is sampled every ``dt`` with ``rest_padding`` of rest on either side, plus marker noise
  (white, sd ``marker_noise_sd``) and physiological tremor (noise band-passed to ``tremor_band``, sd
  ``tremor_sd``), both scaled per trial by a log-normal factor (log-sd ``noise_scale_sd``: some people and trials
  are steadier). It is then filtered as a motion-capture pipeline does (a zero-phase Butterworth low-pass of order
  ``filter_order`` at ``filter_cutoff``), differentiated by eq. (1), and cut where the speed first exceeds
  ``start_threshold`` and after it last exceeds ``end_threshold`` [m/s], so recordings start and end in motion
  like the original's. The filtered noise is what puts the normalised jerk and the sample-to-sample jumps in the
  recorded ranges (§5b "Smoothness"). Trials are built with :meth:`kinencode.trials.Trial.from_velocity` from the
  cut velocity and the first cut position, so positions and velocities obey eq. (1) exactly.

The same seed gives the same study, byte for byte in its CSV form. :func:`study_statistics` computes the §5
table rows (in mm and samples, as the paper's notes) for any study with ``phase``/``condition`` metadata.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np
import scipy.signal
import scipy.special

from kinencode import lab, signals
from kinencode.errors import InputError
from kinencode.synth.design import class_of, feared_colour, keep_counts, label_of, participant_name, schedule
from kinencode.trials import Trial, TrialSet

__all__ = ["RECORDED_NET_DISPLACEMENT", "RECORDED_PROFILE_MEAN", "RECORDED_PROFILE_SD", "RECORDED_SMOOTHNESS",
           "RECORDED_STATISTICS", "SynthConfig", "baseline_profile", "make_study", "recording_noise",
           "study_statistics"]


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Parameters of the synthetic study (lengths in m, speeds in m/s, times in s unless stated).

    Args:
        n_participants: participants, named P006, P007, ...
        n_baseline: baseline trials kept in total (dropped at random from 24 per participant).
        n_cs_plus: CS+ trials kept in total (from 18 per participant).
        n_cs_minus: CS− trials kept in total (from 18 per participant).
        dt: sampling time (§5: Vicon at 100 Hz).
        start_threshold: speed where a recording starts (§5: 24 mm/s).
        end_threshold: speed after which a recording ends (§5: 40 mm/s).
        duration_mean: whole-movement duration of a first trial, population median (§5: 98.9 samples baseline).
        duration_between_sd: sd of the participants' log-duration offsets (§5: between-participant sd 18.4 samples).
        duration_within_sd: sd of the trial-to-trial log-duration noise (§5: within-participant sd 8.5 samples).
        practice_mean: mean over participants of the practice shortening (log-duration, fully practised) (§5: CS−
            88.6 samples against baseline 98.9; CS− vs baseline separability 0.86).
        practice_sd: its sd over participants (§5: CS− samples sd 18.4).
        practice_tau: trial numbers for practice to reach 63 % of its effect (§5: trial numbers 1–24 and 61–96).
        fear_mean: mean CS+ log-duration change of the faster-under-threat participants (§5: fear vs CS− 0.64).
        fear_sd: its sd over those participants (§5: CS+ samples sd 26.7).
        fear_slow: CS+ log-duration change of the slower-under-threat participants (§5: one participant 48 samples
            longer).
        n_slow_fear: how many participants are slower under threat (§5: one).
        peak_location: population mean of the main submovement's time of peak over the whole movement's duration
            (§5: time of peak / duration 0.44; §5b: v_y peaks at points 9–10).
        peak_between_sd: sd over participants of the peak location (§5: time of peak sd 0.07).
        peak_within_sd: sd over trials of the peak location (§5: time of peak sd 0.07, 0.06 for CS+/CS−).
        bell_order: exponent ``m`` of the speed bell ``(1 − x²)^m`` (2 is minimum jerk; higher is narrower) (§5:
            peak speed 942 mm/s; §5b: the v_y profile).
        bell_order_within_sd: sd over trials of ``m`` (peak speed at a given duration) (§5: peak speed sd 175 mm/s;
            §5b: v_y sd around its peak).
        lift_mean: mean lift height ``h`` over participants (§5: highest z 88 mm; §5b: v_z peak 0.28 m/s).
        lift_between_sd: sd of ``h`` over participants (gamma distributed, so never negative) (§5: between-participant
            sd of highest z 29.7 mm).
        lift_within_sd: sd of ``h`` over a participant's trials (§5: within-participant sd of highest z 9.6 mm).
        grasp_height: grasp point above a cube's centre (§5: net z 54 mm).
        grasp_setback: grasp point before a cube's centre (towards the start, along y) (§5: net y 384 mm).
        target_x_gain: lateral grasp point as a fraction of the way from the cubes' midline to the cube centre (§5:
            net x −70 mm).
        endpoint_between_sd: sd over participants of the grasp point offset, per axis (x, y, z) (§5: net
            displacement sds 20, 20, 17 mm).
        endpoint_within_sd: sd over trials of the grasp point offset, per axis (x, y, z) (as above).
        path_noise_sd: sd of the mid-reach path deviation, per axis (x, y, z) (§5: path length sd 41 mm).
        drift_lift_sd: sd over participants of the session drift of the lift height (at full practice) (§5: CS− vs
            baseline 0.86; CS+/CS− highest z sd 34 mm).
        drift_endpoint_sd: sd over participants of the session drift of the grasp point, per axis (§5: CS− vs
            baseline 0.86; CS+/CS− net displacement sds).
        drift_path_sd: sd over participants of the session drift of the path deviation, per axis (§5: CS− vs
            baseline 0.86).
        lift_rise: rise exponent ``a`` of the lift excursion (§5b: v_z peaks at point 6 of 20).
        lift_fall: fall exponent ``b`` of the lift excursion (§5b: v_z < 0 from point 12 to 19).
        lift_skew_within_sd: log-sd over trials of the lift's rise/fall ratio (§5b: v_z sd around its zero crossing).
        lift_kept: fraction of a participant's lift above ``lift_mean`` kept at the grasp (§5: highest z sd 32 mm
            with net z sd 17 mm; §5b: v_z sd of the descent).
        settle: size of the late lowering submovement onto the cube [m] (§5b: v_z −0.08 m/s over points 14–18).
        settle_onset: its start, as a fraction of the movement's duration.
        settle_duration: its duration, as a fraction of the movement's duration.
        outward: size of the early outward excursion [m] (§5b: v_x > 0 at points 1–5, up to 0.05 m/s).
        outward_within_sd: its sd over trials (§5b: v_x sd at points 3–6).
        outward_rise: rise exponent of the outward excursion.
        outward_fall: fall exponent of the outward excursion.
        outward_window: fraction of the movement the outward excursion spans (§5b: v_x crosses zero at point 6).
        correction: inward overshoot of the lateral leg [m], which the hand corrects outwards before the end (§5b:
            v_x +0.03 m/s at point 20).
        correction_within_sd: its sd over trials (§5b: v_x sd at points 16–19).
        correction_onset: its start, as a fraction of the movement's duration (it ends with the movement).
        correction_fall: fall exponent of the overshoot excursion (its rise is 2).
        marker_noise_sd: sd of the white marker noise on each position coordinate, before filtering (§5b
            smoothness: normalised jerk median 41.8, largest acceleration jump median 0.56 m/s²).
        tremor_sd: sd of the physiological tremor on each position coordinate, before filtering (as above).
        tremor_band: the tremor's frequency band [Hz] (physiological tremor, 8–12 Hz).
        noise_scale_sd: log-sd over trials of the noise's scale (§5b: normalised jerk 99th percentile 92.2).
        filter_cutoff: cut-off of the pipeline's zero-phase Butterworth low-pass [Hz].
        filter_order: its order (applied forwards and backwards, so the effective order is twice this).
        rest_padding: rest recorded before and after the movement [s], so the filter's edges fall outside it.
    """

    n_participants: int = 11
    n_baseline: int = 261
    n_cs_plus: int = 197
    n_cs_minus: int = 191
    dt: float = 0.01
    start_threshold: float = 0.024
    end_threshold: float = 0.040
    duration_mean: float = 1.334
    duration_between_sd: float = 0.214
    duration_within_sd: float = 0.03839
    practice_mean: float = 0.2
    practice_sd: float = 0.03
    practice_tau: float = 30.0
    fear_mean: float = -0.1
    fear_sd: float = 0.1
    fear_slow: float = 0.52
    n_slow_fear: int = 1
    peak_location: float = 0.375
    peak_between_sd: float = 0.03442
    peak_within_sd: float = 0.022
    bell_order: float = 5.691
    bell_order_within_sd: float = 1.081
    lift_mean: float = 0.0473
    lift_between_sd: float = 0.03
    lift_within_sd: float = 0.00075
    grasp_height: float = 0.07332
    grasp_setback: float = 0.00395
    target_x_gain: float = 0.36
    endpoint_between_sd: tuple[float, float, float] = (0.016, 0.014, 0.013)
    endpoint_within_sd: tuple[float, float, float] = (0.007, 0.008, 0.007)
    path_noise_sd: tuple[float, float, float] = (0.0055, 0.004, 0.004)
    drift_lift_sd: float = 0.02
    drift_endpoint_sd: tuple[float, float, float] = (0.008, 0.025, 0.015)
    drift_path_sd: tuple[float, float, float] = (0.03, 0.02, 0.02)
    lift_rise: float = 4.745
    lift_fall: float = 7.203
    outward: float = 0.02265
    outward_within_sd: float = 0.01006
    outward_rise: float = 3.902
    outward_fall: float = 5.229
    outward_window: float = 0.9853
    correction: float = 0.0042
    correction_within_sd: float = 0.003
    correction_onset: float = 0.6177
    correction_fall: float = 2.0
    lift_skew_within_sd: float = 0.06781
    lift_kept: float = 0.5
    settle: float = 0.01188
    settle_onset: float = 0.6087
    settle_duration: float = 0.2311
    marker_noise_sd: float = 0.00012
    tremor_sd: float = 0.0001
    tremor_band: tuple[float, float] = (8.0, 12.0)
    noise_scale_sd: float = 0.1179
    filter_cutoff: float = 9.5
    filter_order: int = 4
    rest_padding: float = 0.3

    def __post_init__(self) -> None:
        per = {"n_baseline": 24, "n_cs_plus": 18, "n_cs_minus": 18}
        for name, each in per.items():
            if not 1 <= getattr(self, name) <= each * self.n_participants:
                raise InputError(f"SynthConfig.{name} must be in [1, {each * self.n_participants}] "
                                 f"for {self.n_participants} participants, got {getattr(self, name)}")
        if not (self.start_threshold > 0 and self.end_threshold > 0):
            raise InputError("SynthConfig thresholds must be positive")
        if self.n_slow_fear > self.n_participants:
            raise InputError(f"SynthConfig.n_slow_fear ({self.n_slow_fear}) exceeds n_participants "
                             f"({self.n_participants})")


# docs/method.md §5b: the original baseline recordings (261 trials) resampled to 20 points over each trial's own
# duration, as the classifier sees them; mean and sd over trials at points 1…20 [m/s], columns x (lateral),
# y (forward), z (up). The calibration targets of the model's shape, variability and noise.
RECORDED_PROFILE_MEAN = np.array([
    [.008, .031, .050, .049, .025, -.014, -.062, -.112, -.154, -.181,
     -.192, -.187, -.168, -.143, -.118, -.095, -.074, -.051, -.018, .030],
    [.006, .036, .101, .207, .348, .510, .667, .786, .848, .845,
     .784, .689, .577, .461, .353, .258, .178, .114, .063, .017],
    [.018, .068, .140, .209, .264, .281, .254, .205, .142, .073,
     .012, -.032, -.055, -.068, -.076, -.082, -.087, -.086, -.063, -.007],
]).T
RECORDED_PROFILE_SD = np.array([
    [.009, .023, .041, .055, .066, .071, .068, .071, .079, .084,
     .081, .069, .058, .054, .052, .050, .051, .050, .038, .023],
    [.007, .030, .084, .149, .199, .228, .237, .226, .203, .189,
     .197, .216, .225, .212, .180, .140, .100, .065, .037, .019],
    [.006, .032, .070, .093, .107, .106, .101, .102, .108, .104,
     .092, .082, .071, .062, .056, .052, .050, .051, .044, .019],
]).T
# docs/method.md §5, the original recordings' table: (mean, sd) over trials per class, in samples, mm, mm/s (the
# units of :func:`study_statistics`).
RECORDED_STATISTICS = {
    "baseline": {"samples": (98.9, 20.3), "peak_speed": (942, 175), "peak_time": (0.44, 0.07), "net_x": (-70, 20),
                 "net_y": (384, 20), "net_z": (54, 17), "highest_z": (88, 32)},
    "CS+": {"samples": (91.5, 26.7), "peak_speed": (1016, 199), "peak_time": (0.44, 0.06), "net_x": (-71, 17),
            "net_y": (392, 19), "net_z": (62, 19), "highest_z": (84, 34)},
    "CS-": {"samples": (88.6, 18.4), "peak_speed": (1006, 174), "peak_time": (0.45, 0.06), "net_x": (-76, 16),
            "net_y": (390, 19), "net_z": (59, 18), "highest_z": (85, 34)},
}
# docs/method.md §5: net displacement (last minus first position) of the original recordings per class, (mean, sd)
# over trials per axis (x, y, z) [m].
RECORDED_NET_DISPLACEMENT = {
    "baseline": ((-0.070, 0.384, 0.054), (0.020, 0.020, 0.017)),
    "CS+": ((-0.071, 0.392, 0.062), (0.017, 0.019, 0.019)),
    "CS-": ((-0.076, 0.390, 0.059), (0.016, 0.019, 0.018)),
}
# docs/method.md §5b "Smoothness", :func:`kinencode.model.plausibility.figures` on the 261 original baseline trials:
# 1st percentile, median, 99th percentile.
RECORDED_SMOOTHNESS = {
    "normalised_jerk": (18.4, 41.8, 92.2),
    "acceleration_jump": (0.33, 0.56, 1.77),  # [m/s²]
    "velocity_jump": (0.027, 0.042, 0.116),  # [m/s]
    "peak_time": (0.31, 0.44, 0.63),
}


def baseline_profile(trials: TrialSet, n_points: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sd over the baseline trials of their velocity resampled to ``n_points`` over each one's duration.

    The classifier's view of a reach (:func:`kinencode.signals.resample`); (n_points, 3) each [m/s], comparable
    with :data:`RECORDED_PROFILE_MEAN` and :data:`RECORDED_PROFILE_SD`.
    """
    base = [t.velocity for t, c in zip(trials, (class_of(t) for t in trials)) if c == "baseline"]
    if not base:
        raise InputError("baseline_profile needs baseline trials (metadata phase='baseline')")
    profiles = np.stack([signals.resample(v, n_points) for v in base])
    return profiles.mean(axis=0), profiles.std(axis=0, ddof=1)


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
    return [_Participant(participant_name(i), feared_colour(i), float(log_d[i]), float(practice[i]), float(fear[i]),
                         float(peak[i]), float(lift[i]), endpoint[i], drift[i]) for i in range(n)]


def _grasp_point(target: str, cfg: SynthConfig) -> np.ndarray:
    cube = lab.CUBE_POSITIONS[target]
    midline = np.mean([c[0] for c in lab.CUBE_POSITIONS.values()])
    return np.array([midline + cfg.target_x_gain * (cube[0] - midline), cube[1] - cfg.grasp_setback,
                     cube[2] + cfg.grasp_height])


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


def _bump(s: np.ndarray, rise: float, fall: float) -> np.ndarray:
    """A position excursion ``u^rise (1 − u)^fall`` scaled to a maximum of 1, zero outside [0, 1].

    With rise, fall > 1 it leaves and returns with zero velocity; its peak is at ``u = rise / (rise + fall)``, so
    a fall longer than the rise gives a fast excursion and a slow return.
    """
    u = np.clip(s, 0.0, 1.0)
    top = rise / (rise + fall)
    return u**rise * (1.0 - u) ** fall / (top**rise * (1.0 - top) ** fall)


def _step(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk step ``10u³ − 15u⁴ + 6u⁵`` from 0 to 1 over u in [0, 1] (Flash & Hogan)."""
    u = np.clip(s, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _pipeline_noise(n: int, cfg: SynthConfig, scale: float, rng: np.random.Generator) -> np.ndarray:
    """Marker noise plus physiological tremor (n, 3) [m], before the pipeline's filter: white noise of sd
    ``marker_noise_sd`` and noise band-passed to ``tremor_band`` [Hz] of sd ``tremor_sd``, both times ``scale``."""
    tremor = scipy.signal.sosfiltfilt(_tremor_band(cfg), rng.standard_normal((n, 3)), axis=0)
    tremor *= cfg.tremor_sd / max(float(tremor.std()), 1e-12)
    return scale * (cfg.marker_noise_sd * rng.standard_normal((n, 3)) + tremor)


@functools.lru_cache(maxsize=8)
def _low_pass(cfg: SynthConfig) -> np.ndarray:
    """The recording pipeline's Butterworth low-pass (second-order sections)."""
    return scipy.signal.butter(cfg.filter_order, cfg.filter_cutoff / (0.5 / cfg.dt), output="sos")


@functools.lru_cache(maxsize=8)
def _tremor_band(cfg: SynthConfig) -> np.ndarray:
    """The tremor's band-pass (second-order sections)."""
    return scipy.signal.butter(2, [f / (0.5 / cfg.dt) for f in cfg.tremor_band], btype="bandpass", output="sos")


def recording_noise(n_samples: int, rng: np.random.Generator, *, gain: float = 1.0,
                    config: SynthConfig | None = None) -> np.ndarray:
    """The recording's high-frequency velocity noise (n_samples, 3) [m/s] at ``config.dt``.

    Marker noise and tremor as in a synthetic trial (scaled by a per-trial log-normal factor times ``gain``),
    filtered by the pipeline's zero-phase low-pass over ``rest_padding`` more on either side, differentiated by
    eq. (1). A smooth velocity profile plus this noise has the recordings' jerk and jumps (linearity of the filter).
    """
    cfg = config if config is not None else SynthConfig()
    pad = int(round(cfg.rest_padding / cfg.dt))
    scale = gain * float(np.exp(cfg.noise_scale_sd * rng.standard_normal()))
    noise = scipy.signal.sosfiltfilt(_low_pass(cfg), _pipeline_noise(n_samples + 2 * pad + 1, cfg, scale, rng), axis=0)
    return np.diff(noise, axis=0)[pad: pad + n_samples] / cfg.dt


def _movement(person: _Participant, meta: dict[str, Any], cfg: SynthConfig,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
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
    # A participant who lifts higher also grasps a little higher (their own grasp, not a session drift).
    end[2] += cfg.lift_kept * (person.lift - cfg.lift_mean)
    deviation = drift[4:7] + np.asarray(cfg.path_noise_sd) * rng.standard_normal(3)
    # Outwards is away from the cubes' midline seen from the start: the sign opposite to the reach's lateral leg.
    outwards = -np.sign(end[0] - lab.START_POSITION[0]) or 1.0
    excursion = max(cfg.outward + cfg.outward_within_sd * rng.standard_normal(), 0.0) * outwards
    correction = max(cfg.correction + cfg.correction_within_sd * rng.standard_normal(), 0.0) * outwards
    noise_scale = float(np.exp(cfg.noise_scale_sd * rng.standard_normal()))
    skew = float(np.exp(cfg.lift_skew_within_sd * rng.standard_normal()))

    pad = int(round(cfg.rest_padding / cfg.dt))
    span = max(1.0, cfg.settle_onset + cfg.settle_duration) * duration
    s = np.arange(-pad, int(np.ceil(span / cfg.dt)) + 2 + pad) * cfg.dt / duration
    frac = _progress(s, where, order)
    lateral = excursion * _bump(s / cfg.outward_window, cfg.outward_rise, cfg.outward_fall)
    # The lateral leg overshoots inwards and returns: the recordings end in this outward correction (§5b).
    lateral -= correction * _bump((s - cfg.correction_onset) / (1.0 - cfg.correction_onset), 2.0, cfg.correction_fall)
    vertical = lift * _bump(s, cfg.lift_rise * skew, cfg.lift_fall / skew)
    vertical -= cfg.settle * (_step((s - cfg.settle_onset) / cfg.settle_duration) - frac)
    position = (lab.START_POSITION + (end - lab.START_POSITION) * frac[:, None]
                + (4.0 * frac * (1.0 - frac))[:, None] * deviation
                + np.stack([lateral, np.zeros_like(s), vertical], axis=1))
    # The noise has a generator of its own: its length follows the duration, and the study's stream must not.
    position += _pipeline_noise(len(s), cfg, noise_scale, np.random.default_rng(int(rng.integers(2**32))))
    position = scipy.signal.sosfiltfilt(_low_pass(cfg), position, axis=0)  # zero-phase, as the recording pipeline
    velocity = np.diff(position, axis=0) / cfg.dt  # eq. (1)
    speed = np.linalg.norm(velocity, axis=1)
    moving = np.flatnonzero(speed > cfg.start_threshold)
    first = int(moving[0])
    last = len(speed) - 1 - int(np.argmax(speed[::-1] > cfg.end_threshold))
    return velocity[first: last + 1], position[first]


def make_study(seed: int = 0, *, n_participants: int = 11, config: SynthConfig | None = None) -> TrialSet:
    """The synthetic study: wrist velocities [m/s] and positions [m] at 100 Hz, labelled CS+ 1, baseline 0, CS− None."""
    cfg = config if config is not None else SynthConfig()
    if n_participants != cfg.n_participants:
        scale = n_participants / cfg.n_participants
        cfg = dataclasses.replace(cfg, n_participants=n_participants, n_baseline=max(1, round(cfg.n_baseline * scale)),
                                  n_cs_plus=max(1, round(cfg.n_cs_plus * scale)),
                                  n_cs_minus=max(1, round(cfg.n_cs_minus * scale)))
    rng = np.random.default_rng(seed)
    people = _participants(cfg, rng)
    trials: list[Trial] = []
    for person in people:
        for meta in schedule(person.feared, rng):
            velocity, p0 = _movement(person, meta, cfg, rng)
            label = label_of(meta)
            tid = f"{person.name}_T{meta['trial_number']:03d}"
            trials.append(Trial.from_velocity(tid, person.name, label, cfg.dt, velocity, p0,
                                              participant_feared=person.feared, **meta))
    # Drop at random, per class, down to the original's counts.
    classes = np.array([class_of(t) for t in trials])
    keep = keep_counts(classes, {"baseline": cfg.n_baseline, "CS+": cfg.n_cs_plus, "CS-": cfg.n_cs_minus}, rng)
    return TrialSet([t for t, k in zip(trials, keep) if k], name=f"synthetic-study-{seed}")



def study_of_size(n_trials: int, seed: int = 0, *, config: SynthConfig | None = None) -> TrialSet:
    """A synthetic study of exactly ``n_trials`` trials: as many participants of the default design as it takes
    (59 trials each), the last one cut short."""
    if n_trials < 2:
        raise InputError(f"a study needs at least 2 trials, got {n_trials}")
    cfg = config if config is not None else SynthConfig()
    per_person = cfg.n_baseline + cfg.n_cs_plus + cfg.n_cs_minus
    study = make_study(seed, n_participants=max(1, -(-n_trials * cfg.n_participants // per_person)), config=cfg)
    return study.subset(list(range(min(n_trials, len(study)))), name=f"synthetic study of {n_trials} trials")


def _single_peaked(speed: np.ndarray, prominence: float = 0.05) -> bool:
    peaks, _ = scipy.signal.find_peaks(speed, prominence=prominence * float(speed.max()))
    return len(peaks) <= 1


def study_statistics(trials: TrialSet) -> dict[str, dict[str, float]]:
    """The docs/method.md §5 table per class ("baseline", "CS+", "CS-"): means and sds in samples, mm, mm/s.

    Per trial: ``samples`` (its length), ``peak_speed`` [mm/s], ``peak_time`` (index of the peak over the last
    index), ``net_x``/``net_y``/``net_z`` (last minus first position [mm]), ``highest_z`` (highest z above the
    first position [mm]), ``path_length`` [mm]. Each gives ``<name>_mean`` and ``<name>_sd`` (over trials), plus
    ``samples_min``/``samples_max``, ``n`` and ``single_peaked`` (the share of trials whose speed has one peak of
    prominence ≥ 5 % of its maximum). Per participant: ``<name>_between_sd`` (sd of the participants' means) and
    ``<name>_within_sd`` (pooled sd around them) for samples, peak speed and highest z.
    """
    out: dict[str, dict[str, float]] = {}
    classes = np.array([class_of(t) for t in trials])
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
