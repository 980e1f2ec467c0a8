"""The strong test of Theorem 1: the LMI's quadratic form equals dV/dt - s(z, w).

For a random history x(s) on [-r2, 0], a random delay value r(t) in [r1, r2],
a random w and random P, Q, R, Y, dV/dt is evaluated term by term from the
functional (C.1) by quadrature of the history's derivative (no integration
by parts, no Kronecker identities), and the supply rate (32) from z(t) of (1).
The code's (35) evaluated at chi(t) (24) must agree, up to the two integral
inequalities (C.8)-(C.9), which are computed here in their plain form
(Lemma 5, Lemma 6 with I_n kron g, no commutation matrices).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.lmi.supply import SupplyMatrices
from delaysyn.model import Problem, Supply
from tests.handmade import decomposition_41, fhat_74

N_NODES = 120


def nodes(a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    x, w = leggauss(N_NODES)
    if b <= a:
        return np.zeros(0), np.zeros(0)
    return (b - a) / 2 * x + (b + a) / 2, w * (b - a) / 2


class History:
    """x(s) = sum_k a_k sin(omega_k s + phase_k), with its exact derivative."""

    def __init__(self, rng: np.random.Generator, n: int, k: int = 5) -> None:
        self.a = rng.normal(size=(k, n))
        self.om = rng.uniform(0.5, 6, size=k)
        self.ph = rng.uniform(0, 2 * np.pi, size=k)

    def x(self, s: np.ndarray) -> np.ndarray:  # (len(s), n)
        s = np.atleast_1d(s)
        return np.sin(np.outer(s, self.om) + self.ph) @ self.a

    def dx(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(s)
        return (np.cos(np.outer(s, self.om) + self.ph) * self.om) @ self.a


def random_setup(r1: float, r2: float, seed: int):
    rng = np.random.default_rng(seed)
    n, p, q, m = 2, 1, 1, 2
    coeffs = {
        "A2": rng.normal(size=(n, 7 * n)) * 0.3,
        "B2": rng.normal(size=(n, 7 * p)) * 0.3,
        "C2": rng.normal(size=(m, 7 * n)) * 0.3,
        "B5": rng.normal(size=(m, 7 * p)) * 0.3,
    }
    dec = decomposition_41(r1, r2, coeffs)
    pb = Problem(
        name="random",
        r1=r1,
        r2=r2,
        n=n,
        p=p,
        q=q,
        m=m,
        A1=rng.normal(size=(n, n)),
        B1=rng.normal(size=(n, p)),
        C1=rng.normal(size=(m, n)),
        B4=rng.normal(size=(m, p)),
        D1=rng.normal(size=(n, q)),
        D2=rng.normal(size=(m, q)),
        kernels={},
        supply=Supply("general"),
        K=rng.normal(size=(p, n)),
    )
    return rng, pb, dec, coeffs


def kernel(coef: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """coef (fhat(t) kron I_k) for each t: shape (len(t), rows, k)."""
    F = fhat_74(t)  # (7, N)
    return np.einsum("rjk,jN->Nrk", coef.reshape(coef.shape[0], 7, k), F)


def integral(fun, a: float, b: float) -> np.ndarray:
    t, w = nodes(a, b)
    if t.size == 0:
        return 0.0
    vals = fun(t)
    return np.tensordot(w, vals, axes=(0, 0))


@pytest.mark.parametrize(
    "r1, r2",
    [(0.98, 1.25), (0.0, 0.6), (0.9, 0.9), (0.3, 1.4)],
    ids=["general", "r1=0", "r1=r2", "wide"],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quadratic_form_equals_dV_minus_supply(r1: float, r2: float, seed: int) -> None:
    rng, pb, dec, coeffs = random_setup(r1, r2, seed)
    cl = closed_loop(pb, dec)
    lay = cl.layout
    n, K = pb.n, pb.K
    hist = History(rng, n)
    rho_t = rng.uniform(r1, r2)  # r(t)
    w = rng.normal(size=pb.q)

    def kern(name: str, t: np.ndarray) -> np.ndarray:
        k = n if name in ("A2", "C2") else pb.p
        return kernel(coeffs[name], t, k)

    # ---- the system (1) at time t = 0 -------------------------------------------------
    def rhs_int(xname: str, uname: str):
        return lambda t: np.einsum("Nrk,Nk->Nr", kern(xname, t) + kern(uname, t) @ K, hist.x(t))

    x0 = hist.x(0.0)[0]
    xdot0 = (pb.A1 + pb.B1 @ K) @ x0 + integral(rhs_int("A2", "B2"), -rho_t, 0.0) + pb.D1 @ w
    z = (pb.C1 + pb.B4 @ K) @ x0 + integral(rhs_int("C2", "B5"), -rho_t, 0.0) + pb.D2 @ w

    # ---- random decision matrices and supply rate --------------------------------------
    def rsym(k: int) -> np.ndarray:
        X = rng.normal(size=(k, k))
        return X + X.T

    vals = {"P": rsym(n + cl.rho)}
    if lay.has_near:
        A1r = rng.normal(size=(n, n))
        vals.update(Q1=rsym(n), R1=A1r @ A1r.T)
    if lay.has_far:
        L = rng.normal(size=(2 * n, 2 * n))
        blk = L @ L.T
        # [R2 Y; Y' R2] >= 0: R2 = (B11 + B22)/2 + ||B|| I, Y = B12 for a PSD B
        vals.update(Q2=rsym(n), Y=blk[:n, n:])
        vals["R2"] = (blk[:n, :n] + blk[n:, n:]) / 2 + np.linalg.eigvalsh(blk).max() * np.eye(n)
    v = th1.variables_from(vals)
    m, q = pb.m, pb.q
    A = rng.normal(size=(m, m))
    J = SupplyMatrices(
        -(A @ A.T + np.eye(m)), rng.normal(size=(m, m)), rng.normal(size=(m, q)), rsym(q), m, q
    )

    # ---- dV/dt from (C.1), term by term ------------------------------------------------
    def T_f(sf):
        return lambda t: (sf.T @ sf.E @ fhat_74(t)).T  # (N, d)

    eta = [x0]
    eta_dot = [xdot0]
    for sf, a, b in ((cl.near, -r1, 0.0), (cl.far, -r2, -r1)):
        if sf is None:
            continue
        eta.append(
            integral(
                lambda t, sf=sf: np.einsum("Nd,Nk->Ndk", T_f(sf)(t), hist.x(t)).reshape(len(t), -1), a, b
            )
        )
        eta_dot.append(
            integral(
                lambda t, sf=sf: np.einsum("Nd,Nk->Ndk", T_f(sf)(t), hist.dx(t)).reshape(len(t), -1), a, b
            )
        )
    eta, eta_dot = np.concatenate(eta), np.concatenate(eta_dot)
    Vdot = 2 * eta @ vals["P"] @ eta_dot

    def quad_term(W0, W1, a, b, shift):
        """d/dt int_a^b x'(t+tau) [W0 + (tau + shift) W1] x(t+tau) dtau = int 2 x' W xdot."""
        return integral(
            lambda t: (
                2 * np.einsum("Ni,Nij,Nj->N", hist.x(t), W0 + (t + shift)[:, None, None] * W1, hist.dx(t))
            ),
            a,
            b,
        )

    bound_gap = 0.0
    if lay.has_near:
        Vdot += quad_term(vals["Q1"], vals["R1"], -r1, 0.0, r1)
    if lay.has_far:
        Vdot += quad_term(vals["Q2"], vals["R2"], -r2, -r1, r2)
    s_zw = z @ J.Jt.T @ np.linalg.solve(J.J1, J.Jt @ z) + 2 * z @ J.J2 @ w + w @ J.J3 @ w
    exact = Vdot - s_zw

    # ---- chi(t) (24) and the plain integral inequalities ------------------------------
    def gfun(sf):
        Sp = np.linalg.pinv(sf.S)
        return lambda t: (Sp @ fhat_74(t)).T  # (N, s)

    def xi(sf, a, b, order):  # order "gx": g kron x (chi), "xg": x kron g (Lemma 6)
        g = gfun(sf)
        spec = "Ns,Nk->Nsk" if order == "gx" else "Ns,Nk->Nks"
        return integral(lambda t: np.einsum(spec, g(t), hist.x(t)).reshape(len(t), -1), a, b)

    chi = {"x1": hist.x(-r1)[0], "x2": hist.x(-r2)[0], "x0": x0, "w": w}
    if lay.has_near:
        chi["xi1"] = xi(cl.near, -r1, 0.0, "gx")
        R1 = vals["R1"]
        bound_gap += chi["xi1"] @ np.kron(np.eye(cl.near.s), R1) @ chi["xi1"]
        bound_gap -= integral(lambda t: np.einsum("Ni,ij,Nj->N", hist.x(t), R1, hist.x(t)), -r1, 0.0)
    if lay.has_far:
        chi["xi2"] = xi(cl.far, -rho_t, -r1, "gx")
        chi["xi3"] = xi(cl.far, -r2, -rho_t, "gx")
        zeta = np.concatenate([xi(cl.far, -rho_t, -r1, "xg"), xi(cl.far, -r2, -rho_t, "xg")])
        Rb = np.block([[vals["R2"], vals["Y"]], [vals["Y"].T, vals["R2"]]])
        lemma6 = zeta @ np.kron(Rb, np.eye(cl.far.s)) @ zeta
        integral_R2 = integral(lambda t: np.einsum("Ni,ij,Nj->N", hist.x(t), vals["R2"], hist.x(t)), -r2, -r1)
        assert integral_R2 >= lemma6 - 1e-9 * abs(integral_R2)  # Lemma 6 holds
        bound_gap += lemma6 - integral_R2
    chi_full = np.zeros(lay.size)
    for s, val in chi.items():
        if lay.dim(s):
            chi_full[lay.slot(s)] = val
    chi_red = np.concatenate([chi[s] for s in lay.reduced_slots])
    np.testing.assert_allclose(lay.T @ chi_red, chi_full, atol=1e-12)  # the merge is physical

    # ---- the code's (35) at [chi_red; zeta*] ------------------------------------------
    L35 = th1.lmi_35(cl, K, v, J)
    Sigma_chi = cl.z(K) @ chi_full
    np.testing.assert_allclose(Sigma_chi, z, rtol=1e-8, atol=1e-8)  # Gram null directions dropped
    zstar = -np.linalg.solve(J.J1, J.Jt @ Sigma_chi)
    vec = np.concatenate([chi_red, zstar])
    form = vec @ L35 @ vec
    np.testing.assert_allclose(form + bound_gap, exact, rtol=1e-8, atol=1e-8 * np.abs(Vdot))

    if lay.merged:
        # The printed convention (24)-(25) deletes the merged slot instead: the identity then fails
        # for r1 = 0 (the x(t - r1) terms are lost); for r1 = r2 the deleted slot carries nothing.
        T_del = lay.T.copy()
        for merged in lay.merged:
            T_del[lay.slot(merged), :] = 0.0
        psi_full = th1.psi(cl, K, v, J)
        deleted = chi_red @ (T_del.T @ psi_full @ T_del) @ chi_red
        kept = chi_red @ (lay.T.T @ psi_full @ lay.T) @ chi_red
        if lay.case == "r1=0":
            assert abs(deleted - kept) > 1e-3 * abs(kept)
        else:
            np.testing.assert_allclose(deleted, kept, rtol=1e-10)


def test_commutation_matrix_definition() -> None:
    rng = np.random.default_rng(3)
    a, b = 3, 4
    x, g = rng.normal(size=a), rng.normal(size=b)
    Kc = th1.commutation(a, b)
    np.testing.assert_allclose(Kc @ np.kron(x, g), np.kron(g, x))
    # it is the paper's K_(b,a): K_(b,a) vec(B) = vec(B') for B of size b x a
    B = rng.normal(size=(b, a))
    np.testing.assert_allclose(Kc @ B.reshape(-1, order="F"), B.T.reshape(-1, order="F"))
