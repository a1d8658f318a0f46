"""A stage-wise NLP with exact derivatives assembled from its stages, for IPOPT and fatrop.

Independent of the torque OCP (:mod:`hevopt.ocp.transcription` gives it its stage functions):
an NLP over ``N`` intervals whose stage functions are SX, derived once per stage and evaluated
for all stages with ``map`` on ``$HEVOPT_THREADS`` threads (default: the machine's cores, at
most 4); the Jacobian and the (block-diagonal) Hessian of the Lagrangian are assembled from
the stage blocks and handed to the solver through its function cache, so neither IPOPT nor
fatrop differentiates the whole NLP. The stage derivatives go through the stage's
nonlinearity by the chain rule (:mod:`hevopt.lifted`); the stage functions may be compiled to
C (:mod:`hevopt.jitcache`). Also here: IPOPT's one-line-per-iteration display
(:class:`Progress`) and the thread count of the BLAS behind MUMPS
(:func:`single_thread_blas`).
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .jitcache import compile_functions
from .lifted import LiftedDerivatives, Lifting

__all__ = ["CASADI_OPENBLAS", "Progress", "StageNLP", "single_thread_blas"]


def _threads() -> int:
    """``$HEVOPT_THREADS`` if it is a positive integer, else the machine's cores (at most 4)."""
    try:
        return max(1, int(os.environ["HEVOPT_THREADS"]))
    except (KeyError, ValueError):
        return min(os.cpu_count() or 1, 4)


_PAR = ("thread", _threads())
"""How the stage functions are mapped over the intervals (CasADi ``map`` with threads)."""


