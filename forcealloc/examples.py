"""The papers' examples as ready-made gait cycles.

``chen_crawl(case)``
    Chen et al. §4: the quadruped of :mod:`forcealloc.robots.chen`,
    feet at (∓0.3, ±0.2, −0.243) at t = 0 when leg 3 lifts, crawl along +Y, swing order
    3 → 1 → 4 → 2, stride 0.2 m per cycle, β = 0.8 (swing T/5, four-leg phase T/20), next
    foot heights z = (−0.243, −0.238, −0.243, −0.248), μ = 0.05, constant body load
    case I F = (0, 0, −250) N, M = 0; case II F = (−5, 10, −250) N, M = (1, 0, 0) N·m;
    Chen's δ(t) blend of the touched-down leg.  ``case="fig5"``: the Fig. 5 load, printed as
    "F_z = 200 N, F_y = 20 N"; F_z is the weight's magnitude (the cases print −250 for the
    same quantity), so the load is F = (0, 20, −200) N.  Fig. 5 gives no μ: 0.2 is used, above
    the 0.1 global ratio, so that friction-respecting methods have a solution to compare with.
    Every case, ``fig5`` included, lands on §4's uneven next-foothold heights above, although
    the paper's Fig. 5 is on plain ground: on level footholds (``fa.gaits.crawl`` with
    ``landing_heights=None``) the analytical method's minimum f_z of legs 3 and 4 is
    −7.15 / −7.15 N instead of −7.275 / −7.15 N — both negative, the figure's point either
    way.
``jung_baek_wave(speed, duty_factor, stroke)``
    Jung & Baek's hexapod in a wave gait at constant speed (loads from the pantograph
    legs' dynamics, see :mod:`forcealloc.robots.jung_baek`).
"""

from __future__ import annotations

from .errors import ProblemError
from .gaits import GaitCycle, crawl, wave
from .robots import chen_quadruped, jung_baek_hexapod
from .stance import Wrench

__all__ = ["chen_crawl", "jung_baek_wave", "urdf_crawl", "urdf_trot", "random_sequence", "random_arrays", "CHEN_LOADS"]

CHEN_LOADS = {
    "I": Wrench(force=(0.0, 0.0, -250.0)),
    "II": Wrench(force=(-5.0, 10.0, -250.0), moment=(1.0, 0.0, 0.0)),
    "fig5": Wrench(force=(0.0, 20.0, -200.0)),
}
CHEN_LANDING_Z = (-0.243, -0.238, -0.243, -0.248)


def chen_crawl(case: str = "I", samples: int = 200, *, mu: float | None = None,
               period: float = 1.0) -> GaitCycle:
    """Chen's crawl (see the module docstring); ``samples`` per cycle (multiples of 20 put a
    sample on every lift-off and touch-down)."""
    if case not in CHEN_LOADS:
        raise ProblemError(f"case must be one of {', '.join(CHEN_LOADS)}, got {case!r}")
    mu = (0.2 if case == "fig5" else 0.05) if mu is None else mu
    return crawl(chen_quadruped(), mu=mu, load=CHEN_LOADS[case], sequence=[2, 0, 3, 1], stride=0.2,
                 duty_factor=0.8, period=period, samples=samples, direction=(0.0, 1.0, 0.0),
                 landing_heights=CHEN_LANDING_Z, blend="delta", name=f"chen_crawl_{case}")


def jung_baek_wave(speed: float = 1.6, duty_factor: float = 2 / 3, stroke: float | None = None,
                   samples: int = 240, *, mu: float = 1.0, reaction: str = "momentum",
                   swing_height: float = 0.02, weight: str = "total", tangential: str = "driving",
                   **robot) -> GaitCycle:
    """Jung & Baek's wave gait (defaults: Fig. 12's v = 1.6 m/s, β = 2/3; stroke 0.82 × pitch;
    the hexapod of ``fa.robots.jung_baek_hexapod(**robot)`` — hips on Table 1's hexagon,
    body height 1.0 m —, swing height 0.02 m, the exact momentum load, tangential forces along
    the pantographs' driving direction)."""
    return wave(jung_baek_hexapod(**robot), mu=mu, speed=speed, duty_factor=duty_factor,
                stroke=stroke, samples=samples, reaction=reaction, swing_height=swing_height,
                weight=weight, tangential=tangential,
                name=f"jung_baek_wave_v{speed:g}_b{duty_factor:.3g}")


def urdf_crawl(name: str = "go1", samples: int = 80, *, mu: float = 0.6, stride: float = 0.08,
               period: float = 2.0, margin: float = 0.02, body: str = "planned") -> GaitCycle:
    """A crawl (rear-left, front-left, rear-right, front-right, β = 0.8) of a real robot from
    example-robot-data (``"go1"``, ``"solo12"``, ``"anymal"``) over its SRDF standing stance,
    carrying its own weight, at ``stride / period`` m/s (default 0.04).  The body follows a
    centre-of-mass plan (``body="planned"``, :mod:`forcealloc.centroidal`): the CoM and the
    zero-moment point stay ``margin`` metres inside every support polygon, so every sample is
    balanceable with enough friction; ``body="constant"`` is the constant-velocity body, whose
    three-leg phases miss the CoM."""
    from .robots import load

    robot = load(name)
    return crawl(robot, mu=mu, sequence=[2, 0, 3, 1],
                 stride=stride, duty_factor=0.8, period=period, samples=samples, direction=(1.0, 0.0, 0.0),
                 blend="delta", name=f"{name}_crawl", body=body, margin=margin)


