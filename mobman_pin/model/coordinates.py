"""Between the paper's coordinates and Pinocchio's configuration: ``q = [x, y, φ, angles of the
actuated joints…]`` and Pinocchio's ``q_pin`` (the planar joint ``[x, y, cos φ, sin φ]``, a
continuous joint ``[cos θ, sin θ]``, any other joint its position), by the joints' indices."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = ["ConfigurationMap"]


class ConfigurationMap:
    """``q ↔ q_pin`` for a model's planar root joint and actuated joints (in the order of ``q[3:]``).

    Args:
        model: The Pinocchio model.
        planar_id: Its planar root joint.
        actuated: The actuated joints' ids, in the order of their angles in ``q``.
    """

    def __init__(self, model: pin.Model, planar_id: int, actuated: list[int]) -> None:
        self._pq = model.joints[planar_id].idx_q
        self._nq_pin, self._nq = model.nq, 3 + len(actuated)
        unbounded = [k for k, j in enumerate(actuated) if model.joints[j].nq == 2]
        bounded = [k for k, j in enumerate(actuated) if model.joints[j].nq == 1]
        self._ub_k = 3 + np.array(unbounded, dtype=int)  # positions in q of the cos/sin joints
        self._ub_iq = np.array([model.joints[actuated[k]].idx_q for k in unbounded], dtype=int)
        self._b_k = 3 + np.array(bounded, dtype=int)
        self._b_iq = np.array([model.joints[actuated[k]].idx_q for k in bounded], dtype=int)
        self._ub_any, self._b_any = bool(self._ub_iq.size), bool(self._b_iq.size)
        self._template = pin.neutral(model)

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """``q_pin`` (model.nq,) of the paper's ``q`` (unchecked: the hot path)."""
        qp = self._template.copy()
        p = self._pq
        phi = float(q[2])
        qp[p : p + 4] = q[0], q[1], math.cos(phi), math.sin(phi)
        if self._ub_any:
            ang = q[self._ub_k]
            qp[self._ub_iq] = np.cos(ang)
            qp[self._ub_iq + 1] = np.sin(ang)
        if self._b_any:
            qp[self._b_iq] = q[self._b_k]
        return qp

    def from_pinocchio(self, qp: np.ndarray) -> np.ndarray:
        """The paper's ``q`` of ``q_pin``; angles of continuous joints in (−π, π] (the number of
        turns is not in a Pinocchio configuration)."""
        q = np.zeros(self._nq)
        p = self._pq
        q[:2] = qp[p : p + 2]
        q[2] = np.arctan2(qp[p + 3], qp[p + 2])
        if self._ub_any:
            q[self._ub_k] = np.arctan2(qp[self._ub_iq + 1], qp[self._ub_iq])
        if self._b_any:
            q[self._b_k] = qp[self._b_iq]
        return q
