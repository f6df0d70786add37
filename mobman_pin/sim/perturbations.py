"""What lies between a controller and its plant on a real robot: joint friction, encoder noise and
a measurement delay, as a wrapper around any plant (the scenario's ``plant_viscous_friction``,
``plant_coulomb_friction``, ``encoder_noise_q``, ``encoder_noise_dz``, ``measurement_delay``).

- **Friction** acts on every joint (wheels and arm): ``τ_f = −b ż − c sgn(ż)``, computed from the
  plant's true ``ż`` at the start of each control period and held over it, like the torque.
  ``sgn`` is smoothed over :data:`STICTION_BAND` (``ż / max(|ż|, v_s)``), so that a joint at
  rest is not pushed back and forth by a friction it cannot overcome.
- **Noise**: Gaussian, independent at every period, on the measured joint angles ``q[3:]`` and
  rates ``ż`` (the platform pose ``x, y, φ`` comes from localization and is exact), from a seeded
  generator: a run is repeatable.
- **Delay**: the controller gets the measurement of ``measurement_delay`` periods ago (the
  first periods repeat the initial state).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .configs import PlantConfig
from .plant import Plant

__all__ = ["STICTION_BAND", "PerturbedPlant"]

#: The velocity below which Coulomb friction grows linearly to its full value [rad/s].
STICTION_BAND = 1e-3


class PerturbedPlant:
    """A plant as the controller meets it on a real robot (module docstring).

    Args:
        plant: The plant (any :class:`~mobman_pin.sim.plant.Plant`).
        config: The scenario's plant settings (friction, noise, delay, seed).
        rate_map: The actuated joints' rates from ``ż`` (n_act, h), where the friction acts (a
            holonomic base's wheels turn at ``W`` times its twist); ``None``: ``ż`` itself.
    """

    def __init__(self, plant: Plant, config: PlantConfig, rate_map: np.ndarray | None = None) -> None:
        self.plant = plant
        self.rate_map = rate_map
        self.viscous, self.coulomb = config.viscous_friction, config.coulomb_friction
        self.noise_q, self.noise_dz = config.noise_q, config.noise_dz
        self.delay, self.seed = config.delay, config.noise_seed
        self._rng = np.random.default_rng(self.seed)
        self._seen: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.delay + 1)
        inner = getattr(plant, "diagnostics", None)
        if callable(inner):
            self.diagnostics = inner  # what the plant itself reports

    def reset(self, q: np.ndarray, dz: np.ndarray) -> None:
        self.plant.reset(q, dz)
        self._rng = np.random.default_rng(self.seed)
        self._seen.clear()
        self._measure()

    def friction(self, dz: np.ndarray) -> np.ndarray:
        """``τ_f`` (n_act,) [N·m] on each actuated joint at the rates ``dz`` (h,)."""
        v = dz if self.rate_map is None else self.rate_map @ dz
        return -self.viscous * v - self.coulomb * v / np.maximum(np.abs(v), STICTION_BAND)

    def step(self, tau: np.ndarray, dt: float) -> None:
        if self.viscous or self.coulomb:
            tau = tau + self.friction(self.plant.state()[1])
        self.plant.step(tau, dt)
        self._measure()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The measurement the controller gets now (noisy, delayed)."""
        q, dz = self._seen[0]
        return q.copy(), dz.copy()

    def true_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The plant's own state now."""
        return self.plant.state()

    def _measure(self) -> None:
        q, dz = self.plant.state()
        q, dz = np.array(q, dtype=float), np.array(dz, dtype=float)
        if self.noise_q:
            q[3:] += self.noise_q * self._rng.standard_normal(q.size - 3)
        if self.noise_dz:
            dz += self.noise_dz * self._rng.standard_normal(dz.size)
        if len(self._seen) == 0:  # the first periods see the initial state
            for _ in range(self.delay):
                self._seen.append((q, dz))
        self._seen.append((q, dz))
