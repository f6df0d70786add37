"""A limit of your own: the platform's yaw acceleration |ω̇| ≤ limit (the paper's differential drive)."""

import numpy as np

from mobman_pin.control.constraint_stack import Priority, Rows


class YawAcceleration:
    """|ω̇| ≤ limit [rad/s²], with ω̇ = r (θ̈_R − θ̈_L) / (2 b) and z̈ = M⁻¹ (τ − C − G): two rows in τ."""

    name, priority = "yaw acceleration", Priority.VELOCITY

    def __init__(self, robot, limit: float) -> None:
        g = robot.geometry
        self.row = np.zeros(robot.h)
        self.row[:2] = g.r / (2 * g.half_track), -g.r / (2 * g.half_track)
        self.limit = limit

    def rows(self, step) -> Rows:
        a = self.row @ step.Minv  # ω̇ = a (τ − C − G)
        bias = a @ step.CG
        return Rows(np.vstack([a, -a]), np.array([self.limit + bias, self.limit - bias]))
