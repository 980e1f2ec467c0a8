# A constant-kernel system from the PIETOOLS example library:
#   x'(t) = A1 x(t) + int_{-r}^0 A2 x(t + tau) dtau + D1 w(t),  z = C1 x.
# Exponentially stable for every constant delay in (0.2000, 2.0413); the H-infinity
# norm at r = 1 is 1.25082. With the paper's automatic basis (f = [1]) Theorem 1 is
# infeasible even at the constant delay r = 1; with Legendre polynomials up to degree
# 2 in f (`--degree 2`, or `--refine`) it certifies gamma = 1.25097.
name: pietools_constant_kernel

delay: {r1: 1.0, r2: 1.0}

system:
  A1: [[0.2, 0], [0.2, 0.1]]
  A2: [[-1, 0], [-1, -1]]
  D1: [[1], [0]]
  C1: [[1, 0]]

supply: {type: l2_gain}
