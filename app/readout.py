"""The Readout folder's figures of one view, all read off library results."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from kinencode.alter.alteration import DELTA_POS, Alteration
from kinencode.model.decision import SUCCESS_THRESHOLD
from kinencode.model.plausibility import HumanRanges, check
from kinencode.robots.ik import IKResult
from kinencode.stimuli.rank import Row, usable

__all__ = ["Readout", "Verdict"]


@dataclasses.dataclass(frozen=True)
class Verdict:
    """Whether the movement on screen is usable (:func:`kinencode.stimuli.rank.usable` of its ranking row), what
    fails, and the evaluation's readings of its method where the bundle has them."""

    row: Row
    """The ranking's row of the alteration shown (:func:`kinencode.stimuli.rank.rows_of`)."""
    judged: dict[str, Any] | None = None
    """The evaluation's figures of the method (usable_rate, discriminability, n, split), or None."""

    @property
    def usable(self) -> bool:
        """Encodes, is plausible and ends within δ_pos: what the ranking sorts first."""
        return usable(self.row)

    def reasons(self) -> list[str]:
        """Each failing condition with its figure against its bound: the checks against the human range, then the
        encoding and the end point."""
        r = self.row
        out = [str(c) for c in r.checks if not c.passed]
        if not r.success:
            out.append(f"encodes: FAIL (score {r.score:.3f}; needs > {SUCCESS_THRESHOLD}, e_des = {r.e_des})")
        if r.final_distance > DELTA_POS:
            out.append(f"end point: FAIL ({1000 * r.final_distance:.1f} mm from the person's; needs ≤ "
                       f"{1000 * DELTA_POS:.0f} mm)")
        return out

    def markdown(self) -> str:
        """The verdict line (and, below it, the failing conditions and the evaluation's readings)."""
        r = self.row
        if self.usable:
            lines = [f"**Usable** · `{r.method}`: encodes (score {r.score:.2f}), ends {1000 * r.final_distance:.1f} "
                     f"mm from the person's end, passes all {len(r.checks)} checks against the human range"]
        else:
            lines = [f"**Not usable** · `{r.method}`: " + "; ".join(self.reasons())]
        if self.judged:
            j = self.judged
            lines.append(f"Evaluation of `{r.method}` ({j['split']} split, n = {j['n']}): usable in "
                         f"{j['usable_rate']:.3f} of trials; discriminability {j['discriminability']:.3f} "
                         "(0.5: the judge cannot tell it from recorded movements)")
        return "\n\n".join(lines)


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
            "- plausible: not judged" if self.plausible is None
            else f"- plausible: **{'yes' if self.plausible else 'no'}**"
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
