"""Periodic gaits as sequences of timed stances: crawl (Chen) and wave (Jung & Baek).

A gait is built in two steps, kinematics then loads:

1. a *schedule* — which legs support at every instant (lift-off / touch-down events), and
   every foot's position, velocity and acceleration in the body frame while the body moves
   at constant speed along ``direction``: a supporting foot is fixed in the world
   (p_body(t) = p_touchdown − v (t − t_touchdown)), a transfer foot follows
   :func:`forcealloc.trajectory.swing` in the world frame (5th-order polynomials, zero
   vertical velocity at touch-down) from its lift-off point to its next foothold;
2. the robot turns the schedule into :class:`~forcealloc.Stance` objects: contacts of the
   supporting feet (with torque maps), and the load (constant, or from the legs' dynamics).
   What a robot must provide is the :class:`~forcealloc.robots.Robot` protocol
   (:mod:`forcealloc.robots.base`).

Samples are t_k = k T / N, k = 0 … N−1 (no duplicate end point).  Transfer intervals are
half-open, [lift-off, touch-down): at a lift-off instant the leg is already in transfer, at a
touch-down instant it supports (carrying, under Chen's δ blend, zero force).

``body="planned"`` (crawl, trot) replaces the constant-velocity body by a centre-of-mass plan
(:mod:`forcealloc.centroidal`): the body sways so that the CoM (crawl) and the zero-moment
point keep a stability ``margin`` inside the support polygon, the load gains the inertial
force −m c̈, and the feet are placed relative to the planned CoM.  The samples are then the
N uniform instants *and* every lift-off and touch-down instant, so no contact event falls
between samples.  Chen's and Jung & Baek's gaits keep the constant-velocity body their papers
fix (``body="constant"``, the default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .errors import ProblemError
from .linalg import driving_min_norm, horizontal_min_norm
from .robots.base import as_robot
from .stance import Stance, Wrench, _Frozen, freeze_arrays
from .trajectory import swing

__all__ = ["GaitCycle", "Event", "crawl", "trot", "wave", "schedule", "cycle_stances"]


@dataclass(frozen=True)
class Event:
    """A lift-off or touch-down of one leg."""

    time: float
    leg: int
    kind: str  # "lift-off" | "touch-down"


@dataclass(frozen=True, eq=False)
class GaitCycle:
    """One gait cycle as timed stances.

    Attributes
    ----------
    times:
        (T,) sample times [s].
    period:
        Cycle time [s].
    legs:
        Leg names (paper numbering).
    support:
        (T, L) bool: leg supports at the sample.
    feet, feet_velocity, feet_acceleration:
        (T, L, 3) body-frame foot kinematics.
    stances:
        (T,) stances; the contacts of sample k are the supporting legs in leg order.
    events:
        Lift-off and touch-down events within [0, period).
    duty_factor:
        The requested duty factor β.
    blend:
        Continuity scheme the gait is meant for ("delta" for Chen's δ(t) blend, or None).
    stance_at:
        ``stance_at(t, support_mask)`` builds the stance at any time (used by the δ blend to
        solve the three-leg stance at the next lift-off).
    extras:
        Robot-specific data (leg states, actuator forces, ...).
    """

    times: np.ndarray
    period: float
    legs: tuple[str, ...]
    support: np.ndarray
    feet: np.ndarray
    feet_velocity: np.ndarray
    feet_acceleration: np.ndarray
    stances: tuple[Stance, ...]
    events: tuple[Event, ...]
    duty_factor: float
    blend: str | None = None
    stance_at: Callable[[float, np.ndarray], Stance] | None = field(default=None, repr=False)
    extras: dict[str, Any] = field(default_factory=dict, repr=False)
    name: str = ""
    #: How the generator would make this cycle with other samples (:meth:`refined`).
    remake: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)        # times, support, feet, … and extras' arrays

    def __repr__(self) -> str:
        feet = sorted({int(n) for n in self.support.sum(axis=1)})
        span = f"{feet[0]}–{feet[-1]}" if len(feet) > 1 else f"{feet[0]}"
        return (f"GaitCycle({self.name!r}: {len(self.times)} samples over T = {self.period:.4g} s, "
                f"legs {', '.join(self.legs)}, {span} feet down, duty factor "
                f"{self.duty_factor:.3g}, blend {self.blend!r})")

    def _repr_html_(self) -> str:
        from ._display import html_table

        feet = np.bincount(self.support.sum(axis=1))
        return html_table(f"GaitCycle {self.name}", [
            ("samples", len(self.times)), ("period", f"{self.period:.4g} s"),
            ("legs", ", ".join(self.legs)), ("duty factor", f"{self.duty_factor:.3g}"),
            ("feet down", ", ".join(f"{n}: {c} samples" for n, c in enumerate(feet) if c)),
            ("blend", self.blend), ("events", len(self.events))])
    def __len__(self) -> int:
        return len(self.stances)

    def __iter__(self):
        return iter(self.stances)

    def __getitem__(self, k):
        return self.stances[k]

    def with_mu(self, mu: float) -> "GaitCycle":
        """The same cycle on ground of friction ``mu`` (every contact, every sample)."""
        import dataclasses

        at = self.stance_at
        return dataclasses.replace(
            self, stances=tuple(s.with_mu(mu) for s in self.stances),
            stance_at=None if at is None else _WithMu(at, float(mu)),
            remake=None if self.remake is None else dataclasses.replace(self.remake,
                                                                         mu=float(mu)))

    def refined(self, factor: int = 2) -> "GaitCycle":
        """The same gait with ``factor`` × the uniform samples, made again by its generator
        (so a metric can be checked for convergence as the sampling is refined); a
        :class:`~forcealloc.ProblemError` for a cycle no generator made."""
        if self.remake is None:
            raise ProblemError(f"{self.name or 'this cycle'} was not made by a gait generator "
                               "(fa.gaits.crawl / trot / wave): it cannot be resampled")
        if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
            raise ProblemError(f"refined: factor must be an integer >= 1, got {factor!r}")
        return self.remake(int(factor) * self.remake.samples)

    def __getstate__(self):
        # caches of solve_cycle (keyed by object ids, which a copy does not keep) stay behind
        return {k: v for k, v in self.__dict__.items() if k not in ("_blend_cache", "_group_cache")}

    def __setstate__(self, state):
        self.__dict__.update(state)
        freeze_arrays(self)

    def contact_legs(self, k: int) -> list[int]:
        """Leg indices of the contacts of sample k."""
        return [int(i) for i in np.flatnonzero(self.support[k])]

    def measured_duty_factors(self) -> np.ndarray:
        """(L,) support time / period, from the events (exact)."""
        L = len(self.legs)
        swing_time = np.zeros(L)
        for leg in range(L):
            lifts = sorted(e.time for e in self.events if e.leg == leg and e.kind == "lift-off")
            downs = sorted(e.time for e in self.events if e.leg == leg and e.kind == "touch-down")
            for t0 in lifts:
                later = [t for t in downs if t > t0] or [d + self.period for d in downs]
                swing_time[leg] += min(later) - t0
        return 1.0 - swing_time / self.period

    def switch_samples(self) -> list[tuple[int, int, str]]:
        """(sample, leg, kind) for every sample at which a leg starts supporting or swinging."""
        out = []
        T = len(self.times)
        for k in range(T):
            prev = self.support[k - 1] if k > 0 else self.support[-1]
            for leg in np.flatnonzero(self.support[k] != prev):
                out.append((k, int(leg), "touch-down" if self.support[k, leg] else "lift-off"))
        return out


# --- picklable callables (GaitCycle.stance_at, constant loads): no local closures, so a
# cycle can be sent to a Dask worker or another process ---------------------------------------
@dataclass(frozen=True)
class ConstantLoad:
    """``load(t)`` of a constant wrench."""

    wrench: Wrench

    def __call__(self, t: float) -> Wrench:
        return self.wrench


@dataclass(frozen=True, eq=False)
class PlannedLoad:
    """``load(t)`` of a body following a :class:`~forcealloc.centroidal.CentroidalPlan`: the
    ``base`` wrench plus the inertial force −m c̈(t)."""

    plan: Any
    mass: float
    base: Wrench

    def __call__(self, t: float) -> Wrench:
        return self.plan.load(self.mass, t, self.base)


BODIES = ("constant", "planned")


def _event_times(lift: np.ndarray, swing_time: float, period: float) -> np.ndarray:
    """Every lift-off and touch-down instant in [0, period)."""
    return np.concatenate([lift % period, (lift + swing_time) % period])


#: The centre-of-mass plan is solved on at least this many instants per cycle (a multiple of
#: the samples, plus the contact events): its accelerations, and so the loads, do not depend on
#: how many samples the cycle has (walkable μ converges as the sampling is refined).
PLAN_POINTS = 400


def _plan_grid(period: float, samples: int, events: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(instants, is_sample): ``samples`` × r uniform instants (r ≥ 1, at least
    :data:`PLAN_POINTS`) with the contact events merged in (an event within 1e-9 T of an
    instant replaces it); the samples are every r-th uniform instant and every event."""
    r = max(1, math.ceil(PLAN_POINTS / samples))
    fine = list(_times(period, samples * r))
    flag = [k % r == 0 for k in range(len(fine))]
    tol = 1e-9 * period
    for e in np.unique(np.asarray(events, dtype=float) % period):
        j = int(np.argmin(np.abs(np.asarray(fine) - e)))
        if abs(fine[j] - e) <= tol:
            fine[j], flag[j] = float(e), True
        else:
            k = int(np.searchsorted(fine, e))
            fine.insert(k, float(e))
            flag.insert(k, True)
    return np.asarray(fine), np.asarray(flag, dtype=bool)


def _kinematics(body, mode, feet0, lift, *, swing_time, period, speed, direction, stride,
                samples, swing_height, landing_heights, load, margin):
    """A gait's samples, foot kinematics and load: (times, support, p, v, a, events, plan,
    load(t)) — the constant-velocity body on the uniform samples (``plan`` None), or with
    ``body="planned"`` the CoM plan of ``mode`` over the schedule (on :func:`_plan_grid`) and
    the schedule at the samples (the uniform ones and the events) relative to the planned CoM."""
    sched = dict(swing_time=swing_time, period=period, speed=speed, direction=direction,
                 stride_world=stride, swing_height=swing_height, landing_heights=landing_heights)
    if body != "planned":
        times = _times(period, samples)
        support, p, v, a, events = schedule(feet0, lift, times=times, **sched)
        return (times, support, p, v, a, events, None,
                load if callable(load) else ConstantLoad(load))
    from .centroidal import G, plan_com

    if callable(load) or not isinstance(load, Wrench):
        raise ProblemError("body='planned' needs the load as one fa.Wrench (the weight, whose "
                           "vertical force gives the mass the plan accelerates), not a function")
    if not load.force[2] < 0:
        raise ProblemError(f"body='planned': the load's vertical force must be the weight (< 0), "
                           f"got F_z = {load.force[2]}")
    mass = -float(load.force[2]) / G
    grid, is_sample = _plan_grid(period, samples, _event_times(lift, swing_time, period))
    g_support, g_p, _, _, events = schedule(feet0, lift, times=grid, **sched)
    where = {round(float(t) / period, 9): k for k, t in enumerate(grid)}
    touchdowns = [(where[round(e.time / period, 9)], e.leg) for e in events
                  if e.kind == "touch-down" and round(e.time / period, 9) in where]
    height = -float(np.mean(np.asarray(feet0, dtype=float)[:, 2]))
    plan = plan_com(grid, period, g_p, g_support, height=height, margin=margin, mode=mode,
                    touchdowns=touchdowns)
    times = grid[is_sample]
    support, p, v, a, _ = schedule(feet0, lift, times=times, **sched)
    p = p - plan.com[is_sample][:, None, :]
    v = v - plan.com_velocity[is_sample][:, None, :]
    a = a - plan.com_acceleration[is_sample][:, None, :]
    return times, support, p, v, a, events, plan, PlannedLoad(plan, mass, load)


def _check_body(body: str, margin: float) -> None:
    if body not in BODIES:
        raise ProblemError(f"body must be one of {BODIES}, got {body!r}")
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not (
            math.isfinite(margin) and margin >= 0):
        raise ProblemError(f"margin must be a number >= 0 (metres), got {margin!r}")


@dataclass(frozen=True, eq=False)
class Remake(_Frozen):
    """A gait generator's call without its ``samples`` (:meth:`GaitCycle.refined`): calling
    it with a sample count makes the same gait again (on ground ``mu`` when set).  Its array
    arguments are read-only copies, as every array a cycle holds."""

    generator: Callable
    arguments: dict
    samples: int
    mu: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "arguments", dict(self.arguments))
        freeze_arrays(self, copy=True)

    def __call__(self, samples: int) -> "GaitCycle":
        cycle = self.generator(**self.arguments, samples=int(samples))
        return cycle if self.mu is None else cycle.with_mu(self.mu)


