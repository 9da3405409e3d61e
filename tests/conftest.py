"""Shared fixtures and random-stance generators for the test suite."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import settings as _hypothesis_settings

import forcealloc as fa

# Property tests draw the same examples on every run and machine ("fixed", the default): a
# suite that passes on one clean checkout passes on the next — a randomly drawn example once
# failed CI where the test had passed for weeks (a stance within 0.06 % of infeasibility).
# New examples: HYPOTHESIS_PROFILE=explore pytest (CONTRIBUTING.md).
_hypothesis_settings.register_profile("fixed", derandomize=True)
_hypothesis_settings.register_profile("explore", derandomize=False)
_hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))


def tilted_normal(rng: np.random.Generator, max_angle_deg: float = 30.0) -> np.ndarray:
    """A random unit normal within ``max_angle_deg`` of +z."""
    theta = math.radians(max_angle_deg) * math.sqrt(rng.uniform())
    phi = rng.uniform(0, 2 * math.pi)
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


def random_stance(seed: int, *, n: int | None = None, level: bool | None = None,
                  torque: bool | None = None, bounds: bool | None = None,
                  fixed: bool = False, mu: tuple[float, float] = (0.4, 1.0)) -> fa.Stance:
    """A random (usually feasible) stance: 3–6 feet around the CoM, a body weight with
    small horizontal pushes and moments, optional tilted normals, torque maps, bounds and a
    fixed contact.  Everything is drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 7)) if n is None else n
    level = bool(rng.uniform() < 0.5) if level is None else level
    torque = bool(rng.uniform() < 0.5) if torque is None else torque
    bounds = bool(rng.uniform() < 0.5) if bounds is None else bounds
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False) + rng.uniform(-0.3, 0.3, n)
    radius = rng.uniform(0.25, 0.45, n)
    contacts = []
    for i in range(n):
        p = (radius[i] * math.cos(angles[i]), radius[i] * math.sin(angles[i]),
             -0.25 + rng.uniform(-0.03, 0.03))
        kw = {}
        if not level:
            kw["normal"] = tilted_normal(rng)
        if torque and rng.uniform() < 0.7:
            kw["torque_map"] = rng.normal(size=(3, 3)) * 0.25
            kw["tau_max"] = rng.uniform(40.0, 120.0, 3)
        if bounds:
            kw["fz_min"] = rng.uniform(0.0, 5.0)
            kw["fz_max"] = rng.uniform(300.0, 600.0) if rng.uniform() < 0.7 else math.inf
        contacts.append(fa.Contact(p, mu=float(rng.uniform(*mu)), name=f"c{i}", **kw))
    load = fa.Wrench(force=(rng.uniform(-20, 20), rng.uniform(-20, 20), -rng.uniform(150, 300)),
                     moment=rng.uniform(-5, 5, 3))
    fix = None
    if fixed:
        k = int(rng.integers(0, n))
        fix = {k: np.array([0.0, 0.0, rng.uniform(5.0, 30.0)])}
    prev = rng.normal(scale=20.0, size=(n, 3)) + np.array([0, 0, 200.0 / n])
    return fa.Stance(contacts=contacts, load=load, fixed=fix, previous=prev)


def perturbed(s, name, idx, h):
    """The stance with parameter ``name`` (of fa.sensitivity.PARAMETERS) moved by h at idx."""
    if name == "load":
        v = s.wrench.copy()
        v[idx] += h
        return s.replace(load=fa.Wrench(force=v[:3], moment=v[3:]))
    cs = list(s.contacts)
    i = idx[0] if isinstance(idx, tuple) else idx
    c = cs[i]
    if name == "positions":
        p = c.position.copy()
        p[idx[1]] += h
        cs[i] = c.replace(position=p)
    elif name == "mu":
        cs[i] = c.replace(mu=c.mu + h)
    elif name == "tangential":
        T = np.array(s.tangential, dtype=float)
        T[idx] += h
        return s.replace(tangential=T)
    elif name == "previous":
        G = np.array(s.previous, dtype=float)
        G[idx] += h
        return s.replace(previous=G)
    else:
        cs[i] = c.replace(**{name: getattr(c, name) + h})
    return s.replace(contacts=tuple(cs))


