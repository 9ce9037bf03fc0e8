"""The Readout folder's figures of one view, all read off library results."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from kinencode.alter.alteration import Alteration
from kinencode.model.plausibility import HumanRanges, check
from kinencode.robots.ik import IKResult

__all__ = ["Readout"]


@dataclasses.dataclass(frozen=True)
class Readout:
    """The figures the Readout folder shows, all read off library results."""

    eps: float
    eps_original: float
    e_des: int
    success: bool
    final_distance_mm: float
    distance_to_human: float
    ik_residual_max_mm: float
    unreachable_frames: int
    n_frames: int
    mean_c: float
    failed_checks: tuple[str, ...] | None
    """The plausibility checks (against the study's human ranges) the altered movement fails; empty: plausible;
    None: not judged (no ranges given)."""

    @classmethod
    def of(cls, a: Alteration, ik: IKResult, ranges: HumanRanges | None) -> Readout:
        """The readout of an alteration and its joint trajectory, judged against the study's human ranges (None:
        plausibility not judged)."""
        return cls(eps=a.eps, eps_original=a.eps_original, e_des=a.e_des, success=a.success,
                   final_distance_mm=1000 * a.final_distance, distance_to_human=a.distance_to_human,
                   ik_residual_max_mm=1000 * float(np.max(ik.residual)), unreachable_frames=int(np.sum(~ik.reachable)),
                   n_frames=len(ik.residual), mean_c=a.mean_c,
                   failed_checks=None if ranges is None else tuple(c.name for c in check(a, ranges) if not c.passed))

    @property
    def plausible(self) -> bool | None:
        """Every plausibility check passes (None: not judged)."""
        return None if self.failed_checks is None else not self.failed_checks

    def markdown(self) -> str:
        """The readout as the page shows it (the browser tests parse these lines)."""
        return "\n".join([
            f"- ε̂ altered: **{self.eps:.3f}**",
            f"- ε̂ original: {self.eps_original:.3f}",
            f"- success (e_des = {self.e_des}): **{'yes' if self.success else 'no'}**",
            f"- final distance: {self.final_distance_mm:.1f} mm",
            "- plausible: not judged" if self.plausible is None else f"- plausible: **{'yes' if self.plausible else 'no'}**"
            + ("" if self.plausible else f" (fails {', '.join(self.failed_checks)})"),
            f"- dist(v_h, v_a): {self.distance_to_human:.4f}",
            f"- mean c: {self.mean_c:.3f}",
            f"- IK residual (max): {self.ik_residual_max_mm:.2f} mm",
            f"- unreachable frames: {self.unreachable_frames} / {self.n_frames}",
        ])

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures."""
        d = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in dataclasses.asdict(self).items()}
        return d | {"failed_checks": None if self.failed_checks is None else list(self.failed_checks),
                    "plausible": self.plausible}