class StageNLP:
    """An NLP over ``N`` intervals: ``z_k = [x_k, v_k]`` (state, interval variables), ``x_N``.

    ``stage(z, pg, q) -> (x_next, c, l, r)`` and ``term(x, pg) -> (c_N, l_N)`` are SX
    functions; ``q`` are per-interval parameters (a column per interval) and ``r`` residuals
    whose ``r^T r / 2`` is the quadratic part of ``l``. Constraints are ordered
    ``[x_1 - F(z_0), c_0, x_2 - F(z_1), c_1, ..., c_N]``, the structure fatrop expects. The
    first derivatives are those of the stage functions, assembled blockwise; the Hessian of the
    Lagrangian is exact (``hessian="exact"``) or the Gauss-Newton ``J_r^T J_r``
    (``"gauss-newton"``, which leaves out the curvature of the dynamics and constraints).
    ``stage`` takes a fourth argument, the function ``phi`` it calls for its nonlinearity (the
    engine torque); with ``lifted`` the stage Jacobian and Hessian are assembled by the chain
    rule through those calls (:mod:`hevopt.lifted`), else CasADi differentiates through them.
    """

    def __init__(self, nx: int, nv: int, npg: int, nq: int, N: int,
                 stage: Callable[..., tuple[ca.SX, ca.SX, ca.SX, ca.SX]],
                 term: Callable[..., tuple[ca.SX, ca.SX]], phi: ca.Function,
                 hessian: str = "exact", jit: bool = False, lifted: bool = True) -> None:
        self.nx, self.nv, self.N, self.npg, self.nq = nx, nv, N, npg, nq
        nz = nx + nv
        self.nz = nz
        z = ca.SX.sym("z", nz)
        xN = ca.SX.sym("xN", nx)
        pg = ca.SX.sym("pg", npg)
        q = ca.SX.sym("q", nq)
        xn, c, l, r = stage(z, pg, q, phi)
        cN, lN = term(xN, pg)
        self.nc, self.ncN = c.numel(), cN.numel()
        lam_f = ca.SX.sym("lam_f")
        lam = ca.SX.sym("lam", nx + self.nc)
        lamN = ca.SX.sym("lamN", self.ncN)
        gk = ca.vertcat(-xn, c)
        lag = lam_f * l + ca.dot(lam, gk)
        grad_l = ca.gradient(l, z)  # reverse mode on the direct graph: cheaper than lifted
        if lifted:
            # derivatives through phi by the chain rule, phi's taken once per call
            lift = Lifting(phi)
            xn_l, c_l, l_l, r_l = stage(z, pg, q, lift)
            d = LiftedDerivatives(z, lift)
            gk_l = ca.vertcat(-xn_l, c_l)
            gk_val, J = d.value_jacobian(gk_l)
            if hessian == "exact":
                grad_lag, H = d.gradient_hessian(lam_f * l_l + ca.dot(lam, gk_l))
            else:
                Jr = d.jacobian(r_l)
                H = lam_f * ca.mtimes(Jr.T, Jr)
                grad_lag = lam_f * grad_l + ca.mtimes(J.T, lam)
        else:
            gk_val, J = gk, ca.jacobian(gk, z)
            grad_lag = ca.gradient(lag, z)
            if hessian == "exact":
                H = ca.hessian(lag, z)[0]
            else:
                Jr = ca.jacobian(r, z)
                H = lam_f * ca.mtimes(Jr.T, Jr)
        Hu = ca.triu(H)
        JN = ca.jacobian(cN, xN)
        lagN = lam_f * lN + ca.dot(lamN, cN)
        HN = ca.hessian(lagN, xN)[0]
        HNu = ca.triu(HN)
        self.J_sp, self.H_sp, self.Hu_sp = J.sparsity(), H.sparsity(), Hu.sparsity()
        self.JN_sp, self.HN_sp, self.HNu_sp = JN.sparsity(), HN.sparsity(), HNu.sparsity()
        self.f_eval = ca.Function("stage_eval", [z, pg, q], [xn, c, l])
        self.f_grad = ca.Function("stage_grad", [z, pg, q], [l, grad_l])
        # the Jacobian's function returns the constraint values too (IPOPT asks for both at
        # once) and the gradient's the objective: one stage evaluation less per call each
        self.f_jac = ca.Function("stage_jac", [z, pg, q], [gk_val, J.nz[:]])
        self.f_hess = ca.Function("stage_hess", [z, pg, q, lam_f, lam],
                                  [H.nz[:], Hu.nz[:], grad_lag])
        self.t_eval = ca.Function("term_eval", [xN, pg], [cN, lN])
        self.t_grad = ca.Function("term_grad", [xN, pg], [lN, ca.gradient(lN, xN)])
        self.t_jac = ca.Function("term_jac", [xN, pg], [JN.nz[:]])
        self.t_hess = ca.Function("term_hess", [xN, pg, lam_f, lamN],
                                  [HN.nz[:], HNu.nz[:], ca.gradient(lagN, xN)])
        self._problems: dict[str, tuple[dict[str, ca.MX], dict[str, Any]]] = {}
        self.jit_info = "off"
        self.f_eval_fast = self.f_eval
        if jit:
            fs, self.jit_info = compile_functions([self.f_eval, self.f_grad, self.f_jac,
                                                   self.f_hess])
            self.f_eval_fast, self.f_grad, self.f_jac, self.f_hess = fs

    @property
    def n_var(self) -> int:
        return self.N * self.nz + self.nx

    @property
    def n_con(self) -> int:
        return self.N * (self.nx + self.nc) + self.ncN

    def _block_diag(self, sp: ca.Sparsity, spN: ca.Sparsity, vals: ca.MX, valN: ca.MX
                    ) -> ca.MX:
        N, nz, n = self.N, self.nz, self.n_var
        r, c = (np.array(a, dtype=np.int64) for a in sp.get_triplet())
        rN, cN = (np.array(a, dtype=np.int64) for a in spN.get_triplet())
        off = (np.arange(N, dtype=np.int64) * nz)[:, None]
        rows = np.concatenate([(r[None, :] + off).ravel(), rN + N * nz])
        cols = np.concatenate([(c[None, :] + off).ravel(), cN + N * nz])
        s = ca.Sparsity.triplet(n, n, rows.tolist(), cols.tolist())
        if s.nnz() != rows.size:
            raise RuntimeError("overlapping Hessian blocks")
        perm = np.lexsort((rows, cols))
        return ca.MX(s, ca.vertcat(ca.vec(vals), valN)[perm.tolist()])

    def nlp(self, solver: str, opts: Mapping[str, Any]) -> ca.Function:
        """An ``nlpsol`` for this NLP; parameters ``p = [pg, vec(Q)]``.

        The NLP's functions are built once per solver plugin and shared by every ``nlpsol``
        made here (a warm start's options make another): each set took 6 MB at N = 1000.
        """
        if solver not in self._problems:
            self._problems[solver] = self._problem(solver)
        nlp, extra = self._problems[solver]
        o = dict(opts)
        # the parameters' multipliers are never read; CasADi would compute them after every
        # solve by reverse AD through the stage functions on its virtual machine: 0.1 s a
        # call at N = 1000, a quarter of a two-iteration warm re-solve (docs/speed.md)
        o.setdefault("calc_lam_p", False)
        o.update(extra)
        return ca.nlpsol("torque_ocp", solver, nlp, o)

    def _problem(self, solver: str) -> tuple[dict[str, ca.MX], dict[str, Any]]:
        """The NLP's expressions and the options that hand ``solver`` its functions."""
        N, nx, nz, nc = self.N, self.nx, self.nz, self.nc
        nrk = nx + nc
        V = ca.MX.sym("V", self.n_var)
        P = ca.MX.sym("P", self.npg + self.nq * N)
        pg = P[: self.npg]
        Q = ca.reshape(P[self.npg:], self.nq, N)
        Z = ca.reshape(V[: N * nz], nz, N)
        XN = V[N * nz:]
        Xnext = ca.horzcat(Z[:nx, 1:], XN)
        def fg(fun: ca.Function) -> tuple[ca.MX, ca.MX]:
            xn, c, l = fun.map(N, *_PAR)(Z, pg, Q)
            cN, lN = self.t_eval(XN, pg)
            return (ca.sum2(l) + lN, ca.vertcat(ca.vec(ca.vertcat(Xnext - xn, c)), cN))

        f, g = fg(self.f_eval)  # the oracle (differentiable: CasADi derives nlp_grad from it)
        f_fast, g_fast = fg(self.f_eval_fast) if self.f_eval_fast is not self.f_eval else (f, g)
        lg, gl = self.f_grad.map(N, *_PAR)(Z, pg, Q)
        lgN, glN = self.t_grad(XN, pg)
        f_of_grad = ca.sum2(lg) + lgN
        grad_f = ca.vertcat(ca.vec(gl), glN)
        # constraint Jacobian: stage blocks, +I on the next state, terminal block
        Jr, Jc = (np.array(a, dtype=np.int64) for a in self.J_sp.get_triplet())
        JNr, JNc = (np.array(a, dtype=np.int64) for a in self.JN_sp.get_triplet())
        k = np.arange(N, dtype=np.int64)[:, None]
        ix = np.arange(nx, dtype=np.int64)[None, :]
        rows = np.concatenate([(Jr[None, :] + k * nrk).ravel(), (ix + k * nrk).ravel(),
                               JNr + N * nrk])
        cols = np.concatenate([(Jc[None, :] + k * nz).ravel(), (ix + (k + 1) * nz).ravel(),
                               JNc + N * nz])
        sp = ca.Sparsity.triplet(self.n_con, self.n_var, rows.tolist(), cols.tolist())
        if sp.nnz() != rows.size:
            raise RuntimeError("overlapping Jacobian entries")
        perm = np.lexsort((rows, cols))
        gkv, jk = self.f_jac.map(N, *_PAR)(Z, pg, Q)
        jv = ca.vertcat(ca.vec(jk), ca.DM.ones(N * nx), self.t_jac(XN, pg))
        jac_g = ca.MX(sp, jv[perm.tolist()])
        gkv = gkv + ca.vertcat(Xnext, ca.MX.zeros(nc, N))
        g_of_jac = ca.vertcat(ca.vec(gkv), self.t_eval(XN, pg)[0])
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_con)
        Lk = ca.reshape(lam_g[: N * nrk], nrk, N)
        LN = lam_g[N * nrk:]
        Hm, Hum, gLm = self.f_hess.map(N, *_PAR)(Z, pg, Q, lam_f, Lk)
        HN, HNu, gLN = self.t_hess(XN, pg, lam_f, LN)
        # gradient of the Lagrangian: the +I of x_(k+1) in each gap-closing constraint
        lam_dyn = Lk[:nx, :]
        shift = ca.vertcat(ca.MX.zeros(nz, 1),
                           ca.vec(ca.vertcat(lam_dyn[:, : N - 1],
                                             ca.MX.zeros(nz - nx, N - 1))),
                           lam_dyn[:, N - 1])
        grad_lag = ca.vertcat(ca.vec(gLm), gLN) + shift
        nlp = {"x": V, "p": P, "f": f, "g": g}
        o: dict[str, Any] = {}
        if solver == "ipopt":
            hess = self._block_diag(self.Hu_sp, self.HNu_sp, Hum, HNu)
            o["cache"] = {
                "nlp_f": ca.Function("nlp_f", [V, P], [f_fast]),
                "nlp_g": ca.Function("nlp_g", [V, P], [g_fast]),
                "nlp_grad_f": ca.Function("nlp_grad_f", [V, P], [f_of_grad, grad_f]),
                "nlp_jac_g": ca.Function("nlp_jac_g", [V, P], [g_of_jac, jac_g]),
                "nlp_hess_l": ca.Function("nlp_hess_l", [V, P, lam_f, lam_g], [hess]),
            }
        elif solver == "fatrop":
            hess = self._block_diag(self.H_sp, self.HN_sp, Hm, HN)
            o["cache"] = {
                "nlp_f": ca.Function("nlp_f", [V, P], [f_fast]),
                "nlp_g": ca.Function("nlp_g", [V, P], [g_fast]),
                "nlp_grad_f": ca.Function("nlp_grad_f", [V, P], [grad_f]),
                "nlp_jac_g": ca.Function("nlp_jac_g", [V, P], [g_of_jac, jac_g]),
                "nlp_hess_l": ca.Function("nlp_hess_l", [V, P, lam_f, lam_g],
                                          [grad_lag, hess]),
            }
            o.update(structure_detection="manual", N=N, nx=[nx] * (N + 1),
                     nu=[self.nv] * N + [0], ng=[nc] * N + [self.ncN])
        else:  # pragma: no cover - guarded by the parser
            raise ValueError(f"unknown solver {solver!r}")
        self.constraint_function = ca.Function("g", [V, P], [g_fast])
        return nlp, o


