"""A plant of your own, from Python: analyse a gain, and check it at constant delays.

    x'(t) = [[0, 1], [1, -0.5]] x + int_{-r(t)}^0 [[0, 0], [-0.5 e^tau, 0]] x(t + tau) dtau + B1 u + D1 w
    z = x1,  0.2 <= r(t) <= 0.6

Run: python examples/my_plant.py
"""

import numpy as np

import delaysyn

plant = delaysyn.Problem.from_matrices(
    "my_plant",
    A1=np.array([[0.0, 1.0], [1.0, -0.5]]),
    A2=[[0, 0], ["-0.5*exp(tau)", 0]],  # kernels are formulas in tau
    B1=np.array([[0.0], [1.0]]),
    D1=np.array([[0.0], [1.0]]),
    C1=np.array([[1.0, 0.0]]),
    r1=0.2,
    r2=0.6,
)

# Theorem 1 for a given gain: stable and dissipative for every r(t) in [0.2, 0.6]?
res = delaysyn.analyse(plant, K=np.array([[-10.0, -5.0]]))
print(res)
print(res.summary())

# an independent check at constant delays (spectrum and H-infinity norm, no LMIs)
from delaysyn.verification import verify  # noqa: E402

report = verify(plant, K=res.K, gamma=res.gamma, points=5, interval=False)
print("constant-delay check:", report.verdict)
