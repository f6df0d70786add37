"""Exception hierarchy of mobman_pin.

Every error the package raises on purpose derives from :class:`MobmanError`, so a
user can catch everything from this library with one ``except`` clause.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "EngineFallbackWarning",
    "EngineNotice",
    "InfeasibleError",
    "InputError",
    "MobmanError",
    "MobmanWarning",
    "ModelError",
    "SimulationError",
]


class MobmanError(Exception):
    """Root of every exception raised by mobman_pin."""


class ModelError(MobmanError):
    """A robot description cannot be used: missing file, missing joint, wrong root joint."""


class InputError(MobmanError, ValueError):
    """An array argument has the wrong shape, dtype or contains non-finite numbers."""


class ConfigError(MobmanError, ValueError):
    """A scenario, controller or command-line option has an invalid value or name."""


class SimulationError(MobmanError, RuntimeError):
    """A simulation could not go on (for example the state became non-finite).

    Attributes:
        result: The run up to its last finite step, a
            :class:`~mobman_pin.sim.result.SimulationResult` whose scenario's duration is cut to
            it (``None`` when the run stopped before its second step, or the error did not come
            from a run).
    """

    result = None

    @classmethod
    def controller_failed(cls, t: float, exc: BaseException) -> SimulationError:
        """The controller refused the state at ``t`` [s]: ``exc`` is its check's error."""
        hint = " (the state diverged?)" if type(exc).__name__ == "LinAlgError" else ""
        err = cls(f"the controller failed at t = {t:.4f} s: {exc}{hint}")
        err.__cause__ = exc
        return err

    @classmethod
    def plant_failed(cls, t: float, exc: BaseException) -> SimulationError:
        """The plant could not step from ``t`` [s] (its mass matrix singular: ``exc``)."""
        err = cls(
            f"the plant failed at t = {t:.4f} s: {exc} (its mass matrix: the state diverged, or a "
            "mass out of scale, e.g. plant_payload or plant_mass_scale)"
        )
        err.__cause__ = exc
        return err

    @classmethod
    def non_finite_torque(cls, t: float) -> SimulationError:
        """The controller's torque at ``t`` [s] is not finite."""
        return cls(f"the controller's torque became non-finite at t = {t:.4f} s")

    @classmethod
    def non_finite_state(cls, t: float, step: int, steps: int) -> SimulationError:
        """The state at ``t`` [s], after step ``step`` of ``steps``, is not finite."""
        return cls(
            f"the state became non-finite at t = {t:.4f} s (step {step} of {steps}); "
            "try a smaller dt or lower gains"
        )


class InfeasibleError(SimulationError):
    """A torque-limited command has no admissible solution (limits below the bias forces)."""


class MobmanWarning(UserWarning):
    """Root of every warning mobman_pin issues (the command line prints each as one line)."""


class EngineFallbackWarning(MobmanWarning):
    """``engine="fast"`` fell back: to the reference engine (a part it cannot trace), or to the VM
    (the C compiler failed)."""


class EngineNotice(MobmanWarning):
    """``engine="fast"`` ran a run that was not compiled for a reason that passes: a structure
    new to this machine, on the reference (or the VM) while its library compiles; said once per
    structure, and for a sweep, once naming its runs that were not compiled."""
