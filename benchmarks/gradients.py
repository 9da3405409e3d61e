"""Time per stance of the derivatives of a cycle's forces, measured in one run.

``forcealloc bench`` (after the CasADi table) times, on

* ``jung_baek_wave``: Jung & Baek's hexapod at 1.6 m/s, β = 2/3, 240 samples, μ = 0.45
  (half the samples with a cone or pyramid face active);
* ``random4``: 200 random four-foot stances (tilted normals, torque limits, bounds);

for ``socp_cone`` and ``qp_pyramid``, the derivatives of every sample's forces with respect to
the load, positions, μ and normal bounds, three ways — each from the solved cycle (the solve
itself is not timed; it is the same for all three):

* ``batch``: :func:`forcealloc.cycle_sensitivity` (closed-form KKT pieces of every sample at
  once, one batched solve; each repeat on a freshly solved cycle, so the stance arrays it
  reads are built inside the timing);
* ``symbolic``: :func:`forcealloc.sensitivity` at every sample (CasADi automatic
  differentiation of the method's statement, built per stance) —
  ``cycle_sensitivity(backend="per-sample")``;
* ``central_differences``: what a user without derivatives does — re-solve the whole cycle
  (its fast path) with each parameter moved by ±h (h = 1e-5 of its scale), 2 × (6 + 6n)
  batched solves; its ``max_rel_error`` against ``batch`` is the truncation and solver
  noise one accepts that way.

Per-stance time = wall time of the call / samples (median over ``repeats``); rows record
whether the batch and symbolic paths agree (statuses, derivatives to 1e-8) and the machine.

``layer`` rows (when JAX and cvxpylayers are installed — the ``[dev]`` extra has both): the
gradient of a scalar loss Σ c·F with respect to the loads of 200 random level four-foot
stances through ``forcealloc.jax.layer("socp_cone")`` (forward on the fast path, backward by
``cycle_sensitivity``) beside cvxpylayers' JAX layer on the same problem (min ½‖G‖²,
equilibrium, the exact cone; SCS through diffcp at its default settings, problem and layer
built outside the timing), forward + backward per stance, the first call of each untimed (JAX
tracing; cvxpylayers' canonicalisation); the maximum gradient deviation is reported.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import forcealloc as fa

from .harness import markdown, report_header, write_table
from .solve_time import _no_gc

METHODS = ["socp_cone", "qp_pyramid"]
WRT = ("load", "positions", "mu", "fz_min", "fz_max")


def sequences():
    """(name, maker) of the timed sequences (module docstring)."""
    yield "jung_baek_wave", lambda: fa.examples.jung_baek_wave(samples=240, mu=0.45)
    yield "random4", lambda: fa.examples.random_sequence(200, seed=5, mu=(0.3, 0.7))


def _perturbed(stances, name, c, a, h):
    """Every stance with parameter ``name`` of contact c (axis a) moved by h."""
    out = []
    for s in stances:
        if name == "load":
            v = s.wrench.copy()
            v[c] += h
            out.append(s.replace(load=fa.Wrench(force=v[:3], moment=v[3:])))
            continue
        cs = list(s.contacts)
        if c >= len(cs):
            out.append(s)
            continue
        x = cs[c]
        if name == "positions":
            p = x.position.copy()
            p[a] += h
            cs[c] = x.replace(position=p)
        elif name == "mu":
            cs[c] = x.replace(mu=x.mu + h)
        else:
            cs[c] = x.replace(**{name: getattr(x, name) + h})
        out.append(s.replace(contacts=tuple(cs)))
    return out


def central_differences(stances, method, h_rel=1e-5):
    """{name: (T, n, 3) + shape} by re-solving every perturbed cycle (lists of stances, no
    continuity: the samples are independent)."""
    n = max(s.n for s in stances)
    sigma = max(s.scale() for s in stances)
    out = {}
    for name, shape, h in (("load", (6,), h_rel * sigma), ("positions", (n, 3), h_rel),
                           ("mu", (n,), h_rel), ("fz_min", (n,), h_rel * sigma),
                           ("fz_max", (n,), h_rel * sigma)):
        D = np.zeros((len(stances), n, 3) + shape)
        for idx in np.ndindex(*shape):
            c, a = (idx[0], idx[1]) if len(idx) == 2 else (idx[0], 0)
            if name in ("fz_min", "fz_max") and not all(
                    c < s.n and np.isfinite(getattr(s.contacts[c], name)) for s in stances):
                continue
            up = fa.solve_cycle(_perturbed(stances, name, c, a, h), method, continuity="none")
            dn = fa.solve_cycle(_perturbed(stances, name, c, a, -h), method, continuity="none")
            D[(slice(None), slice(None), slice(None)) + idx] = (up.forces - dn.forces) / (2 * h)
        out[name] = D
    return out


def run(repeats: int = 3, progress: bool = True):
    """The long-form table: one row per sequence, method and way."""
    import pandas as pd

    from forcealloc._progress import Progress

    rows = []
    seqs = list(sequences())
    bar = Progress(len(seqs) * len(METHODS), "bench gradients", progress)
    for seq, make in seqs:
        cyc = make()
        stances = list(cyc.stances) if isinstance(cyc, fa.GaitCycle) else list(cyc)
        for m in METHODS:
            cs = fa.solve_cycle(stances, m, continuity="none")
            T = len(stances)
            times = {"batch": [], "symbolic": [], "central_differences": []}
            with _no_gc():
                for r in range(repeats):
                    cs = fa.solve_cycle(stances, m, continuity="none")   # fresh: nothing cached
                    t0 = time.perf_counter()
                    a = fa.cycle_sensitivity(stances, m, wrt=WRT, solution=cs)
                    times["batch"].append(time.perf_counter() - t0)
                    if r == 0:                          # the slow ones once
                        t0 = time.perf_counter()
                        b = fa.cycle_sensitivity(stances, m, wrt=WRT, solution=cs, backend="per-sample")
                        times["symbolic"].append(time.perf_counter() - t0)
                        t0 = time.perf_counter()
                        fd = central_differences(stances, m)
                        times["central_differences"].append(time.perf_counter() - t0)
            agree = bool(np.array_equal(a.status, b.status)) and all(
                np.nanmax(np.abs(a[w] - b[w]), initial=0.0)
                <= 1e-8 * max(1.0, float(np.nanmax(np.abs(b[w]), initial=0.0))) for w in WRT)
            ok = a.ok
            fd_err = max(float(np.nanmax(np.abs(fd[w][ok] - a[w][ok]), initial=0.0))
                         / max(1.0, float(np.nanmax(np.abs(a[w][ok]), initial=0.0))) for w in WRT)
            batch_us = 1e6 * float(np.median(times["batch"])) / T
            for way, t in times.items():
                us = 1e6 * float(np.median(t)) / T
                rows.append({"sequence": seq, "samples": T, "method": m, "way": way,
                             "per_stance_us": us, "vs_batch": us / batch_us,
                             "differentiable": int(ok.sum()),
                             "agrees_with_symbolic": agree if way == "batch" else None,
                             "max_rel_error_vs_batch": fd_err if way == "central_differences" else None})
            bar.step(f"{seq} {m}: batch {batch_us:.0f} us, symbolic "
                     f"{rows[-2]['per_stance_us']:.0f} us, central differences "
                     f"{rows[-1]['per_stance_us']:.0f} us per stance")
    bar.close()
    rows += _layers(repeats)
    return pd.DataFrame(rows)


def cvxpylayers_socp(m: int):
    """cvxpylayers' JAX layer of socp_cone's statement for m level feet — min ½‖G‖² with
    equilibrium and the exact cone, parameters (positions (m, 3), μ (m,), load (6,)) — the
    peer (and the tests' independent truth) of ``forcealloc.jax.layer("socp_cone")``."""
    import cvxpy as cp
    from cvxpylayers.jax import CvxpyLayer

    F = cp.Variable((m, 3))
    P, mu, W = cp.Parameter((m, 3)), cp.Parameter(m, nonneg=True), cp.Parameter(6)
    moment = [sum(P[i, 1] * F[i, 2] - P[i, 2] * F[i, 1] for i in range(m)),
              sum(P[i, 2] * F[i, 0] - P[i, 0] * F[i, 2] for i in range(m)),
              sum(P[i, 0] * F[i, 1] - P[i, 1] * F[i, 0] for i in range(m))]
    cons = [cp.sum(F, axis=0) + W[:3] == 0, cp.hstack(moment) + W[3:] == 0]
    cons += [cp.SOC(mu[i] * F[i, 2], F[i, :2]) for i in range(m)]
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(F)), cons)
    assert prob.is_dpp()
    return CvxpyLayer(prob, parameters=[P, mu, W], variables=[F])


