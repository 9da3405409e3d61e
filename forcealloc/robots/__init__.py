"""Robot models: Chen's quadruped, Jung–Baek's pantograph hexapod, URDF robots — and the
:class:`Robot` protocol a gait needs (:mod:`.base`)."""

from .base import HasLegs, LegDynamicsRobot, Robot, as_robot
from .chen import ChenLeg, ChenQuadruped, chen_quadruped
from .jung_baek import JungBaekHexapod, PantographLeg, jung_baek_hexapod
from .urdf import UrdfRobot, from_urdf, load

__all__ = ["Robot", "LegDynamicsRobot", "HasLegs", "as_robot", "ChenLeg", "ChenQuadruped", "chen_quadruped", "JungBaekHexapod", "PantographLeg",
           "jung_baek_hexapod", "UrdfRobot", "from_urdf", "load"]
