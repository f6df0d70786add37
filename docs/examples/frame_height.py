"""A limit of your own that asks the model for more than the step holds: a frame kept below a
height (TIAGo's elbow under a shelf), from the frame's pose, Jacobian and drift."""

import numpy as np

from mobman_pin.control.constraint_stack import Priority, Rows


class FrameBelow:
    """z_frame ≤ z_max [m], as a second-order barrier: d = z_max − z, d̈ + 2α ḋ + α² d ≥ 0, with
    z̈ = J_z M⁻¹ (τ − C − G) + drift_z — one row in τ."""

    name, priority = "frame height", Priority.SAFETY

    def __init__(self, frame: str, z_max: float, time_constant: float = 0.1) -> None:
        self.frame, self.z_max, self.alpha = frame, z_max, 1.0 / time_constant

    def rows(self, step) -> Rows:
        f = step.model.frame(self.frame)  # pose, Jacobian (6, h) and drift (6,) at this step
        Jz, a = f.J[2], self.alpha
        row = Jz @ step.Minv  # z̈ = row (τ − C − G) + drift_z
        bound = a * a * (self.z_max - f.p[2]) - 2.0 * a * (Jz @ step.dz) - f.drift[2] + row @ step.CG
        return Rows(row[None, :], np.array([bound]))
