"""Real robots from URDF through Pinocchio: contacts, torque maps and limits.

``fa.robots.from_urdf(path, feet=[frame names])`` builds a floating-base Pinocchio model and
returns a :class:`UrdfRobot`.  ``robot.stance(q, mu=...)`` places the base at the identity
pose (body frame = base frame) and gives, per foot in contact,

* position: the foot frame's origin relative to the robot's centre of mass (docs/conventions.md: the
  body-frame origin is the CoM), in the base frame;
* torque map: T_i = J_iᵀ (k × 3), J_i the foot's translational Jacobian (LOCAL_WORLD_ALIGNED)
  restricted to the joints of its own leg (the joints supporting the foot frame, base joint
  excluded), so τ_i = T_i f_i are the joint torques that balance the ground reaction f_i
  (up to the sign convention of the joint torques; the limits are symmetric);
* tau_max: the URDF's effort limits of those joints.  Effort limits ≥ 1000 are flagged as
  placeholders in ``robot.notes`` (Solo12's URDF has 1000 N·m on every joint).

``load=None`` means the robot's own weight, F = (0, 0, −m g) at the CoM.  ``robot.legged()``
adapts the robot to the gait generators (inverse kinematics of each leg by damped least
squares from the reference configuration), so ``fa.gaits.crawl`` / ``fa.gaits.trot`` work on
it.  ``fa.robots.load("go1" | "solo12" | "anymal")`` finds the URDFs (and SRDF reference
configurations) that the ``example-robot-data`` package ships as data (also ``"anymal"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ProblemError
from ..stance import Contact, Stance, Wrench

__all__ = ["UrdfRobot", "from_urdf", "load", "KNOWN_ROBOTS", "example_robot_data_dir"]

G = 9.81
PLACEHOLDER_EFFORT = 1000.0

KNOWN_ROBOTS = {
    "go1": ("go1_description/urdf/go1.urdf", "go1_description/srdf/go1.srdf",
            ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]),
    "solo12": ("solo_description/robots/solo12.urdf", "solo_description/srdf/solo.srdf",
               ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]),
    "anymal": ("anymal_c_simple_description/urdf/anymal.urdf",
               "anymal_c_simple_description/srdf/anymal.srdf",
               ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]),
}


def _pin():
    try:
        import pinocchio as pin
    except ImportError as exc:  # pragma: no cover - pin is a dependency
        raise ProblemError("URDF robots need Pinocchio: pip install pin") from exc
    return pin


class UrdfRobot:
    """A floating-base robot model with named feet (see the module docstring)."""

    def __init__(self, model, feet: Sequence[str], *, name: str = "", source: str = ""):
        pin = _pin()
        self.pin = pin
        self.model = model
        self.data = model.createData()
        self.name = name or model.name
        self.source = source
        frames = [model.frames[i].name for i in range(model.nframes)]
        missing = [f for f in feet if not model.existFrame(f)]
        if missing:
            raise ProblemError(
                f"{self.name}: no frame named {', '.join(map(repr, missing))}; frames that exist: "
                f"{', '.join(frames)}")
        if len(set(feet)) != len(feet):
            raise ProblemError(f"{self.name}: feet must be distinct frame names, got {list(feet)}")
        self.feet = list(feet)
        self.leg_names = tuple(self.feet)
        self.frame_ids = [model.getFrameId(f) for f in self.feet]
        self.leg_joints: list[list[int]] = []     # joint ids of each foot's leg
        self.leg_v: list[np.ndarray] = []         # their velocity indices
        for fid in self.frame_ids:
            parent = model.frames[fid].parentJoint
            joints = [j for j in model.supports[parent] if j != 0 and model.joints[j].nv and
                      model.joints[j].shortname() not in ("JointModelFreeFlyer",)]
            if not joints:
                raise ProblemError(f"{self.name}: foot frame {model.frames[fid].name!r} is not on a leg")
            self.leg_joints.append(joints)
            self.leg_v.append(np.concatenate([np.arange(model.joints[j].idx_v,
                                                        model.joints[j].idx_v + model.joints[j].nv)
                                              for j in joints]))
        self.mass = float(sum(model.inertias[i].mass for i in range(model.njoints)))
        eff = np.asarray(model.effortLimit, dtype=float)
        self.notes: list[str] = []
        legs_eff = np.concatenate([eff[v] for v in self.leg_v])
        if np.any(legs_eff >= PLACEHOLDER_EFFORT):
            self.notes.append(
                f"{self.name}: URDF effort limits >= {PLACEHOLDER_EFFORT:g} N·m on leg joints are "
                "placeholders, not the motors' limits: torque limits will not bind; pass "
                "tau_max=... to stance() for real limits")
        self.q0 = self.reference_configuration()

    def __repr__(self) -> str:
        return f"UrdfRobot({self.name!r}, mass={self.mass:.3f} kg, feet={self.feet})"

    def __getstate__(self):
        # the pinocchio module and the model's work data are not pickled: the Model is
        # (Pinocchio serialises it), and the rest is rebuilt
        return {k: v for k, v in self.__dict__.items() if k not in ("pin", "data")}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.pin = _pin()
        self.data = self.model.createData()

    # --- configuration ------------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Size of the configuration vector (7 for the floating base + the joints)."""
        return self.model.nq

    def reference_configuration(self, name: str = "standing") -> np.ndarray:
        """SRDF reference configuration ``name`` if loaded, else Pinocchio's neutral one."""
        refs = self.model.referenceConfigurations
        q = np.array(refs[name]) if name in refs else np.array(self.pin.neutral(self.model))
        return self._base_identity(q)

    def _base_identity(self, q) -> np.ndarray:
        q = np.array(q, dtype=float).copy()
        q[:7] = [0, 0, 0, 0, 0, 0, 1]
        return q

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ProblemError(
                f"{self.name}: configuration q must have {self.model.nq} entries (7 for the floating "
                f"base + {self.model.nq - 7} joints), got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ProblemError(f"{self.name}: configuration q must be finite")
        return self._base_identity(q)

    def _update(self, q):
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.computeJointJacobians(self.model, self.data, q)
        return pin.centerOfMass(self.model, self.data, q)

    def feet_positions(self, q) -> np.ndarray:
        """(L, 3) foot positions relative to the CoM, base frame (base at identity)."""
        q = self._check_q(q)
        com = self._update(q)
        return np.array([self.data.oMf[f].translation - com for f in self.frame_ids])

    def torque_maps(self, q) -> list[np.ndarray]:
        """T_i = J_iᵀ (k × 3) per foot at configuration q."""
        q = self._check_q(q)
        self._update(q)
        out = []
        for fid, v in zip(self.frame_ids, self.leg_v):
            J = self.pin.getFrameJacobian(self.model, self.data, fid, self.pin.LOCAL_WORLD_ALIGNED)[:3]
            out.append(np.array(J[:, v]).T)
        return out

    def effort_limits(self, leg: int) -> np.ndarray:
        """(k,) URDF effort limits of ``leg``'s joints [N·m or N]."""
        return np.asarray(self.model.effortLimit, dtype=float)[self.leg_v[leg]]

    def stance(self, q, *, mu: float, load: Wrench | None = None, feet: Sequence[str] | None = None,
               tau_max=None, **kw) -> Stance:
        """The stance at configuration q (base at identity) with ``feet`` in contact (default all)."""
        P = self.feet_positions(q)
        T = self.torque_maps(q)
        names = self.feet if feet is None else list(feet)
        unknown = [f for f in names if f not in self.feet]
        if unknown:
            raise ProblemError(f"{self.name}: {unknown} are not feet of this robot; feet: {self.feet}")
        load = self.default_load() if load is None else load
        contacts = []
        for f in names:
            i = self.feet.index(f)
            lim = self.effort_limits(i) if tau_max is None else tau_max
            contacts.append(Contact(P[i], mu=mu, torque_map=T[i], tau_max=lim, name=f))
        return Stance(contacts=contacts, load=load, **kw)

    # --- inverse kinematics & gaits -----------------------------------------------------------
    def ik(self, targets: np.ndarray, q_init=None, *, tol: float = 1e-10, max_iter: int = 100) -> np.ndarray:
        """q placing every foot at ``targets`` (L, 3) relative to the CoM (damped least squares)."""
        q = self._check_q(self.q0 if q_init is None else q_init).copy()
        targets = np.asarray(targets, dtype=float)
        pin = self.pin
        for _ in range(max_iter):
            com = self._update(q)
            err_max = 0.0
            dv = np.zeros(self.model.nv)
            Jcom = pin.jacobianCenterOfMass(self.model, self.data, q)
            for i, (fid, v) in enumerate(zip(self.frame_ids, self.leg_v)):
                e = targets[i] - (self.data.oMf[fid].translation - com)
                err_max = max(err_max, float(np.max(np.abs(e))))
                J = (np.array(pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)[:3])
                     - Jcom)[:, v]
                dv[v] = J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(3), e)
            if err_max < tol:
                return q
            q = np.array(pin.integrate(self.model, q, dv))
            q[:7] = [0, 0, 0, 0, 0, 0, 1]
        raise ProblemError(f"{self.name}: inverse kinematics did not reach the foot targets "
                           f"(error {err_max:.2e} m): they may be out of reach")

    def default_load(self) -> Wrench:
        """The robot's weight, F = (0, 0, −m g) at the CoM (``stance``'s load for None)."""
        return Wrench(force=(0.0, 0.0, -self.mass * G))

    def legged(self, q0=None) -> "_UrdfLegged":
        """Adapter for :mod:`forcealloc.gaits` (nominal feet from q0, stances by IK)."""
        return _UrdfLegged(self, self.q0 if q0 is None else self._check_q(q0))


