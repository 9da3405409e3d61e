"""Robot models: Chen's quadruped, Jung–Baek's pantograph hexapod (and URDF robots)."""

from .chen import ChenLeg, ChenQuadruped, chen_quadruped
from .jung_baek import JungBaekHexapod, PantographLeg, jung_baek_hexapod
from .urdf import UrdfRobot, from_urdf, load

__all__ = ["ChenLeg", "ChenQuadruped", "chen_quadruped", "JungBaekHexapod", "PantographLeg",
           "jung_baek_hexapod", "UrdfRobot", "from_urdf", "load"]
