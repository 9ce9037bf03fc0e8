"""Position-only inverse kinematics: a lab-frame wrist path -> a joint trajectory with per-frame residuals.

Damped least squares on Pinocchio's frame Jacobian (translation rows, LOCAL_WORLD_ALIGNED), with a null-space pull
toward the home posture, clipped to the joint limits, each frame warm-started from the previous one. A target out of
reach is never an error: its frame is flagged (``reachable`` false) and the posture stays finite and within limits.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv

from kinencode.io.atomic import atomic_write
from kinencode.robots import Robot
from kinencode.errors import InputError

__all__ = ["IKResult", "solve_trajectories", "solve_trajectory", "write_joint_csv"]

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
    q0: np.ndarray | None = None,
) -> IKResult:
    """Joint trajectory whose end effector follows lab-frame targets (T, 3) [m].

    Args:
        robot: A loaded robot (:func:`kinencode.robots.load_robot`).
        targets: Wrist positions in the lab frame (T, 3) [m].
        tol: Residual [m] at which a frame stops iterating and counts as reached.
        iters: Maximum iterations per frame after the first.
        first_iters: Maximum iterations of the first frame (it starts from ``q0``, possibly far away).
        damping: λ [m] of the damped least squares (JJᵀ + λ²I).
        posture_gain: Fraction of the distance to the home posture pulled back per iteration, in the null space.
        max_error: The task error is clipped to this norm [m] per iteration, which bounds the step far from reach.
        q0: Starting posture (nq,) [rad]; default the robot's home.
    """
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise InputError(f"targets must be (T, 3), got {targets.shape}")
    if not np.all(np.isfinite(targets)):
        raise InputError(f"targets are not finite at frame {int(np.flatnonzero(~np.isfinite(targets).all(1))[0])}")
    # A data buffer of its own, so that sessions in separate threads can solve at the same time.
    model, data, fid = robot.model, robot.model.createData(), robot.ee_frame_id
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    q_home = robot.q_home
    q = np.clip(robot.q_home if q0 is None else np.asarray(q0, dtype=np.float64), lo, hi)
    base_targets = robot.lab_to_base(targets)
    n_frames, nq = len(targets), model.nq

    out_q = np.empty((n_frames, nq))
    residual = np.empty(n_frames)
    spent = np.zeros(n_frames, dtype=np.int64)
    damp = damping**2 * np.eye(3)
    world = pin.LOCAL_WORLD_ALIGNED
    # Pinocchio's C++ calls do the kinematics; per iteration Python only forms one 3x3 system. Each call below is
    # the cheapest of its kind (LAPACK's dgesv without np.linalg.solve's checks, ‖e‖ as √(e·e), the limits as
    # max/min), since the per-call overhead is most of an iteration's time: the app waits for this loop.
    jacobian, integrate, lower, upper = pin.computeFrameJacobian, pin.integrate, np.maximum, np.minimum
    for t in range(n_frames):
        target = base_targets[t]
        budget = first_iters if t == 0 else iters
        for k in range(budget + 1):
            J = jacobian(model, data, q, fid, world)[:3]
            e = target - data.oMf[fid].translation
            err = math.sqrt(e @ e)
            if err < tol or k == budget:
                break
            if err > max_error:
                e *= max_error / err
            pull = posture_gain * (q_home - q)
            dq = J.T @ _solve(J @ J.T + damp, e - J @ pull) + pull
            q_next = integrate(model, q, dq)
            clipped = upper(lower(q_next, lo), hi)
            q = clipped if (clipped == q_next).all() else _limited_step(model, q, q_next, dq, J, e, pull, damp)
        out_q[t] = q
        residual[t] = err
        spent[t] = k
    limit_hits = ((out_q <= lo + _LIMIT_MARGIN) | (out_q >= hi - _LIMIT_MARGIN)).sum(axis=1)
    step = float(np.abs(np.diff(out_q, axis=0)).max()) if n_frames > 1 else 0.0
    return IKResult(q=out_q, residual=residual, reachable=residual <= tol, limit_hits=limit_hits,
                    max_joint_step=step, joint_names=robot.joint_names, tol=tol, iterations=spent)


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x of a·x = b for the loop's damped 3x3 systems (never singular: JJᵀ + λ²I), by LAPACK's dgesv directly."""
    return dgesv(a, b)[2]


def _limited_step(model: pin.Model, q: np.ndarray, q_next: np.ndarray, dq: np.ndarray, J: np.ndarray,
                  e: np.ndarray, pull: np.ndarray, damp: np.ndarray) -> np.ndarray:
    """The posture after a step from q that took some joint past a limit (to q_next), clipped to the limits.

    Joints pushing past a limit drop out of this step; the free ones take up the task.
    """
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    blocked = ((q_next < lo) & (dq < 0)) | ((q_next > hi) & (dq > 0))
    if blocked.any():
        free = ~blocked
        Jf = J[:, free]
        pf = pull[free]
        dq = np.zeros_like(dq)
        dq[free] = Jf.T @ _solve(Jf @ Jf.T + damp, e - Jf @ pf) + pf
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