def _layers(repeats: int) -> list[dict]:
    """The ``layer`` rows (module docstring); none without JAX and cvxpylayers."""
    try:
        import jax
        import jax.numpy as jnp
        import cvxpylayers.jax  # noqa: F401
    except ImportError:
        return []
    from forcealloc.jax import layer

    jax.config.update("jax_enable_x64", True)
    B, m = 200, 4
    a = fa.examples.random_arrays(B, feet=m, seed=7, torque=False)
    P, mu, W = (jnp.asarray(a[k]) for k in ("positions", "mu", "load"))
    c = jnp.asarray(np.random.default_rng(1).normal(size=(B, m, 3)))
    theirs = cvxpylayers_socp(m)
    ours = layer("socp_cone")
    grads = {"forcealloc.jax.layer": jax.grad(lambda w: jnp.sum(c * ours(P, mu, w))),
             "cvxpylayers (SCS, diffcp)": jax.grad(lambda w: jnp.sum(c * theirs(P, mu, w)[0]))}
    out, got = [], {}
    for name, g in grads.items():
        got[name] = np.asarray(g(W))                     # untimed first call
        t = []
        for _ in range(max(1, min(repeats, 3))):
            t0 = time.perf_counter()
            np.asarray(g(W))
            t.append(time.perf_counter() - t0)
        out.append({"sequence": f"random{m} (level, B={B})", "samples": B, "method": "socp_cone",
                    "way": name, "per_stance_us": 1e6 * float(np.median(t)) / B})
    base = out[0]["per_stance_us"]
    dev = float(np.abs(got[out[0]["way"]] - got[out[1]["way"]]).max()) / max(
        1.0, float(np.abs(got[out[0]["way"]]).max()))
    for r in out:
        r["vs_batch"] = r["per_stance_us"] / base
        r["max_rel_error_vs_batch"] = dev if r is out[1] else None
    return out


