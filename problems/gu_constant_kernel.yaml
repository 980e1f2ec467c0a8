# Gu's classic example of a distributed delay (Gu, Kharitonov, Chen, "Stability of
# Time-Delay Systems", Birkhauser 2003):
#   x'(t) = A1 x(t) + int_{-r}^0 A2 x(t + tau) dtau,
# exponentially stable exactly for the constant delays r in (0.2, 2.0412847).
# No output: Theorem 1 decides stability only. Outside the interval it is infeasible
# with a verified Farkas certificate (docs/solvers.md). Inside, the automatic basis
# (f = [1]) is not enough: r = 1 and r = 0.2001 certify with `--degree 1`, r = 2.041
# with `--degree 3` (or `--refine`).
name: gu_constant_kernel

delay: {r1: 1.0, r2: 1.0}

system:
  A1: [[0.2, 0], [0.2, 0.1]]
  A2: [[-1, 0], [-1, -1]]