@dataclass(frozen=True)
class _WithMu:
    """``stance_at`` of a cycle on ground of another friction (``GaitCycle.with_mu``)."""

    at: Callable
    mu: float

    def __call__(self, t: float, mask=None) -> Stance:
        return self.at(t, mask).with_mu(self.mu)


@dataclass(frozen=True, eq=False)
class _CrawlStanceAt(_Frozen):
    """``stance_at(t, mask)`` of a crawl: the schedule evaluated at one time."""

    robot: Any
    feet0: np.ndarray
    lift: np.ndarray
    swing_time: float
    period: float
    speed: float
    direction: tuple
    stride: float
    swing_height: float
    landing_heights: Any
    mu: float
    load: Callable[[float], Wrench]
    plan: Any = None
    _memo: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)

    def __call__(self, t: float, mask=None) -> Stance:
        # the δ blend asks for the same few stances at every step of a walkable-μ search (as μ
        # variants, ``_WithMu``): stances are immutable, so each is built once
        key = (float(t), None if mask is None else tuple(bool(b) for b in mask))
        if key not in self._memo:
            if len(self._memo) > 256:
                self._memo.clear()
            self._memo[key] = self._build(t, mask)
        return self._memo[key]

    def _build(self, t: float, mask) -> Stance:
        sup, pp, _, _, _ = schedule(self.feet0, self.lift, swing_time=self.swing_time,
                                    period=self.period, speed=self.speed, direction=self.direction,
                                    stride_world=self.stride, times=[t],
                                    swing_height=self.swing_height,
                                    landing_heights=self.landing_heights)
        mask = sup[0] if mask is None else np.asarray(mask, dtype=bool)
        feet = pp[0] if self.plan is None else pp[0] - self.plan.at(t)[0]
        return self.robot.stance(feet, self.mu, self.load(t), legs=list(np.flatnonzero(mask)),
                                 time=float(t))


