"""How a result's time series are packed in its file: every bit (about half the size of the arrays
deflated as they are), or rounded within a stated bound (about a fifth).

A run's signals are float64 samples of smooth motions at every control step. Deflated as they
are, they shrink by about 10 % (their low mantissa bytes are noise); TIAGo's every-limit 20 s
run is 9.4 MB. Transforms, each exactly invertible, let the compressor see the structure first:

- ``delta2``: each column's 64-bit patterns, read as integers, by their second difference along
  time (wrapping), then the bytes of all samples grouped by significance (byte shuffle, as
  Blosc's): the high bytes of a smooth signal become runs of a few values;
- ``xor``: the bits of an array that a formula of others predicts (``ee_error`` is exactly
  ``ee_desired − ee``; ``tau_unlimited`` is ``tau`` wherever no limit acted; ``t`` is
  ``dt·i``), XOR those of the prediction: zeros where it holds, then ``delta2``;
- ``fixed`` (only when a ``precision`` p is asked for): each column as integer multiples of a
  power of two, ``2^(e − B)`` with ``2^(e−1) < peak ≤ 2^e`` the column's largest magnitude and
  ``B = ⌈log₂ 1/p⌉``, so that every sample comes back within ``p · peak`` of its value (what is
  rounded away is far below anything a run resolves: at p = 1e-9, a nanometre of a metre-scale
  motion). A predicted array is rounded as its residual to the prediction (made from the arrays
  as they come back), then ``delta2``. An array with a non-finite value keeps every bit.

Each packed array is then xz-compressed (LZMA, preset 6). The packed arrays are stored as
``packed/<name>`` (bytes), their shapes and codecs in the ``packing`` JSON entry.
"""

from __future__ import annotations

import json
import lzma
import math
from collections.abc import Callable, Mapping

import numpy as np

from ..errors import InputError

__all__ = ["PACKED", "pack", "unpack"]

#: The prefix of a packed array's entry in the file.
PACKED = "packed/"
#: Arrays shorter than this are stored as they are.
_MIN_SIZE = 64
#: xz preset of the packed arrays (6: xz's default; 20 % smaller than 2 for 3× the time).
_XZ_PRESET = 6

#: Predictions of arrays from others already unpacked: name → (what it needs, formula).
_PREDICTIONS: dict[str, tuple[tuple[str, ...], Callable[..., np.ndarray]]] = {
    "ee_error": (("ee_desired", "ee"), lambda desired, ee: desired - ee),
    "tau_unlimited": (("tau",), lambda tau: tau),
}


def _shuffle(b: np.ndarray) -> np.ndarray:
    """The bytes of the int64 array ``b`` (n, k) grouped by significance: (8, n·k) uint8."""
    return np.ascontiguousarray(b.reshape(-1).view(np.uint8).reshape(-1, 8).T)


def _unshuffle(s: np.ndarray, count: int) -> np.ndarray:
    return np.ascontiguousarray(s.reshape(8, count).T).view(np.int64).reshape(-1)


def _delta2(bits: np.ndarray) -> np.ndarray:
    """Second differences along the first axis of ``bits`` (n, k) int64, wrapping."""
    with np.errstate(over="ignore"):
        d = np.diff(bits, axis=0, prepend=np.zeros((1, bits.shape[1]), np.int64))
        return np.diff(d, axis=0, prepend=np.zeros((1, bits.shape[1]), np.int64))


