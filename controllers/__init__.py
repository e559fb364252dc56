"""Controller plug-ins for pdip-mj (filled by the control work: OfMPC, LQR, Kalman observer)."""
