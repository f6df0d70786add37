"""What every trace of the fast engine shares: the error that refuses a part, the named slots of a
flat vector (:class:`Layout`), and the check that a traced object kept no state in ``self``."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

from ...errors import MobmanError

__all__ = ["Layout", "UntraceableError", "flat", "no_numbers", "refuse_state", "state_of", "symbolic"]


class UntraceableError(MobmanError):
    """A part cannot be traced into the fast engine's symbolic step (the message names it)."""


class Layout:
    """Named slots of a flat vector: symbols when built, NumPy values when packed (column-major)."""

    def __init__(self) -> None:
        self.slots: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.size = 0
        self._symbols: list = []

    def __getstate__(self) -> dict:  # kept on disk: the slots, not the symbols they were built from
        return {**self.__dict__, "_symbols": []}

    def add(self, name: str, shape: tuple[int, ...]) -> Any:
        shape = tuple(int(s) for s in shape)
        if len(shape) > 2:
            raise UntraceableError(f"parameter {name!r} has {len(shape)} dimensions; at most 2 are supported")
        rows, cols = (*shape, 1, 1)[:2]
        self.slots[name] = (self.size, shape)
        self.size += rows * cols
        sym = ca.SX.sym(name.replace(".", "_"), rows, cols)
        self._symbols.append(sym)
        return sym[0, 0] if shape == () else sym

    def vector(self) -> Any:
        """The symbols added, as one column (their column-major entries, in order)."""
        return ca.vertcat(*[ca.vec(s) for s in self._symbols]) if self._symbols else ca.SX(0, 1)

    def pack(self, values: dict[str, Any]) -> np.ndarray:
        out = np.zeros(self.size)
        for name, (off, shape) in self.slots.items():
            v = np.asarray(values[name], dtype=float)
            if v.shape != shape:
                raise MobmanError(
                    f"parameter {name!r} has shape {v.shape}, the compiled step expects {shape}"
                )
            out[off : off + v.size] = v.ravel(order="F")
        return out

    def unpack(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        """The slots of ``vec`` as arrays of their shapes (views; scalars as floats)."""
        cuts = self.__dict__.get("_cuts")
        if cuts is None or len(cuts) != len(self.slots):
            cuts = self.__dict__["_cuts"] = [
                (name, off, off + (math.prod(shape) if shape else 1), shape)
                for name, (off, shape) in self.slots.items()
            ]
        out: dict[str, np.ndarray] = {}
        for name, a, b, shape in cuts:
            if not shape:
                out[name] = float(vec[a])
            elif len(shape) == 1:
                out[name] = vec[a:b]
            else:
                out[name] = vec[a:b].reshape(shape, order="F")
        return out


def symbolic(value: Any) -> bool:
    """Whether ``value`` holds a CasADi expression (itself, in an object array, or in a container)."""
    if isinstance(value, (ca.SX, ca.MX)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == object and any(symbolic(v) for v in value.flat)
    if isinstance(value, (list, tuple, set)):
        return any(symbolic(v) for v in value)
    if isinstance(value, dict):
        return any(symbolic(v) for v in value.values())
    return False


def state_of(part: Any) -> dict[str, Any]:
    """A part's attributes (a shallow copy of its ``__dict__``; containers copied one level)."""
    own = getattr(part, "__dict__", None)
    if own is None:
        return {}
    return {k: (type(v)(v) if isinstance(v, (list, dict, set)) else v) for k, v in own.items()}


def refuse_state(name: str, part: Any, before: dict[str, Any]) -> None:
    """UntraceableError if tracing left a CasADi expression in an attribute of ``part`` (a part
    that keeps state in ``self``: the compiled step would run it once, not at every step). The
    part's attributes are put back as they were first."""
    own = getattr(part, "__dict__", None)
    if own is None:
        return
    kept = sorted(k for k, v in own.items() if symbolic(v) and (k not in before or before[k] is not v))
    kept += sorted(k for k, v in own.items() if isinstance(v, (list, dict, set)) and symbolic(v))
    if not kept:
        return
    for k in list(own):
        if k not in before:
            del own[k]
    own.update(before)
    raise UntraceableError(
        f"the fast engine cannot compile the {name} ({type(part).__name__}): it keeps state in "
        f"self.{kept[0]} (it changed while the step was traced), which the compiled step would not "
        "carry from one step to the next; such a part runs on engine='reference' (docs/extending.md)"
    )


def flat(layout: Layout, items: dict[str, Any]) -> Any:
    parts = []
    for name, value in items.items():
        value = ca.SX(value) if not isinstance(value, ca.SX) else value
        shape = (value.shape[0],) if value.shape[1] == 1 else tuple(value.shape)
        if value.shape == (1, 1):
            shape = ()
        layout.slots[name] = (layout.size, shape)
        layout.size += value.numel()
        parts.append(ca.densify(ca.vec(value)))  # structural zeros would shift the buffer
    return ca.vertcat(*parts)


def _no_float(x: Any) -> float:
    if x.is_constant():
        return float(ca.DM(x))
    raise TypeError(
        "a traced value has no number here (float() of a CasADi expression: a branch on a number, "
        "or a function of floats, cannot be compiled)"
    )


@contextlib.contextmanager
def no_numbers() -> Iterator[None]:
    """While tracing: ``float()`` of a CasADi expression raises instead of giving NaN (CasADi's own
    ``SX.__float__`` returns NaN for a symbol, so a Python branch on it would silently pick one side)."""
    kept = ca.SX.__float__
    ca.SX.__float__ = _no_float
    try:
        yield
    finally:
        ca.SX.__float__ = kept
