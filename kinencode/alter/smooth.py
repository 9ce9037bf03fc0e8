"""The smooth streaming alterer: the online scheme of Sec. III-C without steps a person never makes.

The same decisions as :class:`kinencode.alter.online.OnlineAlterer`, at the same instants from the same samples,
but nothing the output depends on jumps:

* **c ramps**: at T_i the new target c_i is reached along the minimum-jerk ramp ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``
  over the ΔT samples that follow (from c = 1 at T0), so c(t) is continuous with zero first and second derivative.
* **Recordings come to rest**: where the reference ends, and where the person's stream gives a zero sample after a
  moving one, the last moving sample is brought to 0 along a quintic that carries on the recording's last change of
  velocity and ends flat (:func:`rest_plan`, :func:`resting`, :func:`come_to_rest`).
* **The correction aims at the end** (:func:`aim_correction`): ``v_u = g·ê·‖v_b‖ / max(L_b, L_MIN)``, with
  v_b = c·v_h + (1−c)·v_r, ê = (p_h − p_a) + (1−c)·(D_η − D_r) the end error predicted from the nearest D_¬e trial
  η less :data:`AIM_RADIUS` (D: displacement still to come), L_b = c·L_η + (1−c)·L_r the path still to come. A
  corrector picks a gain level g_i at every T_i; g ramps to it along the same ramp (rate ≤ 1.875·|Δg|/ΔT per
  sample).

Causal and O(N) per sample like the paper's scheme; :class:`kinencode.corrector.SmoothCorrectionEnv` replays
exactly this arithmetic, batched. Why each rule: docs/rationale.md, "smooth.py".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from kinencode import signals
from kinencode.alter import smooth_step as kernel
from kinencode.alter.online import OnlineAlterer, OnlineConfig, per_array
from kinencode.model.blending import WTable

if TYPE_CHECKING:
    from kinencode.model.encoder import Encoder

AIM_RADIUS = 0.010
"""[m]: the correction aims at the edge of a ball this wide around the predicted end, not its centre: only what
exceeds it is corrected (the terminal condition asks for δ_pos = 20 mm; the other 10 mm are left for the
prediction's error). The smaller the correction, the more of the encoding survives it (on the training trials of the
embedded study, constant g = 0.5: encodes 0.44 → 0.50 at 0 → 8 mm, 0.53 at 12 mm)."""
L_MIN = 0.02
"""[m]: the remaining path below which the aim correction no longer speeds up (it would divide by ~0 at the end)."""

REST = 20
"""The most samples over which an ended recording is brought to rest (:func:`rest_plan`)."""
REST_CURVATURE = 1.0
"""[m/s²]: the acceleration jump, per sample, that bringing a recording to rest may reach (:func:`rest_plan`; about half
the human range's upper bound on the embedded study, 2.3)."""
REST_STOP = 1.0
"""[m/s²]: how much of the recording's last change of velocity its rest stops at once (:func:`rest_plan`). On the
embedded bundle's select split (e_des = 1 / 0, ``online_smooth_corrector``'s usable rate, the bundle trained before
the rest changed): 0
gives 0.354 / 0.543 with 6 / 5 trials double-peaked, 0.5 gives 0.354 / 0.543 (5 / 3), 1.0 gives 0.354 / 0.543
(3 / 2), 1.5 gives 0.333 / 0.571 (3 / 1); the rest that starts flat (before) 0.292 / 0.457."""

__all__ = ["AIM_RADIUS", "L_MIN", "REST", "GainCorrector", "aim_correction", "remaining", "SmoothAlterer",
           "come_to_rest",
           "min_jerk", "ramp", "REST_CURVATURE", "REST_STOP", "rest_plan", "rested_references", "resting"]


def min_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """The minimum-jerk ramp s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (clipped outside): 0 → 1, flat at both ends."""
    if isinstance(tau, float):  # the stream's scalar path: plain floats, no array overhead per sample
        s = min(max(tau, 0.0), 1.0)
    else:
        s = np.clip(tau, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def ramp(start: np.ndarray | float, target: np.ndarray | float, k: np.ndarray | int, length: int) -> np.ndarray | float:
    """The value k samples after a ramp from ``start`` to ``target`` over ``length`` samples began (k = 0: start)."""
    tau = k / length if isinstance(k, int) else np.asarray(k, np.float64) / length
    return start + (target - start) * min_jerk(tau)


def rest_plan(last: np.ndarray, before: np.ndarray, dt: float, longest: int = REST,
              curvature: float = REST_CURVATURE, stop: float = REST_STOP) -> tuple[np.ndarray, np.ndarray]:
    """How a recording that stops at ``last`` (..., 3) [m/s], the sample after ``before``, comes to rest: the slope
    (..., 3) [m/s per sample] its rest starts with and the rest's length (...) [samples].

    A recording ends at a speed threshold while its velocity still changes, often turning as the hand closes on the
    object (docs/method.md §5). A rest that starts flat stops that change at once: an acceleration jump of the last
    change over dt (up to 5.5 m/s² on the embedded study, against a human bound near 2.3). So the rest stops only
    ``stop``·dt of the last change A = last − before at once (an acceleration jump of at most ``stop``), carries on
    the rest of it, A' = A·max(0, 1 − ``stop``·dt / |A|), and comes to zero with zero slope and curvature
    (:func:`resting`). Carrying on a change overshoots (the hand turning at the end speeds up again, a second speed
    peak); stopping part of it at once bounds that. The rest's length L is the shortest for which the quintic's
    second difference stays within ``curvature``·dt: |last|·5.774 / L² + |A'|·3.940 / L ≤ ``curvature``·dt, clipped
    to [2, ``longest``]."""
    last = np.asarray(last, np.float64)
    change = last - np.asarray(before, np.float64)
    v = np.sqrt(np.sum(last * last, axis=-1))
    a = np.sqrt(np.sum(change * change, axis=-1))
    keep = np.maximum(0.0, 1.0 - stop * dt / np.maximum(a, 1e-12))
    change, a = change * keep[..., None], a * keep
    k = curvature * dt
    h1a = kernel.H1_CURVATURE * a
    shortest = (h1a + np.sqrt(h1a * h1a + 4.0 * k * kernel.H0_CURVATURE * v)) / (2.0 * k)
    return change, np.clip(np.ceil(shortest - 1e-9), 2, longest).astype(np.int64)


def resting(last: np.ndarray, slope: np.ndarray, k: np.ndarray | int, length: np.ndarray | int) -> np.ndarray:
    """A velocity ``last`` (..., 3) [m/s] brought to rest along :func:`rest_plan`'s quintic: its value k ≥ 1 samples
    on, ``last``·h₀(τ) + ``length``·``slope``·h₁(τ) with τ = k / ``length`` (clipped to 1) and the quintic Hermite
    basis h₀ = 1 − 10τ³ + 15τ⁴ − 6τ⁵, h₁ = τ − 6τ³ + 8τ⁴ − 3τ⁵: the recording's value and slope and no curvature at
    τ = 0, rest with zero slope and curvature at 1."""
    n = np.asarray(length, np.float64)
    tau = np.clip(np.asarray(k, np.float64) / n, 0.0, 1.0)
    t3 = tau * tau * tau
    h0 = 1.0 + t3 * (-10.0 + tau * (15.0 - 6.0 * tau))
    h1 = (tau + t3 * (-6.0 + tau * (8.0 - 3.0 * tau))) * n
    return np.asarray(last, np.float64) * h0[..., None] + np.asarray(slope, np.float64) * h1[..., None]


def come_to_rest(velocity: np.ndarray, horizon: int, dt: float) -> np.ndarray:
    """A recorded velocity (T, 3) [m/s] whose last moving sample is brought to rest after it (:func:`rest_plan`,
    :func:`resting`); zero-padded (or cut) to ``max(horizon, its length + the rest's)`` samples."""
    v = np.asarray(velocity, np.float64)
    n = int(signals.signal_length(v))
    if not n:
        return np.zeros((max(horizon, 0), 3))
    slope, length = rest_plan(v[n - 1], v[n - 2] if n >= 2 else np.zeros(3), dt)
    length = int(length)
    out = np.zeros((max(horizon, n + length), 3))
    out[:n] = v[:n]
    out[n: n + length] = resting(v[n - 1], slope, np.arange(1, length + 1), length)
    return out


def remaining(velocities: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """What is still to come from each sample t on (t included), for signals (..., T, 3) [m/s]: the displacement
    D(t) = Σ_{s≥t} v(s)·dt (..., T, 3) [m] and the path L(t) = Σ_{s≥t} ‖v(s)‖·dt (..., T) [m]."""
    v = np.asarray(velocities, np.float64)
    d = np.flip(np.cumsum(np.flip(v, axis=-2), axis=-2), axis=-2) * dt
    path = np.flip(np.cumsum(np.flip(np.linalg.norm(v, axis=-1), axis=-1), axis=-1), axis=-1) * dt
    return np.ascontiguousarray(d), np.ascontiguousarray(path)  # contiguous: the compiled stream step reads them


def aim_correction(error: np.ndarray, c: np.ndarray | float, d_eta: np.ndarray, d_ref: np.ndarray,
                   l_eta: np.ndarray | float, l_ref: np.ndarray | float, v_blend: np.ndarray,
                   gain: np.ndarray | float) -> np.ndarray:
    """The smooth scheme's correction v_u [m/s] (module docstring), (3,) or batched (B, 3).

    ``error`` = p_h − p_a [m]; ``d_eta``, ``d_ref`` the displacements [m] and ``l_eta``, ``l_ref`` the paths [m]
    still to come of η and v_r; ``v_blend`` the blend's velocity [m/s] at this sample; ``gain`` g.
    """
    if isinstance(c, float):  # one stream: (3,) vectors and floats
        predicted = error + (1.0 - c) * (d_eta - d_ref)
        norm = math.sqrt(float(predicted @ predicted))
        path = max(c * l_eta + (1.0 - c) * l_ref, L_MIN)
        # Aim at the edge of the AIM_RADIUS ball: correct only the excess.
        shrink = max(0.0, 1.0 - AIM_RADIUS / max(norm, 1e-12))
        return (gain * math.sqrt(float(v_blend @ v_blend)) / path * shrink) * predicted
    c = np.asarray(c, np.float64)
    predicted = error + (1.0 - c)[..., None] * (d_eta - d_ref)
    norm = np.sqrt(np.sum(predicted * predicted, axis=-1))
    path = np.maximum(c * l_eta + (1.0 - c) * l_ref, L_MIN)
    shrink = np.maximum(0.0, 1.0 - AIM_RADIUS / np.maximum(norm, 1e-12))
    speed = np.sqrt(np.sum(v_blend * v_blend, axis=-1))
    return (np.asarray(gain, np.float64) * speed / path * shrink)[..., None] * predicted


def _remaining_of(velocities: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`remaining` of a training set, computed once per array (every alterer of a bundle shares its D_¬e)."""
    return per_array(velocities, lambda: remaining(velocities, dt), "remaining", float(dt))


def rested_references(encoding: np.ndarray, dt: float, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every reference of D_e (N, H, 3) brought to rest (:func:`come_to_rest`, zero-padded to one length) with its
    :func:`remaining` displacement and path: (rested (N, H', 3), D (N, H', 3), L (N, H')). Computed once per array,
    so that choosing the reference at T0 is a lookup, not a pass over the signal (it fell on 1 % of the samples and set
    the stream's p99); trailing zeros change none of the values."""
    def compute() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rest = [come_to_rest(v, horizon, dt) for v in np.asarray(encoding, np.float64)]
        rested = np.zeros((len(rest), max(len(r) for r in rest), 3))
        for i, r in enumerate(rest):
            rested[i, : len(r)] = r
        return (rested, *remaining(rested, dt))

    return per_array(encoding, compute, "rested", float(dt), int(horizon))


def _lengths_of(velocities: np.ndarray) -> np.ndarray:
    """:func:`kinencode.signals.signal_length` of a training set, computed once per array."""
    return per_array(velocities, lambda: np.asarray(signals.signal_length(velocities)), "lengths")


class GainCorrector(Protocol):
    """A smooth corrector: chooses the target gain level of the correction at every decision instant."""

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, c: float,
            gain: float, reference_length: int, predicted_error: np.ndarray) -> float:
        """Target gain g ∈ [0, g_max] for the ramp starting at t, from positions [m] relative to the start, the last
        velocities [m/s], the target c just read, the gain now, the reference's length [samples] and the error
        predicted at the end [m] (ê of :func:`aim_correction`)."""
        ...


def _index_property(slot: int, doc: str) -> property:
    """An index of the compiled step's integer state as an attribute: None where the state holds −1."""
    def get(self) -> int | None:
        i = int(self._n[slot])
        return None if i < 0 else i

    def put(self, i: int | None) -> None:
        self._n[slot] = -1 if i is None else i

    return property(get, put, doc=doc)


class SmoothAlterer(OnlineAlterer):
    """The smooth online scheme (module docstring); same arguments as :class:`OnlineAlterer`.

    ``corrector`` is a :class:`GainCorrector`; ``alpha_history`` records the gain g(t) on every axis, and
    ``c_history`` the ramped c(t). Each sample is one call of the compiled step (:mod:`kinencode.alter.smooth_step`); a
    corrector with ``as_arrays()`` (the trained :class:`kinencode.corrector.SmoothPolicy`) runs inside it, any other
    is asked from Python at each decision.
    """

    def __init__(self, table: WTable, not_encoding: np.ndarray, encoding: np.ndarray, *, dt: float,
                 config: OnlineConfig = OnlineConfig(), corrector: GainCorrector | None = None,
                 p_start: np.ndarray | None = None, encoder: Encoder | None = None,
                 assumption_checked: bool = False) -> None:
        # The stream's state, which the compiled step reads and writes (the attributes below are views of it).
        self._f = np.zeros(kernel.N_F)
        self._n = np.zeros(kernel.N_N, np.int64)
        self._f[[kernel.C_FROM, kernel.C_TO, kernel.C]] = 1.0
        self._n[[kernel.ETA_FROM, kernel.ETA_TO, kernel.NEAREST, kernel.REFERENCE]] = -1
        super().__init__(table, not_encoding, encoding, dt=dt, config=config, corrector=None, p_start=p_start,
                         encoder=encoder, assumption_checked=assumption_checked)
        self.gain_corrector = corrector
        self._f[kernel.PSTART: kernel.PSTART + 3] = self.p_start
        policy = getattr(corrector, "as_arrays", None)
        mode = 0 if corrector is None else 1 if policy is not None else 2
        rested, d_ref, l_ref = rested_references(self._en, dt, self.horizon)
        if corrector is None:
            d_ne, l_ne = np.zeros((0, 0, 3)), np.zeros((0, 0))
        else:
            d_ne, l_ne = _remaining_of(not_encoding, dt)
        if policy is not None:
            weights = policy()
            k_s, k_out = weights.pop("k_s"), weights.pop("k_out")
            forward = tuple(weights[k] for k in ("scale", "w0", "b0", "w1", "b1", "w2", "b2", "gains"))
        else:
            k_s, k_out = 1.0, 1.0
            forward = (np.ones(21), np.zeros((21, 1)), np.zeros(1), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 1)),
                       np.zeros(1), np.zeros(1))
        self._config = np.array([config.t0, config.delta_t, config.match == "altered", mode, dt, REST, AIM_RADIUS,
                                 L_MIN, k_s / k_out, k_s, REST_CURVATURE, REST_STOP], np.float64)
        self._arrays = (self._ne_by_t, self._en_by_t, self._cum_ne, self._cum_en, rested, d_ref, l_ref,
                        _lengths_of(self._en).astype(np.int64), d_ne, l_ne, np.ascontiguousarray(table.index),
                        np.asarray(table.grid, np.float64), *forward)
        self._alpha = np.zeros(3)

    # The state as attributes, read and written through the arrays the step advances.
    t = property(lambda self: int(self._n[kernel.T]), lambda self, v: self._n.__setitem__(kernel.T, v))
    c = property(lambda self: float(self._f[kernel.C]), lambda self, v: self._f.__setitem__(kernel.C, v))
    gain = property(lambda self: float(self._f[kernel.GAIN]))
    p_h = property(lambda self: self._f[kernel.PH: kernel.PH + 3].copy(),
                   lambda self, v: self._f.__setitem__(slice(kernel.PH, kernel.PH + 3), v))
    p_a = property(lambda self: self._f[kernel.PA: kernel.PA + 3].copy(),
                   lambda self, v: self._f.__setitem__(slice(kernel.PA, kernel.PA + 3), v))

    nearest = _index_property(kernel.NEAREST, "The D_¬e trial nearest to the samples so far (None before the first).")
    reference = _index_property(kernel.REFERENCE, "The reference v_r, chosen at T0 (None before).")

    def push(self, v_h: np.ndarray) -> np.ndarray:
        """Take the human velocity sample at t [m/s]; return the altered one [m/s] and advance t."""
        v_h = np.ascontiguousarray(v_h, np.float64).reshape(3)
        v_a = np.empty(3)
        f, n = self._f, self._n
        if kernel.step(f, n, v_h, v_a, self._config, *self._arrays) == kernel.ASK:
            p0 = self.p_start
            f[kernel.G_TO] = float(self.gain_corrector.act(
                int(n[kernel.T]), self.p_h - p0, self.p_a - p0, v_h, v_a, float(f[kernel.C_TO]),
                float(f[kernel.G_FROM]), int(n[kernel.REF_LEN]), f[kernel.PRED: kernel.PRED + 3].copy()))
        gain = f[kernel.GAIN]
        if gain != self._alpha[0]:  # the history shares one array per gain level held (nobody writes into them)
            self._alpha = np.full(3, gain)
        self.c_history.append(float(f[kernel.C]))
        self.alpha_history.append(self._alpha)
        self.nearest_history.append(int(n[kernel.NEAREST]))
        self._v_h.append(v_h)
        self._v_a.append(v_a)
        return v_a