CASADI_OPENBLAS = Path(ca.__file__).parent / "libcasadi-tp-openblas.so.0"
"""The OpenBLAS that CasADi bundles (MUMPS's BLAS)."""


@functools.lru_cache(maxsize=1)  # once per process: it takes no argument
def single_thread_blas() -> str:
    """Run the OpenBLAS that CasADi bundles for MUMPS on one thread (once); returns a note.

    MUMPS's fronts here are small (the KKT matrix is banded), so BLAS threads only compete
    with the stage functions' threads for the cores: one thread takes about 10 % off an IPOPT
    solve on two cores. ``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS``, when set, are left to
    rule.
    """
    if os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"):
        return "as the environment sets"
    try:
        ctypes.CDLL(str(CASADI_OPENBLAS)).openblas_set_num_threads(1)
    except (OSError, AttributeError):
        return "left as it is (no bundled OpenBLAS found)"
    return "1 thread"


class Progress(ca.Callback):
    """IPOPT iteration callback: iteration, objective and constraint violation, one line each."""

    def __init__(self, name: str, nx: int, ng: int, npar: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.npar = nx, ng, npar
        self.it = 0
        self.bounds: Mapping[str, np.ndarray] = {}
        self.construct(name, {})

    def reset(self, bounds: Mapping[str, np.ndarray]) -> None:
        self.it = 0
        self.bounds = bounds
        print("    iter   objective      constr. viol.", flush=True)

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if n == "lam_p":
            return ca.Sparsity.dense(self.npar)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list[Any]) -> list[Any]:
        f = float(arg[1])
        g = np.array(arg[2]).ravel()
        b = self.bounds
        viol = 0.0
        if b:
            viol = float(max(np.max(np.maximum(g - b["ubg"], b["lbg"] - g), initial=0.0), 0.0))
        print(f"    {self.it:4d}  {f:13.6e}  {viol:11.3e}", flush=True)
        self.it += 1
        return [0]