def central_differences(s, method, name, shape, h=1e-5, value=False, richardson=False, **options):
    """Central differences of ``method``'s forces (or, ``value``, its objective) at stance s
    with respect to parameter ``name`` of shape ``shape``: (n, 3) + shape (or shape).
    ``richardson``: (4 D(h/2) − D(h)) / 3, truncation O(h⁴) — for strongly curved optima
    (several cones active near infeasibility), where O(h²) is not small enough."""
    if richardson:
        d1 = central_differences(s, method, name, shape, h, value, **options)
        d2 = central_differences(s, method, name, shape, h / 2, value, **options)
        return (4 * d2 - d1) / 3
    out = np.zeros(shape if value else (s.n, 3) + shape)
    for idx in np.ndindex(*shape):
        key = idx if len(idx) > 1 else idx[0]
        a, b = (fa.solve(perturbed(s, name, key, sgn * h), method, **options)
                for sgn in (1, -1))
        assert a.status == b.status == "optimal", "the perturbation left the feasible set"
        d = (a.objective - b.objective) if value else (a.forces - b.forces)
        out[idx if value else (slice(None), slice(None)) + idx] = d / (2 * h)
    return out


def four_feet(mu: float = 0.6, z: float = -0.243, **kw) -> list[fa.Contact]:
    """Chen's initial foot positions (legs 1..4)."""
    feet = [(-0.3, 0.2, z), (0.3, 0.2, z), (-0.3, -0.2, z), (0.3, -0.2, z)]
    return [fa.Contact(p, mu=mu, name=f"leg {i + 1}", **kw) for i, p in enumerate(feet)]


@pytest.fixture
def quad_stance() -> fa.Stance:
    return fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(-5, 10, -250), moment=(1, 0, 0)))


# --- adversarial stances (hypothesis) -------------------------------------------------------
from hypothesis import strategies as _st  # noqa: E402

KINDS = ("generic", "unloaded", "collinear", "heights", "torque", "tilted", "bounds", "fixed")


@_st.composite
def adversarial_stances(draw, kinds=KINDS):
    """Stances a user may bring that stress the numbers: a foot capped near zero load
    ("unloaded"), feet spread 1e-7…1e-3 m off a line ("collinear"), feet at different heights,
    torque-limited legs (3–40 N·m), tilted normals (≤ 25°), normal bounds, a fixed contact;
    always per-contact μ in [0.2, 1.2] and loads of 100–600 N with horizontal pushes up to
    40 % and moments up to 40 N·m (often beyond the support polygon: infeasible cases too)."""
    kind = draw(_st.sampled_from(kinds))
    seed = draw(_st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    n = int(draw(_st.integers(3, 6)))
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.4, 0.4, n)
    rad = rng.uniform(0.2, 0.45, n)
    P = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), np.full(n, -0.25)])
    if kind == "heights":
        P[:, 2] += rng.uniform(-0.08, 0.08, n)
    if kind == "collinear":
        spread = 10 ** rng.uniform(-7, -3)
        P[:, 0] = np.linspace(-0.3, 0.3, n) + rng.uniform(-0.02, 0.02, n)
        P[:, 1] = spread * rng.uniform(-1, 1, n)
    special = int(rng.integers(0, n))
    contacts = []
    for i in range(n):
        kw = {}
        if kind == "torque" and (i == special or rng.uniform() < 0.3):
            kw["torque_map"] = rng.normal(size=(3, 3)) * 0.25
            kw["tau_max"] = rng.uniform(3, 40, 3)
        if kind == "tilted":
            kw["normal"] = tilted_normal(rng, 25.0)
        if kind == "bounds":
            kw["fz_min"] = rng.uniform(0, 20)
            kw["fz_max"] = rng.uniform(60, 400)
        if kind == "unloaded" and i == special:
            kw["fz_max"] = 10 ** rng.uniform(-6, -1)
        contacts.append(fa.Contact(P[i], mu=float(rng.uniform(0.2, 1.2)), name=f"c{i}", **kw))
    fz = rng.uniform(100, 600)
    F = (rng.uniform(-0.4, 0.4) * fz, rng.uniform(-0.4, 0.4) * fz, -fz)
    M = rng.uniform(-40, 40, 3)
    if kind == "collinear":
        M[0] = rng.uniform(-1, 1) * 1e-3                  # a small moment about the line
    fixed = {special: np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(5, 40)])} \
        if kind == "fixed" else None
    return fa.Stance(contacts=contacts, load=fa.Wrench(force=F, moment=M), fixed=fixed)
