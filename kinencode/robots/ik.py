"""Position-only inverse kinematics: a lab-frame wrist path -> a joint trajectory with per-frame residuals.

Damped least squares on Pinocchio's frame Jacobian (translation rows, LOCAL_WORLD_ALIGNED), with a null-space pull
toward the home posture, clipped to the joint limits, each frame warm-started from the previous one. Near a
singularity the damping grows (Maciejewski & Klein's variable damping, :data:`SINGULAR_MARGIN`), so that an arm
straightening at the edge of its reach does not snap. A target out of reach is never an error: its frame is flagged
(``reachable`` false) and the posture stays finite and within limits.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv, dsyev

from kinencode.errors import InputError
from kinencode.io.atomic import atomic_write
from kinencode.robots.registry import Robot

__all__ = ["FrameSolver", "IKResult", "SINGULAR_MARGIN", "StreamSolver", "solve_trajectories", "solve_trajectory",
           "write_joint_csv"]

SINGULAR_MARGIN = 0.06
"""ε [m]: where the position Jacobian's smallest singular value σ falls below it, the damping λ² grows by ε² − σ²
(the variable damping of Maciejewski & Klein, on the smallest singular value, with λ_max = ε), so JJᵀ + λ²I never
has an eigenvalue below ε² + λ₀² and a step never exceeds what a lever arm of ε allows. Without it (0), the avatar's
elbow straightens by 0.162 rad in one 100 Hz frame where the embedded study's trial P012_T003 reaches beyond the arm
(σ falls to 0.018 m). Measured over
every trial of the embedded study (tests/test_ik.py): the avatar's largest joint step 0.162 → 0.086 rad, its frames
within 1 mm 0.9987 → 0.9981 (the frames at the edge of reach lag a little); the Panda's, which never comes so near a
singularity, unchanged (0.036 rad, 1.0000)."""

_EYE3 = np.eye(3)
_LIMIT_MARGIN = 1e-6
"""A joint within this distance of a limit [rad] counts as at the limit."""


@dataclasses.dataclass(frozen=True)
class IKResult:
    """A solved joint trajectory.

    Attributes:
        q: Postures (T, nq) [rad], in ``joint_names`` order.
        residual: ‖fk(q_t) − target_t‖ (T,) [m], computed on the returned postures.
        reachable: residual ≤ tolerance (T,).
        limit_hits: Number of joints at a limit (T,), per frame.
        max_joint_step: Largest |q_t+1 − q_t| over joints and frames [rad] (0 for a single frame).
        joint_names: Names of the configuration's joints.
        tol: The tolerance [m] behind ``reachable``.
        iterations: Damped least-squares iterations spent (T,).
    """

    q: np.ndarray
    residual: np.ndarray
    reachable: np.ndarray
    limit_hits: np.ndarray
    max_joint_step: float
    joint_names: tuple[str, ...]
    tol: float
    iterations: np.ndarray

    @property
    def reachable_fraction(self) -> float:
        """Fraction of frames within tolerance."""
        return float(np.mean(self.reachable)) if len(self.reachable) else 1.0


def solve_trajectory(
    robot: Robot,
    targets: np.ndarray,
    *,
    tol: float = 1e-3,
    iters: int = 4,
    first_iters: int = 100,
    damping: float = 1e-2,
    posture_gain: float = 0.05,
    max_error: float = 0.05,
    singular_margin: float = SINGULAR_MARGIN,
    q0: np.ndarray | None = None,
) -> IKResult:
    """Joint trajectory whose end effector follows lab-frame targets (T, 3) [m].

    Args:
        robot: A loaded robot (:func:`kinencode.robots.registry.load_robot`).
        targets: Wrist positions in the lab frame (T, 3) [m].
        tol: Residual [m] at which a frame stops iterating and counts as reached.
        iters: Maximum iterations per frame after the first.
        first_iters: Maximum iterations of the first frame (it starts from ``q0``, possibly far away).
        damping: λ [m] of the damped least squares (JJᵀ + λ²I).
        posture_gain: Fraction of the distance to the home posture pulled back per iteration, in the null space.
        max_error: The task error is clipped to this norm [m] per iteration, which bounds the step far from reach.
        singular_margin: ε [m] of the variable damping near singularities (:data:`SINGULAR_MARGIN`; 0: none).
        q0: Starting posture (nq,) [rad]; default the robot's home.
    """
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise InputError(f"targets must be (T, 3), got {targets.shape}")
    if not np.all(np.isfinite(targets)):
        raise InputError(f"targets are not finite at frame {int(np.flatnonzero(~np.isfinite(targets).all(1))[0])}")
    solver = FrameSolver(robot, tol=tol, damping=damping, posture_gain=posture_gain, max_error=max_error,
                         singular_margin=singular_margin)
    q = np.clip(robot.q_home if q0 is None else np.asarray(q0, dtype=np.float64), solver.lo, solver.hi)
    base_targets = robot.lab_to_base(targets)
    n_frames = len(targets)
    out_q = np.empty((n_frames, robot.model.nq))
    residual = np.empty(n_frames)
    spent = np.zeros(n_frames, dtype=np.int64)
    for t in range(n_frames):
        q, residual[t], spent[t] = solver.solve(q, base_targets[t], first_iters if t == 0 else iters)
        out_q[t] = q
    lo, hi = solver.lo, solver.hi
    limit_hits = ((out_q <= lo + _LIMIT_MARGIN) | (out_q >= hi - _LIMIT_MARGIN)).sum(axis=1)
    step = float(np.abs(np.diff(out_q, axis=0)).max()) if n_frames > 1 else 0.0
    return IKResult(q=out_q, residual=residual, reachable=residual <= tol, limit_hits=limit_hits,
                    max_joint_step=step, joint_names=robot.joint_names, tol=tol, iterations=spent)


class FrameSolver:
    """One robot's damped least squares, set up once (its own Pinocchio data buffer, so that solvers in separate
    threads can run at once); :meth:`solve` takes one base-frame target from a posture. Arguments as
    :func:`solve_trajectory`'s."""

    def __init__(self, robot: Robot, *, tol: float = 1e-3, damping: float = 1e-2, posture_gain: float = 0.05,
                 max_error: float = 0.05, singular_margin: float = SINGULAR_MARGIN) -> None:
        if not (math.isfinite(singular_margin) and singular_margin >= 0.0):
            raise InputError(f"the IK's singular margin must be a finite value >= 0 m, got {singular_margin}")
        self.robot, self.tol, self.posture_gain, self.max_error = robot, tol, posture_gain, max_error
        self.model, self.data, self.fid = robot.model, robot.model.createData(), robot.ee_frame_id
        self.lo, self.hi = self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()
        self.damp = damping**2 * np.eye(3)
        self.margin2 = singular_margin**2

    def solve(self, q: np.ndarray, target: np.ndarray, budget: int) -> tuple[np.ndarray, float, int]:
        """(posture, residual [m], iterations spent) for a base-frame target (3,) [m] from posture q, in at most
        ``budget`` iterations; the residual is that of the returned posture."""
        model, data, fid, lo, hi, damp0 = self.model, self.data, self.fid, self.lo, self.hi, self.damp
        margin2 = self.margin2
        q_home, tol, max_error, gain = self.robot.q_home, self.tol, self.max_error, self.posture_gain
        # Pinocchio's C++ calls do the kinematics; per iteration Python only forms one 3x3 system. Each call below is
        # the cheapest of its kind (LAPACK's dgesv without np.linalg.solve's checks, ‖e‖ as √(e·e), the limits as
        # max/min), since the per-call overhead is most of an iteration's time: the app and the live path wait here.
        jacobian, integrate, lower, upper, world = pin.computeFrameJacobian, pin.integrate, np.maximum, np.minimum, \
            pin.LOCAL_WORLD_ALIGNED
        for k in range(budget + 1):
            J = jacobian(model, data, q, fid, world)[:3]
            e = target - data.oMf[fid].translation
            err = math.sqrt(e @ e)
            if err < tol or k == budget:
                break
            if err > max_error:
                e *= max_error / err
            pull = gain * (q_home - q)
            jj = J @ J.T
            dq = J.T @ _solve(jj + _damping(jj, damp0, margin2), e - J @ pull) + pull
            q_next = integrate(model, q, dq)
            clipped = upper(lower(q_next, lo), hi)
            q = clipped if (clipped == q_next).all() else _limited_step(model, q, q_next, dq, J, e, pull, damp0,
                                                                         margin2)
        return q, err, k