# --- schedule ---------------------------------------------------------------------------
def schedule(feet0: np.ndarray, lift_times: Sequence[float], *, swing_time: float, period: float,
             speed: float, direction, stride_world: float, times: np.ndarray,
             swing_height: float, landing_heights=None):
    """Foot kinematics of a periodic gait (see the module docstring).

    Leg i lifts at ``lift_times[i] + n T`` for ``swing_time`` and lands ``stride_world``
    further along ``direction`` in the world (at height ``landing_heights[i]`` if given).
    ``feet0[i]`` is the foothold leg i stands on at t = 0 — or, if it is in transfer at t = 0,
    the foothold it lifted from; the world frame is the body frame at t = 0.  Valid for any
    t ≥ 0.  Returns (support (T, L), p, v, a (T, L, 3) in the body frame, events in [0, T)).
    """
    feet0 = np.asarray(feet0, dtype=float)
    L = len(feet0)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    vb = speed * d
    times = np.asarray(times, dtype=float)
    T = len(times)
    support = np.ones((T, L), dtype=bool)
    p = np.zeros((T, L, 3))
    v = np.zeros((T, L, 3))
    a = np.zeros((T, L, 3))
    events = []
    for i in range(L):
        t_l = float(lift_times[i]) % period
        events.append(Event(t_l, i, "lift-off"))
        events.append(Event((t_l + swing_time) % period, i, "touch-down"))
        n0 = math.floor((0.0 - t_l) / period)
        tau0 = -t_l - n0 * period
        anchor = n0 if tau0 < swing_time else n0 + 1

        def foothold(m):
            f = feet0[i] + (m - anchor) * stride_world * d
            if landing_heights is not None and m > anchor:
                f = f.copy()
                f[2] = float(landing_heights[i])
            return f

        # every sample of this leg at once; the swings one call per swing (vectorised in t)
        n = np.floor((times - t_l) / period + 1e-12)
        tau = times - t_l - n * period
        sw = tau < swing_time - 1e-12
        support[sw, i] = False
        pw, vw, aw = np.zeros((T, 3)), np.zeros((T, 3)), np.zeros((T, 3))
        for k in np.flatnonzero(~sw):
            pw[k] = foothold(int(n[k]) + 1)
        for nv in np.unique(n[sw]):
            idx = np.flatnonzero(sw & (n == nv))
            pw[idx], vw[idx], aw[idx] = swing(foothold(int(nv)), foothold(int(nv) + 1),
                                              swing_time, tau[idx], height=swing_height)
        p[:, i] = pw - vb * times[:, None]
        v[:, i] = vw - vb
        a[:, i] = aw
    events.sort(key=lambda e: (e.time, e.kind != "lift-off", e.leg))
    return support, p, v, a, tuple(events)


