# A system of our own with three states and two inputs (tests/test_direct.py): the direct
# method and Algorithm 1 side by side, and the dual gradient against finite differences.
#
# x2 is not actuated directly (B1's middle row is zero) and the disturbance enters mostly
# there; z = [x1; x2; 0.5 u], so the input is penalised.  The delay r(t) is anywhere in
# [0, 0.6] (r1 = 0: one segment), with distributed kernels in exp(tau) and constants.
name: three_state_two_input
delay: {r1: 0, r2: 0.6}
system:
  A1: [[0.2, 1, 0], [0, -0.5, 1], [0.3, 0, -1]]
  A2:
    - ["0.3*exp(tau)", 0, -0.2]
    - [0, -0.2, 0.1]
    - ["0.1*exp(tau)", 0, -0.3]
  B1: [[1, 0], [0, 0], [0, 1]]
  B2:
    - ["0.1*exp(tau)", 0]
    - [0, 0.2]
    - [0, 0]
  D1: [[0.1], [0.5], [0.2]]
  C1: [[1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0]]
  B4: [[0, 0], [0, 0], [0.5, 0], [0, 0.5]]
  D2: [[0], [0], [0], [0]]
supply: {type: l2_gain}
