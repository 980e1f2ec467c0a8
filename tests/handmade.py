"""Proposition 1 data written by hand from the paper, independent of delaysyn's parser.

Example 4.1: the basis (74) and coefficient matrices (75), in the paper's
ordering fhat = [phi; f].  Used to test Theorem 1 independently of the
automatic decomposition.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial.legendre import leggauss

from delaysyn.model import Decomposition, Problem, Segment, Supply


def fhat_74(t: np.ndarray) -> np.ndarray:
    """fhat = [phi; f] of (74), shape (7, len(t))."""
    t = np.asarray(t, float)
    phi = [np.cos(5 * t) * np.exp(np.sin(5 * t)), np.sin(5 * t) * np.exp(np.cos(5 * t)), 1 / (t - 2)]
    f = [np.ones_like(t), np.exp(np.sin(5 * t)), np.exp(np.cos(5 * t)), np.log(2 - t)]
    return np.array(phi + f)


M_74 = np.array(
    [[0, 0, 0, 0, 0, 0, 0], [5, 0, 0, 0, 0, 0, 0], [0, -5, 0, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0, 0]], float
)
A2_75 = np.array(
    [
        [0, 0, 0, 0, 0, 0, -0.4, 1, -0.1, -0.1, 0.3, 0.01, 0, 0],
        [0, 0, 0, 0, 0, 0, -1, 0.4, 0, 0, 0, -0.3, 1, 0],
    ],
    float,
)
C2_75 = np.array(
    [
        [0, 0, 0, 0, 0, 0, -0.11, 0.1, 0.2, 0, 0, 0, 0, -0.5],
        [0, 0, 0, 0, 0, 0, 0, 0, 0.1, -0.2, 0, 0.14, 0, 0],
    ],
    float,
)

A1_72 = np.array([[0.1, 0], [0, -1.0]])
D1_72 = np.array([[0.1], [0.2]])
C1_72 = np.array([[-0.1, 0.2], [0, 0.1]])
D2_72 = np.array([[0.12], [0.1]])


def gram(fun, a: float, b: float, panels: int = 64, order: int = 20) -> np.ndarray:
    """Composite Gauss-Legendre Gram matrix of the rows of fun(t) on [a, b]."""
    x, w = leggauss(order)
    edges = np.linspace(a, b, panels + 1)
    G = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        t = (hi - lo) / 2 * x + (hi + lo) / 2
        V = fun(t)
        G = G + (V * (w * (hi - lo) / 2)) @ V.T
    return G


def segment(
    name: str, a: float, b: float, fun, M: np.ndarray, coeffs: dict[str, np.ndarray], d: int
) -> Segment:
    G = gram(fun, a, b)
    kappa = G.shape[0]
    delta = kappa - d
    return Segment(
        name=name,
        a=a,
        b=b,
        f=tuple(f"f{i}" for i in range(d)),
        phi=tuple(f"phi{i}" for i in range(delta)),
        M=M,
        coeffs=coeffs,
        G=G,
        F=G[delta:, delta:],
        f_a=fun(np.array([a]))[delta:, 0],
        f_b=fun(np.array([b]))[delta:, 0],
    )


def decomposition_41(
    r1: float, r2: float, coeffs: dict[str, np.ndarray] | None = None, n: int = 2
) -> Decomposition:
    """Example 4.1 on [r1, r2] with the paper's basis (74) and matrices (75) (or other coefficients)."""
    if coeffs is None:
        coeffs = {"A2": A2_75, "B2": np.zeros((2, 0)), "C2": C2_75, "B5": np.zeros((2, 0))}
    near = segment("near", -r1, 0.0, fhat_74, M_74, coeffs, 4) if r1 > 0 else None
    far = segment("far", -r2, -r1, fhat_74, M_74, coeffs, 4) if r2 > r1 else None
    p = coeffs["B2"].shape[1] // 7
    m = coeffs["C2"].shape[0]
    return Decomposition(r1=r1, r2=r2, n=n, p=p, q=1, m=m, near=near, far=far)


def problem_41(r1: float = 0.98, r2: float = 1.25) -> Problem:
    """Example 4.1 (72) as a Problem with no kernels attached (use with decomposition_41)."""
    return Problem(
        name="example_4_1_handmade",
        r1=r1,
        r2=r2,
        n=2,
        p=0,
        q=1,
        m=2,
        A1=A1_72,
        B1=np.zeros((2, 0)),
        C1=C1_72,
        B4=np.zeros((2, 0)),
        D1=D1_72,
        D2=D2_72,
        kernels={},
        supply=Supply("l2_gain"),
        K=np.zeros((0, 2)),
    )