def _times(period: float, samples: int) -> np.ndarray:
    if not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ProblemError(f"samples must be an integer >= 2, got {samples!r}")
    return np.arange(samples) * (period / samples)


# --- crawl --------------------------------------------------------------------------------
def _default_load(robot, load, gait: str):
    """``load``, or for None the robot's own weight (``robot.default_load()``); a robot that
    does not know its mass needs the load given."""
    if load is not None:
        return load
    default = getattr(robot, "default_load", None)
    if default is None:
        raise ProblemError(f"{gait}: give load= (a fa.Wrench, e.g. the weight "
                           f"fa.Wrench(force=(0, 0, -m * 9.81))): this robot "
                           f"({type(robot).__name__}) has no default_load() to take it from")
    return default()


def crawl(robot, *, mu: float, load: Wrench | Callable[[float], Wrench] | None = None,
          sequence: Sequence[int] | None = None, stride: float = 0.2, duty_factor: float = 0.8,
          period: float = 1.0, samples: int = 200, direction=(0.0, 1.0, 0.0),
          feet0=None, landing_heights=None, swing_height: float = 0.03,
          blend: str | None = "delta", name: str = "crawl", body: str = "constant",
          margin: float = 0.02) -> GaitCycle:
    """Quasi-static crawl: one leg swings at a time, in ``sequence`` (leg indices, 0-based).

    Each swing lasts (1 − β) T; the swings start T/L apart, leaving four-leg phases of
    T/L − (1 − β) T between them (Chen: β = 0.8, swing T/5, four-leg phase T/20).  The body
    moves ``stride`` per cycle along ``direction``; a swinging foot lands ``stride`` further
    in the world.  ``load`` is one Wrench or a function of time; None: the robot's own
    weight, where it knows it (``robot.default_load()``: the URDF robots).

    ``body="planned"``: the CoM sways so that it and the zero-moment point stay ``margin``
    metres inside the support polygon (:func:`forcealloc.centroidal.plan_com`, static mode;
    ``load`` must then be the weight, one Wrench), and the samples include every contact
    event (module docstring); ``extras["plan"]`` is the plan.
    """
    robot = as_robot(robot)
    load = _default_load(robot, load, "crawl")
    feet0 = np.asarray(robot.nominal_feet if feet0 is None else feet0, dtype=float)
    L = len(feet0)
    sequence = list(range(L)) if sequence is None else list(sequence)
    if sorted(sequence) != list(range(L)):
        raise ProblemError(f"sequence must be a permutation of the legs 0..{L - 1}, got {sequence}")
    if not 1 - 1 / L <= duty_factor < 1:
        raise ProblemError(f"a crawl of {L} legs needs {1 - 1 / L:.3g} <= duty_factor < 1 "
                           f"(one leg in the air at a time), got {duty_factor}")
    _check_body(body, margin)
    swing_time = (1 - duty_factor) * period
    lift = np.zeros(L)
    for k, leg in enumerate(sequence):
        lift[leg] = k * period / L
    speed = stride / period
    times, support, p, v, a, events, plan, load_fn = _kinematics(
        body, "static", feet0, lift, swing_time=swing_time, period=period, speed=speed,
        direction=direction, stride=stride, samples=samples, swing_height=swing_height,
        landing_heights=landing_heights, load=load, margin=margin)
    stance_at = _CrawlStanceAt(robot, feet0, lift, swing_time, period, speed, tuple(direction), stride,
                               swing_height, landing_heights, mu, load_fn, plan)

    stances = tuple(robot.stance(p[k], mu, load_fn(t), legs=list(np.flatnonzero(support[k])),
                                 time=float(t)) for k, t in enumerate(times))
    remake = Remake(crawl, dict(robot=robot, mu=mu, load=load, sequence=sequence, stride=stride,
                                duty_factor=duty_factor, period=period, direction=direction,
                                feet0=feet0, landing_heights=landing_heights,
                                swing_height=swing_height, blend=blend, name=name, body=body,
                                margin=margin), samples)
    return GaitCycle(times=times, period=period, legs=tuple(robot.leg_names), support=support,
                     feet=p, feet_velocity=v, feet_acceleration=a, stances=stances, events=events,
                     duty_factor=duty_factor, blend=blend, stance_at=stance_at, name=name,
                     extras={"speed": speed, "stride": stride, "sequence": sequence,
                             "body": body, **({"plan": plan} if plan is not None else {})},
                     remake=remake)


