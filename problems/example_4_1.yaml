# Example 4.1 of Feng, Nguang & Perruquetti, eq. (72)-(73): stability and
# L2-gain analysis of an open-loop system (no input: B1 = B2 = B4 = B5 = 0,
# so p = 0) with a time-varying distributed delay r(t) in [r1, r2].
# Table 1 of the paper reports min gamma = 0.5511 for [r1, r2] = [0.98, 1.25].
name: example_4_1

delay: {r1: 0.98, r2: 1.25}

system:
  A1: [[0.1, 0], [0, -1]]
  # tilde-A2(tau) on the whole interval [-r2, 0]
  A2:
    - ["0.3*exp(cos(5*tau)) - 0.1*exp(sin(5*tau)) - 0.4", "0.01*exp(cos(5*tau)) - 0.1*exp(sin(5*tau)) + 1"]
    - ["ln(2 - tau) - 1", "0.4 - 0.3*exp(cos(5*tau))"]
  D1: [[0.1], [0.2]]
  C1: [[-0.1, 0.2], [0, 0.1]]
  C2:
    - ["0.2*exp(sin(5*tau)) - 0.11", "0.1 - 0.5*ln(2 - tau)"]
    - ["0.1*exp(sin(5*tau))", "0.14*exp(cos(5*tau)) - 0.2*exp(sin(5*tau))"]
  D2: [[0.12], [0.1]]

# (73): J1 = -gamma I, Jt = I, J2 = 0, J3 = gamma I, gamma minimised.
supply: {type: l2_gain}
