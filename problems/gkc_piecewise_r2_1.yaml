# The piecewise-constant kernel of Gu, Kharitonov and Chen (2003, p. 270) with the constant
# delay r = 2.1 and the kernel's break at -r/2 = -1.05 (see gkc_piecewise_r1_5.yaml). This
# member of the family is unstable (r > 2.0850687: a real characteristic root s = 0.016 > 0),
# so no method can certify it; delaysyn reports `infeasible` with a verified Farkas certificate.
name: gkc_piecewise_r2_1

delay: {r1: 2.1, r2: 2.1}

system:
  A1: [[-1.5, 0], [0.5, -1]]
  A2:
    - ["2*(tau >= -1.05) - (tau < -1.05)", "2.25*(tau >= -1.05)"]
    - [0, "-0.5*(tau >= -1.05) - (tau < -1.05)"]

basis: {degree: 8}