def write(df, out: str | Path = "benchmarks/results") -> list[Path]:
    """gradients.csv / .md and GRADIENTS.md (the ratios and the machine)."""
    out = Path(out)
    files = write_table(df, out, "gradients")
    lines = report_header("Derivatives of a cycle's forces: batched, symbolic, central differences",
                          "benchmarks/gradients.py") + ["## Summary", ""]
    for (seq, m), g in df.groupby(["sequence", "method"], sort=False):
        r = {w.way: w for w in g.itertuples()}
        if "batch" not in r:                       # the layer rows
            ours, theirs = (r[k] for k in r)
            lines.append(f"- {m} as a JAX layer on {seq}, gradient of Σ c·F by the loads (forward + "
                         f"backward): {ours.way} {ours.per_stance_us:.0f} µs per stance, "
                         f"{theirs.way} ×{theirs.vs_batch:.1f} slower (max relative gradient "
                         f"deviation {theirs.max_rel_error_vs_batch:.1e}: SCS at its default "
                         "accuracy)")
            continue
        lines.append(f"- {m} on {seq} ({r['batch'].samples} samples, {int(r['batch'].differentiable)} "
                     f"differentiable): batch {r['batch'].per_stance_us:.0f} µs per stance; symbolic "
                     f"×{r['symbolic'].vs_batch:.1f} slower; central differences "
                     f"×{r['central_differences'].vs_batch:.1f} slower (max relative deviation "
                     f"{r['central_differences'].max_rel_error_vs_batch:.1e}); batch = symbolic: "
                     f"{r['batch'].agrees_with_symbolic}")
    lines += ["", "## Table", "", markdown(df), ""]
    rep = out / "GRADIENTS.md"
    rep.write_text("\n".join(lines))
    return files + [rep]