# --- trot ---------------------------------------------------------------------------------
def trot(robot, *, mu: float, load: Wrench | Callable[[float], Wrench] | None = None,
         pairs=((0, 3), (1, 2)),
         stride: float = 0.1, duty_factor: float = 0.6, period: float = 0.6, samples: int = 120,
         direction=(1.0, 0.0, 0.0), swing_height: float = 0.03, name: str = "trot",
         body: str = "constant", margin: float = 0.02) -> GaitCycle:
    """Trot of a quadruped: the diagonal ``pairs`` swing half a cycle apart, each for
    (1 − β) T.  With β > 1/2 there are four-leg phases between the two-leg ones.

    ``body="constant"``: the body at constant velocity — a two-leg phase is then only
    feasible when the load line meets the diagonal, which is what the per-sample statuses
    show.  ``body="planned"``: the CoM sways as the inverted pendulum of
    :func:`forcealloc.centroidal.plan_com` (dynamic mode) requires, the zero-moment point on
    the diagonal (``margin`` metres from its ends) and inside the four-leg polygons, the
    load the weight plus −m c̈ (``load`` must be the weight); the samples include every
    contact event.  ``load`` None: the robot's own weight (as for :func:`crawl`)."""
    robot = as_robot(robot)
    load = _default_load(robot, load, "trot")
    feet0 = np.asarray(robot.nominal_feet, dtype=float)
    L = len(feet0)
    if sorted(i for pr in pairs for i in pr) != list(range(L)):
        raise ProblemError(f"pairs must partition the legs 0..{L - 1}, got {pairs}")
    if not 0.5 <= duty_factor < 1:
        raise ProblemError(f"a trot needs 1/2 <= duty_factor < 1, got {duty_factor}")
    lift = np.zeros(L)
    for k, pr in enumerate(pairs):
        for leg in pr:
            lift[leg] = k * period / len(pairs)
    _check_body(body, margin)
    swing_time = (1 - duty_factor) * period
    speed = stride / period
    times, support, p, v, a, events, plan, load_fn = _kinematics(
        body, "dynamic", feet0, lift, swing_time=swing_time, period=period, speed=speed,
        direction=direction, stride=stride, samples=samples, swing_height=swing_height,
        landing_heights=None, load=load, margin=margin)
    stances = tuple(robot.stance(p[k], mu, load_fn(t), legs=list(np.flatnonzero(support[k])),
                                 time=float(t)) for k, t in enumerate(times))
    remake = Remake(trot, dict(robot=robot, mu=mu, load=load, pairs=pairs, stride=stride,
                               duty_factor=duty_factor, period=period, direction=direction,
                               swing_height=swing_height, name=name, body=body, margin=margin),
                    samples)
    return GaitCycle(times=times, period=period, legs=tuple(robot.leg_names), support=support,
                     feet=p, feet_velocity=v, feet_acceleration=a, stances=stances, events=events,
                     duty_factor=duty_factor, blend=None, name=name,
                     extras={"speed": speed, "stride": stride, "pairs": pairs, "body": body,
                             **({"plan": plan} if plan is not None else {})}, remake=remake)