class _UrdfLegged:
    def __init__(self, robot: UrdfRobot, q0):
        self.robot = robot
        self.q0 = q0
        self.leg_names = robot.leg_names
        self.nominal_feet = robot.feet_positions(q0)
        self._last = q0

    def default_load(self) -> Wrench:
        """The robot's weight (:meth:`UrdfRobot.default_load`)."""
        return self.robot.default_load()

    def stance(self, feet, mu, load, legs=None, **kw) -> Stance:
        q = self.robot.ik(feet, self._last)
        self._last = q
        names = [self.robot.feet[i] for i in (range(len(self.leg_names)) if legs is None else legs)]
        return self.robot.stance(q, mu=mu, load=load, feet=names, **kw)


def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of the installed ``example-robot-data`` package (data only)."""
    from importlib.metadata import PackageNotFoundError, files

    try:
        for f in files("example-robot-data") or []:
            s = str(f)
            if s.endswith("go1_description/urdf/go1.urdf"):
                return Path(f.locate()).parents[2]
    except PackageNotFoundError:
        pass
    raise ProblemError("example-robot-data is not installed (pip install example-robot-data); "
                       "or pass the URDF path to fa.robots.from_urdf")


def from_urdf(urdf_path: str | Path, feet: Sequence[str], *, srdf: str | Path | None = None,
              name: str | None = None) -> UrdfRobot:
    """A :class:`UrdfRobot` with a floating base from ``urdf_path``; ``feet`` are frame names."""
    pin = _pin()
    path = Path(urdf_path)
    if not path.exists():
        raise ProblemError(f"URDF file {path} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except Exception as exc:  # pinocchio raises ValueError / RuntimeError on bad files
        raise ProblemError(f"Pinocchio could not read {path}: {exc}") from exc
    if srdf is not None:
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except Exception as exc:
            raise ProblemError(f"Pinocchio could not read the SRDF {srdf}: {exc}") from exc
    return UrdfRobot(model, feet, name=name or path.stem, source=str(path))


def load(name: str) -> UrdfRobot:
    """``"go1"``, ``"solo12"`` or ``"anymal"`` (ANYmal C) from example-robot-data, with the
    SRDF standing configuration.

    Examples
    --------
    >>> import forcealloc as fa
    >>> go1 = fa.robots.load("go1")
    >>> go1.leg_names, round(go1.mass, 2)        # the feet frames, the URDF's total mass [kg]
    (('FL_foot', 'FR_foot', 'RL_foot', 'RR_foot'), 13.1)
    """
    if name not in KNOWN_ROBOTS:
        raise ProblemError(f"unknown robot {name!r}; known: {', '.join(KNOWN_ROBOTS)} (or use from_urdf)")
    urdf, srdf, feet = KNOWN_ROBOTS[name]
    root = example_robot_data_dir()
    return from_urdf(root / urdf, feet, srdf=root / srdf, name=name)
