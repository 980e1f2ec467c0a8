# A small system of our own with a constant delay: r1 = r2 = 0.8, so
# r(t) = 0.8 for all t.  With r1 = r2 there is no "far" segment
# [-r2, -r1]; the whole kernel lives on [-r1, 0] (the paper's r1 = r2 case,
# handled with empty matrices).  The open loop is stable at r = 0.8 (a
# simulation decays to 1e-13 by t = 30); the input u enters through B1 and
# the distributed kernel B2, so a gain K can also be synthesised.
name: constant_delay

delay: {r1: 0.8, r2: 0.8}

system:
  A1: [[-1.5, 0.3], [0.2, -1]]
  A2:
    - ["0.5*exp(tau)", "-0.2*cos(2*tau)"]
    - [0.1, "-0.4 + 0.2*sin(tau)"]
  B1: [[0], [1]]
  B2:
    - [0]
    - ["0.1*exp(tau)"]
  D1: [[0.2], [0.1]]
  C1: [[1, 0], [0, 1]]
  B4: [[0], [0.1]]
  D2: [[0], [0.1]]

supply: {type: l2_gain}
