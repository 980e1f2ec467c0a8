# A system of our own that is stable for every constant delay in [r1, r2] but
# unstable under periodic switching of r(t) between r1 and r2 (delaysyn bound).
# It is the classical two-mode example of the switched-systems literature
# (Liberzon, "Switching in Systems and Control", Section 2.1.1) written as a
# distributed delay: the kernel is zero on [-r1, 0] and constant on [-r2, -r1],
#   r(t) = r1:  x' = A1 x                          = [[-0.1, 1], [-5, -0.1]] x,
#   r(t) = r2:  x' = A1 x + int_{-r2}^{-r1} A2 x(t + tau) dtau
#               ~ (A1 + (r2 - r1) A2) x            = [[-0.1, 5], [-1, -0.1]] x,
# two stable foci whose elliptic orbits are elongated along different axes.
# Every constant r in [0.02, 0.04] is stable (spectral abscissa <= -0.0779), but
# switching between r1 and r2 with a period of about 1.4 (half the orbit period)
# pumps energy into the state: the monodromy operator has spectral radius ~3.7
# (`delaysyn bound problems/switching_unstable.yaml --h 0.005`).
name: switching_unstable

delay: {r1: 0.02, r2: 0.04}

system:
  A1: [[-0.1, 1], [-5, -0.1]]
  A2:
    near: [[0, 0], [0, 0]]
    far: [[0, 200], [200, 0]]
  D1: [[0], [1]]
  C1: [[1, 0], [0, 1]]
  D2: [[0], [0]]

supply: {type: l2_gain}
