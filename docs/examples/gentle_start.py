"""A limit of your own with a Python branch on a number: it cannot be compiled (the compiled step
has no numbers to branch on), so it runs in Python, with a warning, and the result says so."""

import numpy as np

from mobman_pin.control.constraint_stack import Priority, Rows


class GentleStart:
    """|z̈_k| ≤ limit [rad/s²] on the arm's joints during the first ``until`` seconds, nothing after."""

    name, priority = "gentle start", Priority.VELOCITY

    def __init__(self, robot, limit: float, until: float = 0.5) -> None:
        self.arm = np.arange(robot.h - robot.n_arm, robot.h)
        self.limit, self.until = limit, until

    def rows(self, step) -> Rows:
        if float(step.t) > self.until:  # a branch on the time: Python decides, not the step
            return Rows(np.zeros((0, step.tau.size)), np.zeros(0))
        Mi = step.Minv[self.arm]  # z̈_arm = Mi (τ − C − G)
        bias = Mi @ step.CG
        return Rows(np.vstack([Mi, -Mi]), np.concatenate([self.limit + bias, self.limit - bias]))
