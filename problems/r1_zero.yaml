# A small system of our own with r1 = 0: the delay r(t) may be anywhere in
# [0, 0.5], down to no delay at all.  With r1 = 0 there is no "near" segment
# [-r1, 0]; the whole kernel lives on [-r2, 0] (the paper's r1 = 0 case,
# handled with empty matrices).  A1 is Hurwitz and the kernel is small: the
# integral of its spectral norm over [-0.5, 0] is 0.16 and the H-infinity norm
# of (sI - A1)^-1 is 1.04, so by the small-gain theorem the system is
# stable for every delay r(t) in [0, 0.5], constant or time-varying.  A
# simulation with constant delays 0, 0.25 and 0.5 decays to 1e-13 by t = 30.
name: r1_zero

delay: {r1: 0, r2: 0.5}

system:
  A1: [[-2, 0.5], [0, -1]]
  A2:
    - ["0.2*exp(tau)", 0]
    - [0.1, "-0.3*cos(tau)"]
  D1: [[0.1], [0.2]]
  C1: [[1, 0], [0, 0.5]]
  D2: [[0.05], [0]]

supply: {type: l2_gain}
