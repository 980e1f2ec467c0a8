# The piecewise-constant kernel of Gu, Kharitonov and Chen ("Stability of Time-Delay
# Systems", Birkhauser 2003, p. 270), with a constant delay r and the kernel's break at -r/2:
#   x'(t) = A1 x(t) + int_{-r}^0 A2(tau) x(t + tau) dtau,
#   A2 = [[2, 2.25], [0, -0.5]] on [-r/2, 0] and -I on [-r, -r/2].
# The kernel is written with indicators (comparisons worth 1 or 0), so it has a jump inside
# the segment; the decomposition puts the indicator in phi and the quadrature a breakpoint at it.
# For this family a constant delay r is stable exactly for r < 2.0850687 (a real root crosses
# s = 0). Here r = 1.5 (break at -0.75): certified with Legendre polynomials up to degree 8 in
# f (the automatic basis f = [1] is not enough). gkc_piecewise_r2_1.yaml is the unstable r = 2.1.
name: gkc_piecewise_r1_5

delay: {r1: 1.5, r2: 1.5}

system:
  A1: [[-1.5, 0], [0.5, -1]]
  A2:
    - ["2*(tau >= -0.75) - (tau < -0.75)", "2.25*(tau >= -0.75)"]
    - [0, "-0.5*(tau >= -0.75) - (tau < -0.75)"]

basis: {degree: 8}
