"""What a robot must provide for the gaits: the :class:`Robot` protocol.

A gait (:func:`forcealloc.gaits.crawl`, :func:`~forcealloc.gaits.trot`,
:func:`~forcealloc.gaits.wave`) moves feet in the body frame and asks the robot for the
stance at each sample.  Any object with these members is a robot — the three families
shipped here satisfy it, and so does a user's own class (no base class to inherit)::

    class MyRobot:
        leg_names = ("LF", "RF", "LH", "RH")              # paper / URDF numbering
        nominal_feet = np.array([...])                    # (L, 3) body frame, at t = 0
        def stance(self, feet, mu, load, legs=None, **kw):   # (L, 3) feet, supporting legs
            return fa.Stance(contacts=[fa.Contact(feet[i], mu=mu, ...) for i in legs],
                             load=load, **kw)

* :class:`Robot` — ``leg_names``, ``nominal_feet`` and ``stance(feet, mu, load, legs, **kw)``
  (``kw``: ``time=``, and for the wave ``tangential=``, passed on to
  :class:`~forcealloc.Stance`).  Enough for crawl and trot; an optional
  ``default_load()`` (the robot's weight as a :class:`~forcealloc.Wrench`) lets those take
  ``load=None``.
* :class:`LegDynamicsRobot` — a Robot whose legs' dynamics load the body, for the wave gait:
  ``pitch`` (the hip spacing the stroke defaults to) and ``loads(feet, feet_v, feet_a,
  support, reaction=...)`` returning (one :class:`~forcealloc.Wrench` per sample, states).
* :class:`HasLegs` — an object that *becomes* a Robot through ``legged()`` (URDF robots:
  their ``stance`` takes a joint configuration; ``legged()`` adds inverse kinematics).

:func:`as_robot` turns what a gait was given into a Robot, or raises
:class:`~forcealloc.ProblemError` saying what is missing.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

from ..errors import ProblemError

__all__ = ["Robot", "LegDynamicsRobot", "HasLegs", "as_robot"]


@runtime_checkable
class Robot(Protocol):
    """Legs, their feet at t = 0 and the stance at given foot positions."""

    leg_names: Sequence[str]
    nominal_feet: np.ndarray

    def stance(self, feet: np.ndarray, mu: float, load: Any, legs: Sequence[int] | None = None,
               **kw: Any) -> Any:
        """The :class:`~forcealloc.Stance` with ``legs`` (indices, default all) supporting at
        ``feet`` ((L, 3) body frame), ground friction ``mu`` and load ``load``."""
        ...


@runtime_checkable
class LegDynamicsRobot(Robot, Protocol):
    """A robot whose legs' dynamics enter the body load (the wave gait)."""

    pitch: float

    def loads(self, feet: np.ndarray, feet_v: np.ndarray, feet_a: np.ndarray, support: np.ndarray,
              reaction: str = "momentum", weight: str = "total") -> tuple[list, dict]:
        """(one Wrench per sample, the leg states) for (T, L, 3) foot kinematics; ``reaction``
        and ``weight`` name how the legs act on the body (see the hexapod's ``loads``)."""
        ...


@runtime_checkable
class HasLegs(Protocol):
    """Something that becomes a :class:`Robot` through ``legged()``."""

    def legged(self) -> Robot:
        """The :class:`Robot` view of this object (e.g. with leg inverse kinematics)."""
        ...


_MEMBERS = ("leg_names", "nominal_feet", "stance")


def as_robot(robot: Any, *, dynamics: bool = False) -> Any:
    """``robot`` as a :class:`Robot` (through ``legged()`` when it has one); with
    ``dynamics=True`` a :class:`LegDynamicsRobot`.  Raises ProblemError naming what is missing."""
    if not isinstance(robot, Robot) and isinstance(robot, HasLegs):
        robot = robot.legged()
    needed = _MEMBERS + (("pitch", "loads") if dynamics else ())
    missing = [m for m in needed if not hasattr(robot, m)]
    if missing:
        kind = "a robot whose legs' dynamics load the body (LegDynamicsRobot)" if dynamics else "a Robot"
        raise ProblemError(
            f"{type(robot).__name__} is not {kind}: it lacks {', '.join(missing)} "
            "(see forcealloc.robots.base for what a gait needs)")
    return robot
