"""The trained corrector as a NumPy forward pass (no torch at run time), saved to and loaded from ``.npz``."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from kinencode.corrector.env import ALPHAS, N_STATE, state
from kinencode.corrector.smooth_env import GAINS, N_SMOOTH_STATE
from kinencode.errors import InputError

__all__ = ["Policy", "SmoothPolicy"]


class Policy:
    """The greedy corrector: α = ALPHAS[argmax Q(ξ)], a NumPy forward pass; implements ``online.Corrector``.

    Args:
        weights: [(W1, b1), (W2, b2), (W3, b3)] with W of shape (out, in), as in ``torch.nn.Linear``.
        k_s: the settling time [samples] the policy was trained with (part of its state).
        position_scale: the human's position [m] is divided by this in the state.
        error_scale: the position error p_h − p_a [m] is divided by this.
        velocity_scale: velocities [m/s] are divided by this.
        k_out: the episode horizon [samples]; k_s enters the state as k_s / k_out.
    """

    n_state = N_STATE
    n_actions = len(ALPHAS)

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], *, k_s: float, position_scale: float,
                 error_scale: float, velocity_scale: float, k_out: int) -> None:
        self.weights = [(np.ascontiguousarray(w, np.float64), np.asarray(b, np.float64)) for w, b in weights]
        # (in, out) copies for the forward pass: a contiguous right operand and no per-call transpose (half the
        # cost of a decision on the stream's path).
        self._forward = [(np.ascontiguousarray(w.T), b) for w, b in self.weights]
        self.k_s, self.k_out = float(k_s), int(k_out)
        self.position_scale, self.error_scale, self.velocity_scale = float(position_scale), float(error_scale), \
            float(velocity_scale)

    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Q of scaled states (..., 13) -> (..., 8)."""
        h = np.asarray(state, np.float64)
        *hidden, (w_out, b_out) = self._forward
        for w, b in hidden:
            h = h @ w
            h += b
            np.maximum(h, 0.0, out=h)
        h = h @ w_out
        h += b_out
        return h

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray) -> np.ndarray:
        """α (3,) for samples t … t+ΔT−1 from positions [m] relative to the start and the last velocities [m/s]."""
        s = state(np.asarray(p_h, np.float64), np.asarray(p_a, np.float64), np.asarray(v_h, np.float64),
                   np.asarray(v_a, np.float64), self.k_s, position_scale=self.position_scale,
                   error_scale=self.error_scale, velocity_scale=self.velocity_scale, k_out=self.k_out)
        return ALPHAS[int(np.argmax(self.q_values(s)))]

    def save(self, path: str | Path) -> Path:
        """Write the weights and the state's scaling to an ``.npz`` file."""
        path = Path(path)
        arrays = ({f"w{i}": w for i, (w, _) in enumerate(self.weights)}
                  | {f"b{i}": b for i, (_, b) in enumerate(self.weights)})
        np.savez_compressed(path, **arrays, k_s=self.k_s, position_scale=self.position_scale,
                            error_scale=self.error_scale, velocity_scale=self.velocity_scale, k_out=self.k_out)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Policy:
        """Read a policy saved by :meth:`save`; a missing key or a wrong shape is a ValueError naming the file."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except Exception as e:  # noqa: BLE001 - any unreadable file is the same error for the user
            raise InputError(f"{path}: not a readable corrector policy ({e})") from None
        scalars = ("k_s", "position_scale", "error_scale", "velocity_scale", "k_out")
        for key in ("w0", "b0", "w1", "b1", "w2", "b2", *scalars):
            if key not in d:
                raise InputError(f"{path}: corrector policy lacks {key!r} (has {', '.join(sorted(d))})")
        hidden = d["w0"].shape[0] if d["w0"].ndim == 2 else -1
        expected = {"w0": (hidden, cls.n_state), "b0": (hidden,), "w1": (hidden, hidden), "b1": (hidden,),
                    "w2": (cls.n_actions, hidden), "b2": (cls.n_actions,)}
        for key, shape in expected.items():
            if d[key].shape != shape:
                raise InputError(f"{path}: corrector policy {key} has shape {d[key].shape}, expected {shape}")
        for key in scalars:
            if d[key].shape != ():
                raise InputError(f"{path}: corrector policy {key} should be a scalar, has shape {d[key].shape}")
        return cls([(d[f"w{i}"], d[f"b{i}"]) for i in range(3)], k_s=float(d["k_s"]),
                   position_scale=float(d["position_scale"]), error_scale=float(d["error_scale"]),
                   velocity_scale=float(d["velocity_scale"]),
                   k_out=int(d["k_out"]))


class SmoothPolicy(Policy):
    """The greedy smooth corrector: a gain level GAINS[argmax Q(state)]; implements ``smooth.GainCorrector``.

    Same weights and scaling as :class:`Policy`; the state is :func:`kinencode.corrector.smooth_env.smooth_state`.
    """

    n_state = N_SMOOTH_STATE
    n_actions = len(GAINS)

    def act(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, c: float,  # type: ignore[override]
            gain: float, reference_length: int, predicted_error: np.ndarray) -> float:
        """Target gain g for the ramp starting at t (see :class:`kinencode.alter.smooth.GainCorrector`)."""
        s = self.state(t, p_h, p_a, v_h, v_a, c, gain, reference_length, predicted_error)
        return float(GAINS[int(np.argmax(self.q_values(s)))])

    def state(self, t: int, p_h: np.ndarray, p_a: np.ndarray, v_h: np.ndarray, v_a: np.ndarray, c: float, gain: float,
              reference_length: int, predicted_error: np.ndarray) -> np.ndarray:
        """:func:`kinencode.corrector.smooth_env.smooth_state` of one stream (21,), written out: one array built and
        scaled in one multiplication per decision (a test checks both agree)."""
        progress = max(1.0 - t / max(float(reference_length), 1.0), 0.0)
        s = np.concatenate((p_h, p_h - p_a, v_h, v_h - v_a,
                            (self.k_s / self.k_out, math.sqrt(float(v_h @ v_h)), t / self.k_s, c, gain, progress),
                            predicted_error))
        s *= self.state_scale
        return s

    @functools.cached_property
    def state_scale(self) -> np.ndarray:
        """What :meth:`state` multiplies the raw state by (21,): the position, error and velocity scales."""
        pos, err, vel = 1.0 / self.position_scale, 1.0 / self.error_scale, 1.0 / self.velocity_scale
        return np.array([pos] * 3 + [err] * 3 + [vel] * 6 + [1.0, vel, 1.0, 1.0, 1.0, 1.0] + [err] * 3)

    def as_arrays(self) -> dict[str, np.ndarray | float]:
        """This greedy policy for the smooth stream's compiled step (:mod:`kinencode.alter.smooth_step`), which builds
        the state and runs the forward pass itself: the state's scale, the weights as (in, out), the biases, the
        gain levels, k_s and k_out."""
        (w0, b0), (w1, b1), (w2, b2) = self._forward
        return dict(scale=self.state_scale, w0=w0, b0=b0, w1=w1, b1=b1, w2=w2, b2=b2,
                    gains=np.ascontiguousarray(GAINS, np.float64), k_s=self.k_s, k_out=float(self.k_out))