# --- wave ---------------------------------------------------------------------------------
def wave_phases(duty_factor: float, n_side: int = 3) -> np.ndarray:
    """Lift-off phases (fractions of T) of a wave gait, legs ordered front→rear per side,
    left side first: rear legs lift first, each next leg forward lifts when the one behind it
    lands ((1 − β) T later), the right side half a cycle after the left."""
    tr = 1.0 - duty_factor
    left = [((n_side - 1 - j) * tr) % 1.0 for j in range(n_side)]      # j = 0 front … rear
    right = [(x + 0.5) % 1.0 for x in left]
    return np.array(left + right)


def wave(robot, *, mu: float, speed: float, duty_factor: float, stroke: float | None = None,
         samples: int = 240, swing_height: float = 0.02, reaction: str = "momentum",
         weight: str = "total", tangential: str = "driving", name: str = "wave") -> GaitCycle:
    """Jung & Baek's wave gait for a six-legged robot at constant body speed ``speed`` [m/s].

    Each foot travels ``stroke`` (default 0.82 × body pitch, Fig. 7's optimum) backwards in
    the body frame while supporting, for β T, so T = stroke / (β v); it is in transfer for
    (1 − β) T, lifted by ``swing_height`` (default 0.02 m: the paper gives none, see
    ``forcealloc.robots.jung_baek.SWING_HEIGHT``).  Loads come from the legs' dynamics
    (``robot.loads``, ``reaction`` and ``weight`` as there); the supporting legs' tangential
    demands are recorded in ``Stance.tangential``: ``"driving"`` (default) — along the
    pantographs' driving direction x only, the minimum-norm f_x balancing (F_x, M_z), as
    eq. (10)'s ``|f_x|`` has it; ``"min-norm"`` — the minimum-norm (f_x, f_y) balancing
    (F_x, F_y, M_z).
    """
    robot = as_robot(robot, dynamics=True)
    if tangential not in ("driving", "min-norm"):
        raise ProblemError(f"tangential must be 'driving' or 'min-norm', got {tangential!r}")
    if not 0.5 <= duty_factor < 1:
        raise ProblemError(f"a statically stable wave gait needs 1/2 <= duty_factor < 1, got {duty_factor}")
    if not speed > 0:
        raise ProblemError(f"speed must be > 0 m/s, got {speed}")
    stroke = 0.82 * robot.pitch if stroke is None else float(stroke)
    if not stroke > 0:
        raise ProblemError(f"stroke must be > 0 m, got {stroke}")
    period = stroke / (duty_factor * speed)
    swing_time = (1 - duty_factor) * period
    phases = wave_phases(duty_factor)
    lift = phases * period
    # feet centred on the hips over the support stroke: a foot lands stroke/2 ahead of its
    # hip and lifts stroke/2 behind it.  feet0 = the foothold at t = 0 (see `schedule`)
    feet0 = robot.nominal_feet.copy()
    for i in range(6):
        tau0 = (0.0 - lift[i]) % period                       # time since its last lift-off
        if tau0 >= swing_time:                                # supporting since tau0 − swing
            feet0[i, 0] += stroke / 2 - speed * (tau0 - swing_time)
        else:                                                 # lifted tau0 ago, stroke/2 behind
            feet0[i, 0] += -stroke / 2 - speed * tau0
    times = _times(period, samples)
    sched = dict(feet0=feet0, lift_times=lift, swing_time=swing_time, period=period, speed=speed,
                 direction=(1.0, 0.0, 0.0), stride_world=stroke + speed * swing_time,
                 swing_height=swing_height)
    support, p, v, a, events = schedule(times=times, **sched)
    loads, states = robot.loads(p, v, a, support, reaction=reaction, weight=weight)
    split = horizontal_min_norm if tangential == "min-norm" else driving_min_norm
    W = np.array([w.vector for w in loads])
    ft = split(p, W, support)                 # every sample at once (zero for swinging legs)
    stances = []
    for k, t in enumerate(times):
        legs = list(np.flatnonzero(support[k]))
        stances.append(robot.stance(p[k], mu, loads[k], legs, time=float(t), tangential=ft[k, legs]))
    return GaitCycle(times=times, period=period, legs=tuple(robot.leg_names), support=support,
                     feet=p, feet_velocity=v, feet_acceleration=a, stances=tuple(stances),
                     events=events, duty_factor=duty_factor, blend=None, name=name,
                     extras={"speed": speed, "stroke": stroke, "leg_states": states,
                             "actuator_forces": states["Q"], "reaction": reaction,
                             "weight": weight, "tangential": tangential, "schedule": sched},
                     remake=Remake(wave, dict(robot=robot, mu=mu, speed=speed,
                                              duty_factor=duty_factor, stroke=stroke,
                                              swing_height=swing_height, reaction=reaction,
                                              weight=weight, tangential=tangential, name=name),
                                   samples))


def cycle_stances(cycle: Any, where: str) -> Sequence[Stance]:
    """The stances of what the cycle entry points take — a :class:`GaitCycle`, a
    :class:`~forcealloc.StanceBatch` or a non-empty sequence of :class:`Stance` — or a
    :class:`ProblemError` naming ``where`` (the entry point) and what was given."""
    from .batch import StanceBatch

    if isinstance(cycle, (GaitCycle, StanceBatch)):
        return cycle.stances
    if isinstance(cycle, (str, bytes, Stance)) or not isinstance(cycle, Iterable):
        raise ProblemError(f"{where}() takes a GaitCycle, a StanceBatch or a sequence of fa.Stance, "
                           f"got {type(cycle).__name__}"
                           + (" (for one stance, use fa.solve or pass [stance])"
                              if isinstance(cycle, Stance) else ""))
    stances = list(cycle)
    bad = next((k for k, s in enumerate(stances) if not isinstance(s, Stance)), None)
    if not stances or bad is not None:
        raise ProblemError(f"{where}() takes a GaitCycle, a StanceBatch or a non-empty sequence of "
                           f"fa.Stance" + (f"; item {bad} is a {type(stances[bad]).__name__}"
                                          if bad is not None else "; got an empty one"))
    return stances