def urdf_trot(name: str = "go1", samples: int = 80, *, mu: float = 0.6, stride: float = 0.1,
              duty_factor: float = 0.6, period: float = 0.6, margin: float = 0.02,
              body: str = "planned") -> GaitCycle:
    """A trot (diagonal pairs, β = 0.6) of a real robot over its standing stance at
    ``stride / period`` m/s (default 0.17), the body swaying as the inverted pendulum of
    :func:`forcealloc.centroidal.plan_com` requires (the zero-moment point on each diagonal,
    ``margin`` metres from its ends); ``body="constant"`` is the constant-velocity body, whose
    two-leg phases cannot balance (see ``fa.gaits.trot``)."""
    from .gaits import trot
    from .robots import load

    robot = load(name)
    return trot(robot, mu=mu, stride=stride,
                duty_factor=duty_factor, period=period, samples=samples, name=f"{name}_trot",
                body=body, margin=margin)


def random_sequence(samples: int = 1000, *, feet: int = 4, seed: int = 0, level: bool = False,
                    torque: bool = True, mu: tuple[float, float] = (0.5, 1.0)) -> list:
    """A reproducible sequence of random stances of one structure (benchmarks, tests).

    ``feet`` contacts around the CoM (radius 0.25–0.45 m, 0.25 m below it, jittered), each
    with an optional tilted normal (≤ 20°), μ drawn from ``mu``, fz ∈ [0, 600] N and — with
    ``torque`` — a random 3 × 3 torque map with limits 60–120 N·m; the body weighs
    150–300 N with small horizontal pushes and moments.  Every stance has the same
    structure, as the samples of one robot's gait do (so a fast path batches them together).
    """
    import math

    import numpy as np

    from .stance import Contact, Stance

    rng = np.random.default_rng(seed)
    out = []
    for k in range(samples):
        angles = np.linspace(0, 2 * math.pi, feet, endpoint=False) + rng.uniform(-0.3, 0.3, feet)
        radius = rng.uniform(0.25, 0.45, feet)
        contacts = []
        for i in range(feet):
            kw = {}
            if not level:
                th, ph = math.radians(20.0) * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
                kw["normal"] = (math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th))
            if torque:
                kw["torque_map"] = rng.normal(size=(3, 3)) * 0.25
                kw["tau_max"] = rng.uniform(60.0, 120.0, 3)
            contacts.append(Contact((radius[i] * math.cos(angles[i]), radius[i] * math.sin(angles[i]),
                                     -0.25 + rng.uniform(-0.03, 0.03)), mu=float(rng.uniform(*mu)),
                                    fz_min=0.0, fz_max=600.0, name=f"c{i}", **kw))
        load = Wrench(force=(rng.uniform(-20, 20), rng.uniform(-20, 20), -rng.uniform(150, 300)),
                      moment=rng.uniform(-5, 5, 3))
        out.append(Stance(contacts=contacts, load=load, time=float(k)))
    return out


def random_arrays(samples: int = 1000, *, feet: int = 4, seed: int = 0, level: bool = True,
                  torque: bool = True, mu: tuple[float, float] = (0.5, 1.0)) -> dict:
    """The stances of :func:`random_sequence` (same distribution, its own random stream) as
    raw arrays — the keyword arguments of :meth:`forcealloc.StanceBatch.from_arrays`:
    ``positions`` (B, m, 3), ``mu`` (B, m), ``load`` (B, 6), ``normals`` (B, m, 3) unless
    ``level``, ``fz_min`` 0, ``fz_max`` 600 N and, with ``torque``, ``torque_map``
    (B, m, 3, 3) and ``tau_max`` (B, m, 3).  Made vectorised: what a simulator or a sweep
    hands over."""
    import math

    import numpy as np

    rng = np.random.default_rng(seed)
    B, m = samples, feet
    ang = np.linspace(0, 2 * math.pi, m, endpoint=False) + rng.uniform(-0.3, 0.3, (B, m))
    rad = rng.uniform(0.25, 0.45, (B, m))
    pos = np.stack([rad * np.cos(ang), rad * np.sin(ang), -0.25 + rng.uniform(-0.03, 0.03, (B, m))],
                   axis=2)
    out = {"positions": pos, "mu": rng.uniform(*mu, (B, m)),
           "load": np.concatenate([rng.uniform(-20, 20, (B, 2)), -rng.uniform(150, 300, (B, 1)),
                                   rng.uniform(-5, 5, (B, 3))], axis=1),
           "fz_min": 0.0, "fz_max": 600.0}
    if not level:
        th = math.radians(20.0) * np.sqrt(rng.uniform(size=(B, m)))
        ph = rng.uniform(0, 2 * math.pi, (B, m))
        out["normals"] = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)],
                                  axis=2)
    if torque:
        out["torque_map"] = rng.normal(size=(B, m, 3, 3)) * 0.25
        out["tau_max"] = rng.uniform(60.0, 120.0, (B, m, 3))
    return out
