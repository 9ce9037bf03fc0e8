"""One tab's settings and the registry entry they run (:data:`kinencode.alter.registry.METHODS`).

The Mode list is every ``app_mode`` of the registry; within a mode, the scheme and the Corrector box pick the method.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable
from typing import Any

from kinencode.alter.registry import METHODS, SCHEMES, Method, Scheme, lookup
from kinencode.errors import InputError
from kinencode.trials import Trial

__all__ = ["SCHEMES", "Settings", "check_settings", "modes", "t0_limit"]


def modes() -> tuple[str, ...]:
    """The app's Mode list: the registry's ``app_mode`` values, in its order."""
    return tuple(dict.fromkeys(m.app_mode for m in METHODS.values() if m.app_mode))


def _of_mode(mode: str) -> list[Method]:
    return [m for m in METHODS.values() if m.app_mode == mode]


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything one tab chose: which trial, how it is altered, what follows it."""

    trial_id: str
    e_des: int = 1
    """1 encodes the information, 0 removes it."""
    mode: str = "online"
    """An entry of :func:`modes`."""
    c: float | None = None
    """Blend weight c ∈ [0, 1] of a method that takes one; None is the method's own (problem (8)'s for offline)."""
    t0: int = 10
    """T0 [samples] of the online scheme."""
    delta_t: int = 10
    """ΔT [samples] of the online scheme."""
    corrector: bool = False
    """The corrector of the scheme, where the mode offers one: eq. (16)'s DQN (paper) or the graded one (smooth)."""
    scheme: Scheme = "smooth"
    """The online scheme: "smooth" (no step at its switching instants, the default) or "paper" (Sec. III-C as
    published, kinks and all)."""
    robot: str = "panda"
    ghost: bool = False
    """Also solve the IK for the human path (a ghost arm)."""

    @property
    def entry(self) -> Method:
        """The registry entry these settings run (an InputError when the mode has none for them)."""
        of_mode = _of_mode(self.mode)
        if not of_mode:
            raise InputError(f"mode must be one of {modes()}, got {self.mode!r}")
        if len(of_mode) == 1:
            return of_mode[0]
        for m in of_mode:
            if m.scheme == self.scheme and (m.corrector is not None) == self.corrector:
                return m
        raise InputError(f"mode {self.mode} has no method for scheme {self.scheme!r}"
                         f"{' with' if self.corrector else ' without'} a corrector")

    @property
    def method(self) -> str:
        """The name of :attr:`entry`."""
        return self.entry.name

    @property
    def offers_scheme(self) -> bool:
        """The mode holds methods of more than one scheme (the Scheme control applies)."""
        return len({m.scheme for m in _of_mode(self.mode)}) > 1

    @property
    def offers_corrector(self) -> bool:
        """The mode holds a method with a corrector (the Corrector box applies)."""
        return any(m.corrector is not None for m in _of_mode(self.mode))

    @classmethod
    def for_method(cls, trial_id: str, method: str, **others: Any) -> Settings:
        """The settings that run ``method`` (a registry entry the app shows)."""
        m = lookup(method)
        if m.app_mode is None:
            shown = ", ".join(n for n, x in METHODS.items() if x.app_mode)
            raise InputError(f"the app shows {shown}; not {method!r}")
        return cls(trial_id, mode=m.app_mode, scheme=m.scheme or "smooth", corrector=m.corrector is not None,
                   **others)

    def alteration_key(self) -> tuple[Hashable, ...]:
        """The settings the alteration depends on (and only those, so unrelated changes hit the cache)."""
        m = self.entry
        key: tuple[Hashable, ...] = (self.trial_id, self.e_des, m.name)
        if m.takes_c:
            key += (None if self.c is None else round(float(self.c), 6),)
        if m.timing == "online":
            key += (int(self.t0), int(self.delta_t))
        return key


def t0_limit(trial: Trial) -> int:
    """The largest T0 [samples] the online scheme takes for a trial: the stream must reach T0 (its length)."""
    return max(1, trial.n_samples)


def check_settings(s: Settings, trial: Trial) -> None:
    """Refuse, with a message naming the setting and the trial, settings the trial cannot take."""
    if s.e_des not in (0, 1):
        raise InputError(f"e_des must be 0 or 1, got {s.e_des}")
    if s.scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {SCHEMES}, got {s.scheme!r}")
    m = s.entry
    if s.c is not None and not 0.0 <= s.c <= 1.0:
        raise InputError(f"c must be in [0, 1], got {s.c}")
    if s.t0 < 1 or s.delta_t < 1:
        raise InputError(f"T0 and ΔT must be at least 1 sample, got T0 = {s.t0}, ΔT = {s.delta_t}")
    if m.timing == "online" and s.t0 > t0_limit(trial):
        raise InputError(f"T0 = {s.t0} samples is past the end of trial {trial.id} ({trial.n_samples} samples); "
                         f"choose T0 ≤ {t0_limit(trial)}")
