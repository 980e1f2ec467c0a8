"""The residual kernels against the reserve of Lemmas 5 and 6: the last inequality of the proof.

The LMIs model each kernel on ``S g`` and f' on ``M S g``; what they leave out are signals
``nu = int rho(tau) x(t + tau) dtau`` with ``|nu| <= ||rho||_L2 ||x_t||_L2`` (Cauchy-Schwarz), whose
L2 bounds :class:`delaysyn.proof.data.Residuals` gives per segment. With them (docs/derivation.md,
"What a certificate proves")

    dV/dt - s(z, w) <= -(lambda - theta Lam) |chi|^2 + 2 beta |chi| U - (theta lambda_R - gam) U^2

for every ``theta`` in [0, 1], where ``U^2`` is the sum over the segments of ``||x_t||^2``,
``lambda`` the proven lower bound of -(35), ``Lam`` a bound of every Lemma term's norm (the part
``theta`` of each ``int x' R x`` kept as the reserve ``theta lambda_min(R) ||x_t||^2``) and

    beta = |H| |P| (dx + dD) + |P| |D| de + |X| |Zs| dx + (|Sigma| |Jq| + |J2|) dz,
    gam  = 2 |P| de (dx + dD) + |Zs| dx^2 + |Jq| dz^2,

with ``dx, dz, de, dD`` the root sums of squares of the segments' residual bounds of x', z, eta
and d/dt eta, ``H, D, X, Sigma`` the rows of eta, d/dt eta, x' and z, ``Zs`` the x'(t) weight of
the point delays and ``Jq = -Jt' J1^-1 Jt``. The right side is negative definite when
``lambda - theta Lam > 0``, ``theta lambda_R - gam > 0`` and their product exceeds ``beta^2``;
``theta = min(1, lambda / (2 Lam))`` is used. Every step is in ball arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from flint import arb

from delaysyn.proof.data import Residuals


@dataclass(frozen=True)
class Norms:
    """Upper bounds of the norms that couple the residual signals (see the module docstring)."""

    P: float
    H: float
    D: float
    X: float
    Sigma: float
    Zs: float
    Jq: float
    J2: float
    Lam: float  # the largest Lemma term: max over the segments of ||W|| ||R|| (||W|| ||[R2 Y; Y' R2]||)


@dataclass(frozen=True)
class ResidualCheck:
    """The last inequality: its terms and whether it holds."""

    holds: bool
    beta: float
    gam: float
    lam: float
    lam_R: float
    theta: float
    dx: float
    dz: float
    de: float
    dD: float

    @property
    def reason(self) -> str:
        if self.holds:
            return ""
        return (
            f"the kernels the LMIs leave out (L2 bounds x' {self.dx:.1e}, z {self.dz:.1e}, "
            f"eta {self.de:.1e}, d/dt eta {self.dD:.1e}) are not covered: coupling {self.beta:.2e} "
            f"against the reserve of (35) ({self.lam:.2e}) and of R ({self.lam_R:.2e})"
        )


def _rss(values: Sequence[float]) -> float:
    return math.sqrt(math.fsum(v * v for v in values)) * (1 + 1e-15) if values else 0.0


def check(residuals: Sequence[Residuals], norms: Norms, lam: float, lam_R: float) -> ResidualCheck:
    """Whether the residual signals are covered by the proven reserves ``lam`` (of -(35)) and ``lam_R``."""
    dx = _rss([r.x for r in residuals])
    dz = _rss([r.z for r in residuals])
    de = _rss([r.eta for r in residuals])
    dD = _rss([r.deta for r in residuals])
    n = norms
    if dx == dz == de == dD == 0.0:
        return ResidualCheck(lam > 0, 0.0, 0.0, lam, lam_R, 0.0, dx, dz, de, dD)
    A = {k: arb(v) for k, v in vars(n).items()}
    beta = (
        A["H"] * A["P"] * (arb(dx) + arb(dD))
        + A["P"] * A["D"] * arb(de)
        + A["X"] * A["Zs"] * arb(dx)
        + (A["Sigma"] * A["Jq"] + A["J2"]) * arb(dz)
    )
    gam = 2 * A["P"] * arb(de) * (arb(dx) + arb(dD)) + A["Zs"] * arb(dx) ** 2 + A["Jq"] * arb(dz) ** 2
    theta = min(1.0, lam / (2 * n.Lam)) if n.Lam > 0 else 1.0
    left = arb(lam) - arb(theta) * A["Lam"]
    right = arb(theta) * arb(lam_R) - gam
    holds = bool(lam > 0 and left > 0 and right > 0 and left * right > beta**2)
    return ResidualCheck(holds, float(beta.upper()), float(gam.upper()), lam, lam_R, theta, dx, dz, de, dD)
