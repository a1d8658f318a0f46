"""Exact stage derivatives through a lifted nonlinearity (second-order chain rule).

A stage function of the torque OCP calls the engine's torque ``phi(a)`` (a few scalar
arguments: crank angle, crank speed, combustion on) at every RK4 stage. CasADi's symbolic
Hessian differentiates ``phi``'s expression graph once per seed direction, 16 times for the
stage's 16 variables, although ``phi`` has only three arguments; that is most of the stage
Hessian's cost. Here each call ``p_i = phi(a_i)`` is replaced by a symbol while the stage is
built (:class:`Lifting`), and the derivatives are assembled by the chain rule with
``phi``'s own derivatives, each taken once per call:

* ``dP/dz`` by forward recursion: ``dp_i/dz = D_i (da_i/dz + da_i/dP dP/dz)``, with
  ``D_i = dphi/da (a_i)`` (``a_i`` may depend on earlier ``p_j``, as RK4's stages do);
* the adjoint of the calls for a Lagrangian ``L(z, P)``, by backward recursion:
  ``mu_i = dL/dp_i + sum_(j > i) (D_j da_j/dp_i)^T mu_j``;
* the Hessian of ``z -> L(z, P(z))``: ``T^T W T + sum_i At_i^T M_i At_i`` with
  ``T = [I; dP/dz]``, ``W`` the Hessian in ``(z, P)`` of ``L + sum_i mu_i^T D_i a_i`` (``mu``
  and ``D`` held: the curvature of the arguments), ``At_i = da_i/dz + da_i/dP dP/dz`` and
  ``M_i = d^2 (mu_i^T phi)/da^2 (a_i)``.

This is the reduced Hessian of the lifted problem ``min L(z, P) s.t. p_i = phi(a_i(z, P))``;
the tests compare it with CasADi's direct Hessian.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["LiftedDerivatives", "Lifting"]


class Lifting:
    """Stands in for ``phi`` while a stage is built: records each call's argument, returns a
    fresh symbol for its value.

    Parameters
    ----------
    phi
        ``phi(a) -> v``: one dense column input, one dense column output, SX.
    """

    def __init__(self, phi: ca.Function) -> None:
        if phi.n_in() != 1 or phi.n_out() != 1:
            raise ValueError("phi must map one argument vector to one value vector")
        self.phi = phi
        self.na, self.nv = phi.size1_in(0), phi.size1_out(0)
        a = ca.SX.sym("a", self.na)
        mu = ca.SX.sym("mu", self.nv)
        v = phi(a)
        self.jac = ca.Function("phi_jac", [a], [ca.jacobian(v, a)])
        self.hess = ca.Function("phi_hess", [a, mu], [ca.hessian(ca.dot(mu, v), a)[0]])
        self.args: list[ca.SX] = []
        self.syms: list[ca.SX] = []

    def __call__(self, a: ca.SX) -> ca.SX:
        p = ca.SX.sym(f"lift{len(self.syms)}", self.nv)
        self.args.append(ca.vertcat(a))
        self.syms.append(p)
        return p


class LiftedDerivatives:
    """Derivatives with respect to ``z`` of expressions built with a :class:`Lifting`.

    The results are SX expressions in ``z`` and the stage's other symbols; the lifted symbols
    are substituted by the values of ``phi``.
    """

    def __init__(self, z: ca.SX, lift: Lifting) -> None:
        self.z, self.lift = z, lift
        nz, nv = z.numel(), lift.nv
        K = len(lift.syms)
        self.P = ca.vertcat(*lift.syms) if K else ca.SX(0, 1)
        nP = K * nv
        # values of the calls, in call order (a_i depends on z and p_j, j < i only)
        vals: list[ca.SX] = []
        for i, a in enumerate(lift.args):
            ai = ca.substitute([a], lift.syms[:i], vals)[0] if i else a
            vals.append(lift.phi(ai))
        self.Pval = ca.vertcat(*vals) if K else ca.SX(0, 1)
        self.Dsym = [ca.SX.sym(f"D{i}", nv, lift.na) for i in range(K)]
        self.Az = [ca.jacobian(a, z) for a in lift.args]
        self.AP = [ca.jacobian(a, self.P) for a in lift.args]
        # forward recursion for dP/dz (in terms of the held D_i)
        rows: list[ca.SX] = []
        for i in range(K):
            Pz_sofar = ca.vertcat(*rows, ca.SX(nP - i * nv, nz)) if i else ca.SX(nP, nz)
            rows.append(ca.mtimes(self.Dsym[i], self.Az[i] + ca.mtimes(self.AP[i], Pz_sofar)))
        self.Pz = ca.vertcat(*rows) if K else ca.SX(0, nz)
        self.At = [self.Az[i] + ca.mtimes(self.AP[i], self.Pz) for i in range(K)]

    def _values(self, exprs: Sequence[ca.SX]) -> list[ca.SX]:
        """Substitute the held symbols: first ``D_i``, then the lifted ``P``."""
        out = list(exprs)
        D = [ca.densify(self.lift.jac(a)) for a in self.lift.args]
        if self.Dsym:
            out = ca.substitute(out, self.Dsym, D)
            out = ca.substitute(out, [self.P], [self.Pval])
        return out

    def value(self, e: ca.SX) -> ca.SX:
        """``e(z, P(z))``."""
        return self._values([e])[0]

    def jacobian(self, e: ca.SX) -> ca.SX:
        """Total ``de/dz``."""
        return self.value_jacobian(e)[1]

    def value_jacobian(self, e: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``e(z, P(z))`` and its total ``de/dz``, sharing the calls of ``phi``."""
        J = ca.jacobian(e, self.z)
        if self.P.numel():
            J = J + ca.mtimes(ca.jacobian(e, self.P), self.Pz)
        v, J = self._values([e, J])
        return v, J

    def gradient_hessian(self, L: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Total gradient and Hessian of the scalar ``L(z, P)`` with respect to ``z``."""
        z, P, lift = self.z, self.P, self.lift
        K, nv = len(lift.syms), lift.nv
        if K == 0:
            H, g = ca.hessian(L, z)
            return g, H
        gP = ca.gradient(L, P)
        # adjoint of the calls, backward
        mu: list[ca.SX | None] = [None] * K
        for i in reversed(range(K)):
            m = gP[i * nv:(i + 1) * nv]
            for j in range(i + 1, K):
                m = m + ca.mtimes(ca.mtimes(self.Dsym[j], self.AP[j][:, i * nv:(i + 1) * nv]).T,
                                  mu[j])
            mu[i] = m
        musym = [ca.SX.sym(f"mu{i}", nv) for i in range(K)]
        Msym = [ca.SX.sym(f"M{i}", lift.na, lift.na) for i in range(K)]
        aug = L + sum(ca.dot(musym[i], ca.mtimes(self.Dsym[i], lift.args[i])) for i in range(K))
        zP = ca.vertcat(z, P)
        W = ca.hessian(aug, zP)[0]
        nz = z.numel()
        Wzz, WzP, WPP = W[:nz, :nz], W[:nz, nz:], W[nz:, nz:]
        C = ca.mtimes(WzP, self.Pz)
        H = Wzz + C + C.T + ca.mtimes(ca.mtimes(self.Pz.T, WPP), self.Pz)
        for i in range(K):
            H = H + ca.mtimes(ca.mtimes(self.At[i].T, Msym[i]), self.At[i])
        g = ca.gradient(L, z) + ca.mtimes(self.Pz.T, gP)
        # the held symbols in dependency order: M (in mu), mu (in D, z, P), then D and P
        M = [ca.densify(lift.hess(lift.args[i], musym[i])) for i in range(K)]
        H, g = ca.substitute([H, g], Msym, M)
        H, g = ca.substitute([H, g], musym, mu)
        H, g = self._values([H, g])
        return g, H

