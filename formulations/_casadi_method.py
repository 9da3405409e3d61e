"""One stance, a batch, a chained cycle: the three calls of a CasADi formulation (:mod:`._casadi`).

A :class:`CasadiMethod` holds a method's :class:`~._casadi.Statement`, its solvers and its
option parser; every path packs the same parameters from a
:class:`~forcealloc.batch.StanceBatch` (one stance is a batch of one), so the per-stance,
batched and chained answers are the same problem's.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any, Callable, Mapping

import numpy as np

from forcealloc._locks import casadi_locked
from forcealloc.batch import FALLBACK, BatchResult, group
from forcealloc.registry import RawResult

from . import _casadi as K


def _previous(batch) -> tuple[np.ndarray, np.ndarray]:
    """((B, 3m) Stance.previous of the free contacts over σ, (B,) whether one is given); an
    array batch has none (its stances are not made to look)."""
    from forcealloc.arrays import ArrayStances

    B, m = batch.B, batch.m
    XP, has = np.zeros((B, 3 * m)), np.zeros(B, dtype=bool)
    if isinstance(batch.stances, ArrayStances):
        return XP, has
    for r, s in enumerate(batch.stances):
        if s.previous is not None:
            XP[r] = np.asarray(s.previous)[batch.free_index[r]].reshape(-1) / batch.sigma[r]
            has[r] = True
    return XP, has


def _without_torque(B, m, positions, frames, mu, fz_min, fz_max, load, sigma):
    """What :func:`._casadi.pack` and :func:`._casadi.bounds` read of a batch, with no torque
    rows (a method that does not enforce them, or a cycle padded to one slot per leg)."""
    return SimpleNamespace(B=B, m=m, positions=positions, frames=frames, mu=mu, fz_min=fz_min,
                           fz_max=fz_max, load=load, sigma=sigma, torque_row=np.zeros(0, dtype=int),
                           torque_map=np.zeros((B, 0, 3)), tau_max=np.zeros((B, 0)))


class CasadiMethod:
    """The solve / batch / batch_chain functions of one CasADi method.

    ``weights(options) -> dict`` parses the method's options into :func:`._casadi.pack`'s
    weights; ``hessian(batch, options) -> (B, m, 3, 3)`` gives per-contact objective blocks
    (``"torque"`` objectives); ``torque``: torque-limit rows are constraints."""

    def __init__(self, name: str, statement: K.Statement, solvers: tuple[str, ...], default: str,
                 weights: Callable[[Mapping[str, Any]], dict], *, torque: bool = True,
                 hessian: Callable[..., np.ndarray] | None = None,
                 statement_of: Callable[[Mapping[str, Any]], K.Statement] | None = None,
                 batch_solver: str | None = None):
        self.name, self.solvers, self.default = name, solvers, default
        self.batch_solver = batch_solver or default
        self._statement, self.weights, self.torque, self.hessian = statement, weights, torque, hessian
        self._statement_of = statement_of

    def statement(self, options) -> K.Statement:
        """The statement these options select."""
        return self._statement_of(options) if self._statement_of else self._statement

    def _view(self, batch):
        """The batch as :func:`._casadi.pack` reads it (without torque rows unless enforced)."""
        if self.torque:
            return batch
        return _without_torque(batch.B, batch.m, batch.positions, batch.frames, batch.mu,
                               batch.fz_min, batch.fz_max, batch.load, batch.sigma)

    def _setup(self, batch, solver, options):
        st = self.statement(options)
        w = self.weights(options)
        view = self._view(batch)
        c, name = K.compiled(st, view.m, tuple(view.torque_row), solver, self.default,
                             self.solvers, options.get("solver_options"))
        H = self.hessian(batch, options) if self.hessian else None
        return st, w, view, c, name, H

    # ------------------------------------------------------------------ one stance

    @casadi_locked
    def solve(self, stance, solver, options, zero=None) -> RawResult:
        """One stance through the solver itself; its return status is the status.  ``zero``:
        (m,) free contacts whose force is fixed at 0 (every row of theirs free)."""
        batch = group([stance])[0]
        st, w, view, c, name, H = self._setup(batch, solver, options)
        XP, has = _previous(batch)
        w = dict(w, alpha=w.get("alpha", 0.0) if has[0] else 0.0)
        P = K.pack(view, w, H)[:, 0]
        active = None if zero is None else ~np.asarray(zero, dtype=bool)[None]
        lbx, ubx, lbg, ubg = (a[:, 0] for a in K.bounds(view, st, active))
        solver = c.fresh()                 # made outside the timing (a stateful plugin's)
        t0 = time.perf_counter()
        x, status, word, lam_g, lam_x = K.solve_one(c, P, XP[0], lbx, ubx, lbg, ubg, solver)
        elapsed = time.perf_counter() - t0
        sigma = batch.sigma[0]
        forces = None
        if status in ("optimal", "inaccurate") and np.all(np.isfinite(x)):
            forces = stance.fixed_forces()
            forces[batch.free_index[0]] = x.reshape(-1, 3) * sigma
        obj = float(c.objective(x, P, XP[0])) * sigma ** 2 if forces is not None else float("nan")
        msg = "" if status == "optimal" else f"{name} returned {word!r}"
        return RawResult(forces, status, obj, name, elapsed, msg,
                         extras={"solver_status": word, "lam_g": lam_g, "lam_x": lam_x})

    # ------------------------------------------------------------------ a batch

    @casadi_locked
    def batch(self, batch, options) -> BatchResult:
        """The batch in one ``Function.map`` call; rows whose KKT conditions do not hold at the
        answer are handed to the per-stance path (``fallback``)."""
        st, w, view, c, name, H = self._setup(batch, self.batch_solver, options)
        B, m = batch.B, batch.m
        XP, has = _previous(batch)
        X = K.pack(view, dict(w, alpha=np.where(has, w.get("alpha", 0.0), 0.0)), H)
        lbx, ubx, lbg, ubg = K.bounds(view, st)
        try:
            with K.quiet(c):
                x, lam_g, lam_x, stat, rows, obj = (np.asarray(a) for a in
                                                    c.mapped(B)(X, XP.T, lbx, ubx, lbg, ubg))
        except RuntimeError:        # a plugin that throws on one stance (qpOASES at μ ≈ 1e9):
            return BatchResult.empty(batch, name)   # every row to the per-stance path, which
            #                                         reads each stance's own status
        ok = K.certify(stat, rows, x, lam_g, lam_x, lbx, ubx, lbg, ubg)
        out = BatchResult.empty(batch, name)
        forces = x.T.reshape(B, m, 3) * batch.sigma[:, None, None]
        out.forces[ok] = forces[ok]
        out.status[ok] = "optimal"
        obj = obj.ravel() * batch.sigma ** 2
        out.objective[ok] = obj[ok]
        out.certified = f"{name} (KKT conditions checked)"
        return out

    # ------------------------------------------------------------------ derivatives

    def program(self, stance, options):
        """The method's statement at ``stance`` as a :class:`forcealloc.sensitivity.Program`:
        the very expressions the solvers see (:func:`._casadi._expressions`), with the
        parameter blocks that θ moves — free contacts' positions, μ, the reduced load
        W̃ = W + A_fixed G_fixed, the previous forces, the normal bounds — replaced by θ's
        symbols and x = G/σ by the physical forces (σ held at its value: every objective
        here is invariant under the scaling, so the minimiser and σ²·objective do not depend
        on it).  Rows are multiplied by σ (newtons for the linear ones)."""
        import casadi as ca

        from forcealloc.sensitivity import Program, reduced_load, symbols

        batch = group([stance])[0]
        st, w, view = self.statement(options), self.weights(options), self._view(batch)
        H = self.hessian(batch, options) if self.hessian else None
        XP, has = _previous(batch)
        w = dict(w, alpha=w.get("alpha", 0.0) if has[0] else 0.0)
        P0 = K.pack(view, w, H)[:, 0]
        lbx, ubx, lbg, ubg = (a[:, 0] for a in K.bounds(view, st))
        m, torque_row = view.m, tuple(view.torque_row)
        x, P, xp, f, g = K._expressions(st, m, torque_row)
        sigma = float(batch.sigma[0])
        free = list(stance.free)
        theta, theta_vec = symbols(stance.n)
        G = ca.SX.sym("G", 3 * m)
        Wt = reduced_load(stance, theta)
        lay = K._layout(m, len(torque_row))
        Pe = ca.SX(ca.DM(P0))

        def put(name, expr):
            s0, n0 = lay[name]
            Pe[s0:s0 + n0] = expr

        put("p", ca.vertcat(*[theta["positions"][i, :].T for i in free]))
        put("mu", ca.vertcat(*[theta["mu"][i] for i in free]))
        put("w", Wt / sigma)
        prev = (ca.vertcat(*[theta["previous"][i, :].T for i in free]) / sigma if has[0]
                else ca.DM(XP[0]))
        gs = ca.substitute([f, g], [x, P, xp], [G / sigma, Pe, prev])
        f_phys, g_phys = sigma ** 2 * gs[0], gs[1]
        nf = K.friction_rows(st)
        lo_e, hi_e = [ca.SX(ca.DM(lbg))[j] for j in range(len(lbg))], \
            [ca.SX(ca.DM(ubg))[j] for j in range(len(ubg))]
        kind_of = []
        for k, i in enumerate(free):
            c = stance.contacts[i]
            name = c.name or f"c{i}"
            kind_of += [("friction", name)] * nf + [("normal", name)]
            j = k * (nf + 1) + nf                                     # the normal row
            if math.isfinite(c.fz_min) and (not (nf and st.friction.casadi_nonneg_normal)
                                            or c.fz_min > 0):
                lo_e[j] = theta["fz_min"][i] / sigma
            if math.isfinite(c.fz_max):
                hi_e[j] = theta["fz_max"][i] / sigma
        kind_of += [("torque", stance.contacts[free[c]].name or f"c{free[c]}") for c in torque_row]
        if st.equilibrium == "exact":
            kind_of += [("equilibrium", "")] * 6
            base = len(lbg) - 6
            for r in range(6):
                lo_e[base + r] = hi_e[base + r] = -Wt[r] / sigma
        eq, rows, kinds = [], [], []
        for j, (fam, name) in enumerate(kind_of):
            gj = g_phys[j]
            if lbg[j] == ubg[j]:
                eq.append(sigma * (gj - lo_e[j]))
                continue
            shape = "cone" if fam == "friction" and st.friction.curved else "linear"
            if math.isfinite(lbg[j]):
                rows.append(sigma * (lo_e[j] - gj))
                kinds.append(("normal_min" if fam == "normal" else fam, name, shape))
            if math.isfinite(ubg[j]):
                rows.append(sigma * (gj - hi_e[j]))
                kinds.append(("normal_max" if fam == "normal" else fam, name, shape))
        return Program(x=G, f=f_phys, eq=ca.vertcat(*eq) if eq else ca.SX(0, 1),
                       rows=ca.vertcat(*rows) if rows else ca.SX(0, 1), kinds=kinds, free=free,
                       theta=theta, theta_vec=theta_vec,
                       apex=st.friction if nf and st.friction.conic else None)

    # ------------------------------------------------------------------ C code

    @casadi_locked
    def codegen(self, contacts: int, directory, name: str | None, options, solver: str,
                q=None):
        """C source of the method for ``contacts`` free contacts (:func:`forcealloc.codegen`)."""
        st = self.statement(options)
        w = self.weights(options)
        name = name or f"forcealloc_{self.name}_{contacts}"
        f = K.codegen_function(st, contacts, w, name, solver, q)
        return K.write_c(f, directory, name)

    # ------------------------------------------------------------------ a chained cycle

    @casadi_locked
    def batch_chain(self, groups, support, contact_leg, options) -> list[BatchResult]:
        """Every sample of a chained cycle in one ``Function.mapaccum`` call over slots = legs:
        legs not free at a sample (swinging, or fixed — their force is in the load) are slots
        fixed at zero; each sample's G_prev is the previous sample's leg forces (fixed ones
        included, swinging legs zero), the first sample has none."""
        Tn, L = support.shape
        pos, frames = np.zeros((Tn, L, 3)), np.tile(np.eye(3), (Tn, L, 1, 1))
        mu, lo, hi = np.ones((Tn, L)), np.zeros((Tn, L)), np.full((Tn, L), np.inf)
        load, sigma = np.zeros((Tn, 6)), np.ones(Tn)
        active = np.zeros((Tn, L), dtype=bool)
        fixed = np.zeros((Tn, L, 3))
        legs_of = []
        for grp in groups:
            idx = grp.index
            legs = contact_leg[idx[:, None], grp.free_index]
            legs_of.append(legs)
            r = idx[:, None]
            pos[r, legs], frames[r, legs], mu[r, legs] = grp.positions, grp.frames, grp.mu
            lo[r, legs], hi[r, legs] = grp.fz_min, grp.fz_max
            active[r, legs] = True
            load[idx], sigma[idx] = grp.load, grp.sigma
            if len(grp.fixed_rows):
                k = idx[grp.fixed_rows]
                fixed[k, contact_leg[k, grp.fixed_contacts]] = grp.fixed_values
        padded = _without_torque(Tn, L, pos, frames, mu, lo, hi, load, sigma)
        st = self.statement(options)
        w = self.weights(options)
        c, name = K.compiled(st, L, (), self.batch_solver, self.default, self.solvers,
                             options.get("solver_options"))
        alpha = np.full(Tn, float(w.get("alpha", 0.0)))
        alpha[0] = 0.0                                    # the first sample has no G_prev
        X = K.pack(padded, dict(w, alpha=alpha))
        lbx, ubx, lbg, ubg = K.bounds(padded, st, active)
        act = np.repeat(active, 3, axis=1).T.astype(float)
        try:
            with K.quiet(c):
                run = c.chained(Tn)
                states, x, lam_g, lam_x, stat, rows, obj = (np.asarray(a) for a in run(
                    np.zeros(3 * L), X, lbx, ubx, lbg, ubg, fixed.reshape(Tn, -1).T, act))
        except RuntimeError:        # a plugin that throws: every sample to the per-stance path
            return [BatchResult.empty(grp, name) for grp in groups]
        ok = K.certify(stat, rows, x, lam_g, lam_x, lbx, ubx, lbg, ubg)
        obj = obj.ravel() * sigma ** 2
        F = x.T.reshape(Tn, L, 3) * sigma[:, None, None]
        out = []
        for grp, legs in zip(groups, legs_of):
            idx = grp.index
            res = BatchResult(np.full((grp.B, grp.m, 3), np.nan), np.full(grp.B, FALLBACK, dtype=object),
                              np.full(grp.B, np.nan), name)
            good = ok[idx]
            res.forces[good] = F[idx[:, None], legs][good]
            res.status[good] = "optimal"
            res.objective[good] = obj[idx][good]
            res.certified = f"{name} (KKT conditions checked)"
            out.append(res)
        return out