class StreamSolver:
    """The IK of a stream of lab-frame targets, one at a time, each warm-started from the last posture: frame by
    frame what :func:`solve_trajectory` gives for the whole path (the first frame gets ``first_iters`` iterations,
    the others ``iters``), without its per-call set-up. Used by the live path, one sample at a time."""

    def __init__(self, robot: Robot, *, iters: int = 4, first_iters: int = 100, **options) -> None:
        self.solver = FrameSolver(robot, **options)
        self.iters, self.first_iters = iters, first_iters
        self.q: np.ndarray | None = None
        """The last posture (None before the first target)."""

    def solve(self, target: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """(posture (nq,) [rad], residual [m], within tolerance) for one lab-frame target (3,) [m]."""
        target = np.asarray(target, dtype=np.float64)
        if not (math.isfinite(target[0]) and math.isfinite(target[1]) and math.isfinite(target[2])):
            raise InputError(f"IK target {target.tolist()} is not finite")
        first = self.q is None
        q = np.clip(self.solver.robot.q_home, self.solver.lo, self.solver.hi) if first else self.q
        q, err, _ = self.solver.solve(q, self.solver.robot.lab_to_base(target),
                                      self.first_iters if first else self.iters)
        self.q = q
        return q, err, err <= self.solver.tol


def _damping(jj: np.ndarray, damp0: np.ndarray, margin2: float) -> np.ndarray:
    """λ²I for the system JJᵀ + λ²I: λ₀²I, plus (ε² − σ²)I where JJᵀ's smallest eigenvalue σ² is below ε² =
    ``margin2`` (:data:`SINGULAR_MARGIN`; σ² from LAPACK's dsyev, ascending)."""
    if margin2:
        sigma2 = dsyev(jj, compute_v=0)[0][0]
        if sigma2 < margin2:
            return damp0 + (margin2 - sigma2) * _EYE3
    return damp0


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x of a·x = b for the loop's damped 3x3 systems (never singular: JJᵀ + λ²I), by LAPACK's dgesv directly."""
    return dgesv(a, b)[2]


def _limited_step(model: pin.Model, q: np.ndarray, q_next: np.ndarray, dq: np.ndarray, J: np.ndarray,
                  e: np.ndarray, pull: np.ndarray, damp0: np.ndarray, margin2: float) -> np.ndarray:
    """The posture after a step from q that took some joint past a limit (to q_next), clipped to the limits.

    Joints pushing past a limit drop out of this step; the free ones take up the task, damped by their own Jacobian's
    smallest singular value (dropping columns can only lower it).
    """
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    blocked = ((q_next < lo) & (dq < 0)) | ((q_next > hi) & (dq > 0))
    if blocked.any():
        free = ~blocked
        Jf = J[:, free]
        pf = pull[free]
        dq = np.zeros_like(dq)
        jj = Jf @ Jf.T
        dq[free] = Jf.T @ _solve(jj + _damping(jj, damp0, margin2), e - Jf @ pf) + pf
        q_next = pin.integrate(model, q, dq)
    return np.clip(q_next, lo, hi)


def solve_trajectories(robot: Robot, trajectories: Iterable[np.ndarray], **options) -> list[IKResult]:
    """:func:`solve_trajectory` for each lab-frame path (T_i, 3) [m]; each starts from home (or ``q0``)."""
    return [solve_trajectory(robot, targets, **options) for targets in trajectories]


def write_joint_csv(result: IKResult, dt: float, path: str | Path, *, t0: float = 0.0) -> Path:
    """Write the joint trajectory as CSV: column ``t`` [s] then one column per joint [rad], atomically."""
    if not dt > 0:
        raise InputError(f"sampling time must be positive, got {dt}")
    path = Path(path)
    times = t0 + dt * np.arange(len(result.q))
    with atomic_write(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("t", *result.joint_names))
        for t, q in zip(times, result.q):
            writer.writerow((repr(float(t)), *(repr(float(v)) for v in q)))
    return path
