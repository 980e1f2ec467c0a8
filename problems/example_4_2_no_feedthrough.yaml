# Example 4.2 without the direct feedthrough D2 (see the comment at D2 below).
#
# Example 4.2 of Feng, Nguang & Perruquetti, eq. (76)-(77): dissipative
# state-feedback stabilisation with a time-varying distributed delay
# r(t) in [0.5, 1].  The state kernel tilde-A2 has one formula on
# [-r1, 0] ("near") and another on [-r2, -r1] ("far"); the other kernels
# hold on the whole interval.  Table 3 reports K = [0.6505, -2.6021] with
# min gamma = 0.3498 after 40 iterations of Algorithm 1.
name: example_4_2_no_feedthrough

delay: {r1: 0.5, r2: 1}

system:
  A1: [[-1, -1.9], [0, 0.1]]
  A2:
    near:   # tau in [-r1, 0]
      - ["0.2*cos(exp(tau)) + 0.1*sin(exp(tau))", "0.01*cos(exp(tau)) - 0.1*sin(exp(tau))"]
      - [0, "-0.4*cos(exp(tau))"]
    far:    # tau in [-r2, -r1]
      - ["0.2*cos(exp(tau)) + 0.1*sin(exp(tau)) - 0.2", "0.01*cos(exp(tau)) - 0.1*sin(exp(tau)) + 1"]
      - ["ln(2 - cos(tau)) - 1.2", "1 - 0.4*cos(exp(tau))"]
  B1: [[0], [1]]
  B2:
    - ["0.1*sin(exp(tau)) - 0.1"]
    - ["0.12*cos(exp(tau)) + 0.1"]
  D1: [[0.01], [0.02]]
  C1: [[0.1, 0.15], [0, -0.2]]
  C2:
    - ["0.2*sin(exp(tau)) + 0.1", 0.1]
    - ["-0.2*sin(exp(tau))", "0.3*sin(exp(tau)) - 0.1*cos(exp(tau))"]
  B4: [[0], [0.1]]
  B5:
    - [0]
    - ["0.1 - 0.1*sin(exp(tau))"]
  # D2 = 0 here: with the paper's D2 = [0.1; 0.2] no gain K can give an L2 gain
  # below ||D2|| = sqrt(0.1^2 + 0.2^2) = 0.2236 (the direct feedthrough w -> z),
  # so this variant shows what the distributed-delay dynamics alone cost.
  D2: [[0], [0]]

# (77): J1 = -gamma I, Jt = I, J2 = 0, J3 = gamma I, gamma minimised.
supply: {type: l2_gain}

# Algorithm 1 is initialised by Theorem 2 with alpha_3 = 0.5 and every
# other alpha_i = 0 (Section 4.2).
synthesis:
  alpha: {3: 0.5}