def _undelta2(d2: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return np.cumsum(np.cumsum(d2, axis=0, dtype=np.int64), axis=0, dtype=np.int64)


def _columns(a: np.ndarray) -> np.ndarray:
    """``a`` as (n, k): its first axis time, the others flattened."""
    return a.reshape(a.shape[0], -1) if a.ndim > 1 else a.reshape(-1, 1)


def _prediction(name: str, done: Mapping[str, np.ndarray], dt: float | None) -> np.ndarray | None:
    """What ``name`` is predicted to be from the arrays ``done`` (``t``: from ``dt``), or ``None``."""
    if name == "t" and dt is not None:
        return dt * np.arange(done["_n"])  # as the loop makes it
    need, formula = _PREDICTIONS.get(name, ((), None))
    if formula is None or any(k not in done for k in need):
        return None
    return formula(*(done[k] for k in need))


def significant_bits(precision: float) -> int:
    """``B`` of a relative ``precision`` p: the bits kept below each column's peak (module docstring).

    Raises:
        InputError: If p is not a number in [2⁻⁵², 1).
    """
    if not (isinstance(precision, (int, float)) and 2.0**-52 <= precision < 1.0):
        raise InputError(f"precision must be a relative bound in [2**-52, 1), got {precision!r}")
    return math.ceil(-math.log2(precision))


def _steps(cols: np.ndarray, bits: int) -> np.ndarray:
    """The exponents ``e − B`` of each column's rounding step (module docstring)."""
    peak = np.abs(cols).max(axis=0)
    e = np.ceil(np.log2(np.where(peak > 0, peak, 1.0)))
    return (e - bits).astype(np.int64)


def pack(
    arrays: Mapping[str, np.ndarray], dt: float | None = None, precision: float | None = None
) -> dict[str, np.ndarray]:
    """The entries of a file holding ``arrays`` (module docstring); ``dt`` predicts ``t``.

    Args:
        precision: None keeps every bit; a relative bound p rounds each float column within
            ``p`` times its largest magnitude.
    """
    bits_kept = None if precision is None else significant_bits(precision)
    out: dict[str, np.ndarray] = {}
    packing: dict[str, dict] = {}
    done: dict[str, np.ndarray] = {"_n": next((a.shape[0] for a in arrays.values() if a.ndim), 0)}
    for name in sorted(arrays, key=lambda k: k in _PREDICTIONS):  # predictions after what they need
        a = arrays[name]
        if a.dtype != np.float64 or a.ndim == 0 or a.size < _MIN_SIZE:
            out[name] = a
            continue
        cols = _columns(np.ascontiguousarray(a))
        predicted = _prediction(name, done, dt)
        if predicted is not None and predicted.shape != a.shape:
            predicted = None
        record: dict = {"shape": list(a.shape), **({"dt": dt} if name == "t" else {})}
        if bits_kept is not None and np.isfinite(a).all():
            residual = cols if predicted is None else cols - _columns(predicted)
            steps = _steps(cols, bits_kept)
            ints = np.rint(np.ldexp(residual, -steps)).astype(np.int64)
            record |= {"codec": "fixed+delta2" if predicted is None else "residual+fixed+delta2"}
            record |= {"steps": steps.tolist(), "precision": precision}
            done[name] = _fixed_values(ints, steps, predicted, a.shape)
        else:
            ints = cols.view(np.int64)
            if predicted is not None:
                ints = ints ^ _columns(np.ascontiguousarray(predicted, dtype=np.float64)).view(np.int64)
            record["codec"] = "delta2" if predicted is None else "xor+delta2"
            done[name] = a
        raw = _shuffle(_delta2(ints))
        out[PACKED + name] = np.frombuffer(lzma.compress(raw.tobytes(), preset=_XZ_PRESET), np.uint8)
        packing[name] = record | {"compression": "xz"}
    out["packing"] = np.array(json.dumps(packing))
    return out


def _fixed_values(ints: np.ndarray, steps: np.ndarray, predicted: np.ndarray | None, shape) -> np.ndarray:
    values = np.ldexp(ints.astype(np.float64), steps)
    if predicted is not None:
        values = values + _columns(predicted)
    return values.reshape(shape)


def unpack(entries: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays of a file's ``entries`` (what :func:`pack` made of them, or stored as they are).

    Raises:
        ValueError: If a packed entry does not fit its record.
    """
    packing = json.loads(str(entries["packing"])) if "packing" in entries else {}
    arrays = {k: v for k, v in entries.items() if not k.startswith(PACKED) and k != "packing"}
    done: dict[str, np.ndarray] = {}
    for name, record in packing.items():
        shape = tuple(record["shape"])
        count = int(np.prod(shape))
        cols = 1 if len(shape) == 1 else count // shape[0]
        stored = entries[PACKED + name]
        if record.get("compression") == "xz":
            try:
                stored = np.frombuffer(lzma.decompress(stored.tobytes()), np.uint8)
            except lzma.LZMAError as exc:
                raise ValueError(f"the packed {name!r} does not decompress: {exc}") from None
        ints = _undelta2(_unshuffle(stored, count).reshape(shape[0], cols))
        codec = record["codec"]
        predicted = None
        if codec.startswith(("xor+", "residual+")):
            done["_n"] = shape[0]
            predicted = _prediction(name, done, record.get("dt"))
            if predicted is None:
                raise ValueError(f"the packed {name!r} needs what it was predicted from")
        if codec in ("fixed+delta2", "residual+fixed+delta2"):
            a = _fixed_values(ints, np.asarray(record["steps"], np.int64), predicted, shape)
        elif codec in ("delta2", "xor+delta2"):
            if predicted is not None:
                ints = ints ^ _columns(np.ascontiguousarray(predicted, dtype=np.float64)).view(np.int64)
            a = ints.view(np.float64).reshape(shape)
        else:
            raise ValueError(f"unknown codec {codec!r} of {name!r}")
        done[name] = arrays[name] = a
    return arrays
