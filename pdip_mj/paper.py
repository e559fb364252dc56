"""Numbers as printed in the paper, to compare against: the model and the controllers are never built from them.

Rows of the printed A that multiply q̈ = [ẍ1, θ̈1, ẍ2, θ̈2], columns [x1 θ1 x2 θ2 ẋ1 θ̇1 ẋ2 θ̇2] (the
printed A has 7 rows, lacking the θ̇2 identity row: ERRATA 7); the printed B's lower block; the printed
Kalman gain L of eq. (25), 8×4; and the Section IV initial states x̄ and x̿.
"""

import numpy as np

__all__ = ["A_ACCEL", "B_ACCEL", "L_KALMAN", "X_BAR", "X_BARBAR"]

A_ACCEL = np.array([
    [-0.21, 0.48, 0.21, -0.085, -0.0013, -0.0013, 0, 0],
    [19.42, 9.7113, -19.42, 7.77, -0.0022, -0.0589, 0, 0],
    [0.21, -0.085, -0.21, 0.48, 0, 0, -0.0013, -0.0013],
    [-19.42, 7.77, 19.42, 9.71, 0, 0, -0.0022, -0.059],
])
B_ACCEL = np.array([[0.8633, 0], [1.4800, 0], [0, 0.8633], [0, 1.4800]])

L_KALMAN = np.array([
    [0.3097, 0.0304, 0.0069, -0.0272],
    [0.0633, 0.4900, -0.0609, -0.0018],
    [0.0069, -0.0272, 0.3097, 0.0304],
    [-0.0609, -0.0018, 0.0633, 0.4900],
    [0.2495, 0.0553, 0.0143, -0.0219],
    [0.8542, 1.7002, -0.8407, 0.0719],
    [0.0143, -0.0219, 0.2495, 0.0553],
    [-0.8407, 0.0719, 0.8542, 1.7002],
])

#: x̄: the easy start of Figs. 2–3 and 6–7.
X_BAR = np.array([0.01, 0, 0.015, 0, 0, 0, 0, 0])
#: x̿: the hard start of Figs. 4–5 and 8–9 (saturates the input).
X_BARBAR = np.array([0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0])
