# The two-mode system of problems/switching_unstable.yaml with a kernel 20 times
# weaker on [-r2, -r1]: r(t) = r1 gives x' = A1 x, r(t) = r2 gives approximately
#   x' = (A1 + (r2 - r1) A2) x = [[-0.1, 1.2], [-4.8, -0.1]] x.
# Every constant delay in [0.02, 0.04] is stable (spectral abscissa <= -0.089) and
# no periodic switching that `delaysyn bound` tries is unstable (monodromy spectral
# radius <= 0.97), but switching r(t) raises the L2 gain from w to z above that of
# every constant delay: the lower bound comes from a time-varying r(t)
# (`delaysyn bound problems/switching_gain.yaml --h 0.005`; docs/bound.md).
name: switching_gain

delay: {r1: 0.02, r2: 0.04}

system:
  A1: [[-0.1, 1], [-5, -0.1]]
  A2:
    near: [[0, 0], [0, 0]]
    far: [[0, 10], [10, 0]]
  D1: [[0], [1]]
  C1: [[1, 0], [0, 1]]
  D2: [[0], [0]]

supply: {type: l2_gain}
