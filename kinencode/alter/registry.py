"""The alteration methods by name: one :class:`Method` record each in :data:`METHODS`, and the lookups on it.

:func:`alter` runs a method on one trial, :func:`available_methods` lists those a bundle can run,
:func:`corrector_for` gives a method's trained corrector, :func:`online_alterer` a fresh streaming alterer of an
online method (what ``run_online`` replays a recorded trial through and ``kinencode live run`` feeds sample by
sample). The CLI's choices and ``--c`` rule, ``live run``'s ``--method`` choices, the app's Mode list and evaluate's
method list are read from :data:`METHODS`; adding a method is one function (or alterer class) and one entry here.

Reading the registry imports nothing heavy (a method's function is named by its import path and loaded on first
use), so that the command line can build its choices without torch.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

from kinencode.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from kinencode.alter.alteration import Alteration
    from kinencode.alter.online import OnlineAlterer, OnlineConfig
    from kinencode.model.bundle import Bundle
    from kinencode.trials import Trial

__all__ = ["METHODS", "SCHEMES", "Method", "alter", "available_methods", "baselines", "corrector_for", "lookup",
           "online_alterer", "online_methods"]

Scheme = Literal["paper", "smooth"]
SCHEMES: tuple[Scheme, ...] = ("paper", "smooth")
"""The online schemes: Sec. III-C as published, and :mod:`kinencode.alter.smooth` (no step at a switch)."""


@dataclasses.dataclass(frozen=True)
class Method:
    """One alteration method.

    ``run`` is called as ``run(bundle, trial, method=name, scheme=scheme, e_des=…, online=OnlineConfig | None,
    c=float | None, corrector=policy | None, alterer=class | None)`` (``alterer``: an online method's streaming alterer
    class, :attr:`alterer_class`) and returns an :class:`~kinencode.alter.alteration.Alteration`.
    """

    name: str
    timing: Literal["offline", "online"]
    """offline: the whole recorded movement is known; online: a causal stream (Sec. III-C)."""
    run: str | Callable[..., Alteration]
    """The function that runs it, or its import path ``"module:function"`` (loaded on first use)."""
    scheme: Scheme | None = None
    """The online scheme it streams with (None for the offline methods)."""
    corrector: Scheme | None = None
    """The corrector pool it needs, ``bundle.correctors[corrector][e_des]`` (None: none)."""
    takes_c: bool = False
    """Whether a fixed blend weight c may be given instead of the one the method chooses."""
    app_mode: str | None = None
    """The app's Mode entry that shows it (the scheme and the Corrector box pick among a mode's methods); None: the
    app does not offer it."""
    summary: str = ""
    """One line for the help texts."""
    trivial: bool = False
    """A trivial baseline: reported beside the methods, never offered as one (:func:`available_methods`)."""
    alterer: str | type[OnlineAlterer] | None = None
    """Online methods: the streaming alterer class (:class:`~kinencode.alter.online.OnlineAlterer`'s constructor,
    ``push``/``finish``), or its import path ``"module:Class"``; :func:`online_alterer` builds it."""

    def __post_init__(self) -> None:
        if (self.timing == "online") != (self.alterer is not None):
            raise ValueError(f"method {self.name}: an online method names its streaming alterer, an offline one none")

    @property
    def runner(self) -> Callable[..., Alteration]:
        """The function that runs the method (imported on first use)."""
        return _load(self.run)

    @property
    def alterer_class(self) -> type[OnlineAlterer]:
        """The streaming alterer class of an online method (imported on first use)."""
        if self.alterer is None:
            raise InputError(f"{self.name} is an offline method; a stream runs one of {', '.join(online_methods())}")
        return _load(self.alterer)


def _load(target: str | Any) -> Any:
    """``target`` itself, or the object its import path ``"module:name"`` names."""
    if not isinstance(target, str):
        return target
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


_RUN_ONLINE = "kinencode.alter.methods:run_online"
_PAPER = "kinencode.alter.online:OnlineAlterer"
_SMOOTH = "kinencode.alter.smooth:SmoothAlterer"

METHODS: dict[str, Method] = {m.name: m for m in (
    Method("offline_exact", "offline", "kinencode.alter.methods:run_offline_exact", takes_c=True, app_mode="offline",
           summary="problem (8) solved for the trial itself"),
    Method("offline_table", "offline", "kinencode.alter.methods:run_offline_table", takes_c=True,
           summary="ŵ of eq. (11), c read from the w̃ table"),
    Method("offline_retimed", "offline", "kinencode.alter.methods:run_offline_retimed", app_mode="retimed",
           summary="problem (8) over the nearest references, retimed to end where the person ends"),
    Method("online", "online", _RUN_ONLINE, scheme="paper", app_mode="online", alterer=_PAPER,
           summary="the stream of Sec. III-C"),
    Method("online_corrector", "online", _RUN_ONLINE, scheme="paper", corrector="paper", app_mode="online",
           alterer=_PAPER, summary="the stream with eq. (16)'s DQN corrector (Sec. IV)"),
    Method("online_smooth", "online", _RUN_ONLINE, scheme="smooth", app_mode="online", alterer=_SMOOTH,
           summary="the smooth scheme: the same decisions, c ramped"),
    Method("online_smooth_corrector", "online", _RUN_ONLINE, scheme="smooth", corrector="smooth", app_mode="online",
           alterer=_SMOOTH, summary="the smooth scheme with its graded corrector"),
    Method("person_shift", "offline", "kinencode.alter.methods:run_person_shift", app_mode="person shift",
           summary="the person's own movement plus g times the population's person-relative encoding difference, "
                   "its duration and timing moved by two more knobs as the search needs (endpoint kept)"),
    Method("reference_retimed", "offline", "kinencode.alter.methods:run_reference_retimed", trivial=True,
           summary="the trivial baseline: offline_retimed with c = 0 (another person's movement, retimed)"),
)}
"""Every method by name, in the order the reports list them."""


def lookup(name: str) -> Method:
    """The registry entry of ``name``; an unknown name is an InputError listing the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise InputError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None


