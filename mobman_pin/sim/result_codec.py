"""How a result's time series are packed in its file: losslessly, about half the size of the
arrays deflated as they are.

A run's signals are float64 samples of smooth motions at every control step. Deflated as they
are, they shrink by about 10 % (their low mantissa bytes are noise); TIAGo's every-limit 20 s
run is 9.4 MB. Two transforms of the bits, both exactly invertible, let the deflate of the
``.npz`` see the structure first:

- ``delta2``: each column's 64-bit patterns, read as integers, by their second difference along
  time (wrapping), then the bytes of all samples grouped by significance (byte shuffle, as
  Blosc's): the high bytes of a smooth signal become runs of a few values;
- ``xor``: the bits of an array that a formula of others predicts (``ee_error`` is exactly
  ``ee_desired − ee``; ``tau_unlimited`` is ``tau`` wherever no limit acted; ``t`` is
  ``dt·i``), XOR those of the prediction: zeros where it holds, then ``delta2``.

The same run packs to 4.3 MB (2.2×) in 0.3 s, and unpacks to the same bits (``load`` of a file
of formats 1 and 2, whose arrays are stored as they are, is unchanged). A packed array is
stored as ``packed/<name>`` (bytes), its shape and codec in the ``packing`` JSON entry.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping

import numpy as np

__all__ = ["PACKED", "pack", "unpack"]

#: The prefix of a packed array's entry in the file.
PACKED = "packed/"
#: Arrays shorter than this are stored as they are.
_MIN_SIZE = 64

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


def pack(arrays: Mapping[str, np.ndarray], dt: float | None = None) -> dict[str, np.ndarray]:
    """The entries of a file holding ``arrays`` (module docstring); ``dt`` predicts ``t``."""
    out: dict[str, np.ndarray] = {}
    packing: dict[str, dict] = {}
    done: dict[str, np.ndarray] = {"_n": next((a.shape[0] for a in arrays.values() if a.ndim), 0)}
    for name in sorted(arrays, key=lambda k: k in _PREDICTIONS):  # predictions after what they need
        a = arrays[name]
        if a.dtype != np.float64 or a.ndim == 0 or a.size < _MIN_SIZE:
            out[name] = a
            continue
        bits = _columns(np.ascontiguousarray(a)).view(np.int64)
        predicted = _prediction(name, done, dt)
        codec = "delta2"
        if predicted is not None and predicted.shape == a.shape:
            bits = bits ^ _columns(np.ascontiguousarray(predicted, dtype=np.float64)).view(np.int64)
            codec = "xor+delta2"
        out[PACKED + name] = _shuffle(_delta2(bits))
        packing[name] = {"shape": list(a.shape), "codec": codec, **({"dt": dt} if name == "t" else {})}
        done[name] = a
    out["packing"] = np.array(json.dumps(packing))
    return out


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
        bits = _undelta2(_unshuffle(entries[PACKED + name], count).reshape(shape[0], cols))
        if record["codec"] == "xor+delta2":
            done["_n"] = shape[0]
            predicted = _prediction(name, done, record.get("dt"))
            if predicted is None:
                raise ValueError(f"the packed {name!r} needs what it was predicted from")
            bits = bits ^ _columns(np.ascontiguousarray(predicted, dtype=np.float64)).view(np.int64)
        elif record["codec"] != "delta2":
            raise ValueError(f"unknown codec {record['codec']!r} of {name!r}")
        done[name] = arrays[name] = bits.view(np.float64).reshape(shape)
    return arrays