def corrector_for(bundle: Bundle, name: str, e_des: int) -> Any:
    """The bundle's corrector for a method and e_des; None for a method without one.

    A corrector is trained for one e_des: asking for another is an InputError, never the other one's policy.
    """
    pool = lookup(name).corrector
    if pool is None:
        return None
    trained = bundle.correctors.get(pool, {})
    if e_des not in trained:
        have = ", ".join(f"e_des={e}" for e in sorted(trained)) or "none"
        raise InputError(f"method {name} needs a corrector trained for e_des={e_des}; this bundle has {have} "
                         f"(retrain with `kinencode train`)")
    return trained[e_des]


def available_methods(bundle: Bundle, e_des: int = 1, *, trivial: bool = False) -> tuple[str, ...]:
    """The methods this bundle can run for e_des (those needing a corrector only if it has one for e_des); the
    trivial baselines only with ``trivial``."""
    return tuple(name for name, m in METHODS.items()
                 if (m.corrector is None or e_des in bundle.correctors.get(m.corrector, {}))
                 and (trivial or not m.trivial))


def baselines() -> tuple[str, ...]:
    """The trivial baselines' names."""
    return tuple(name for name, m in METHODS.items() if m.trivial)


def alter(bundle: Bundle, trial: Trial, method: str = "online", *, e_des: int = 1,
          online: OnlineConfig | None = None, c: float | None = None) -> Alteration:
    """Alter one trial with a method of :data:`METHODS`; ``c`` forces the blend weight of a method that takes one.

    ``online`` sets T0 and ΔT of the online methods (None: :class:`~kinencode.alter.online.OnlineConfig`'s defaults).
    """
    m = lookup(method)
    if c is not None and not m.takes_c:
        takes = ", ".join(n for n, x in METHODS.items() if x.takes_c)
        raise InputError(f"{method} chooses c itself; a fixed c applies to {takes}")
    return m.runner(bundle, trial, method=method, scheme=m.scheme, e_des=e_des, online=online, c=c,
                    corrector=corrector_for(bundle, method, e_des),
                    alterer=None if m.alterer is None else m.alterer_class)


def online_methods() -> tuple[str, ...]:
    """The names of the online methods (those with a streaming alterer), in the registry's order."""
    return tuple(name for name, m in METHODS.items() if m.alterer is not None)


def online_alterer(bundle: Bundle, method: str, e_des: int = 1, *, config: OnlineConfig | None = None,
                   p_start: np.ndarray | None = None) -> OnlineAlterer:
    """A fresh streaming alterer of an online method for one movement starting at ``p_start`` [m], with the method's
    corrector for e_des (:func:`corrector_for`); ``config`` sets T0 and ΔT (None: OnlineConfig's defaults)."""
    from kinencode.alter.online import OnlineConfig

    kind = lookup(method).alterer_class
    return bundle.alterer(e_des, kind=kind, config=config or OnlineConfig(),
                          corrector=corrector_for(bundle, method, e_des), p_start=p_start)
