"""A task of your own: the hand (and the base) through waypoints at given times.

:class:`Waypoints` is a reference like the paper's trajectory (``task_at``, ``task``,
``platform``, ``platform_path``, and the compiled step's parameter protocol), so a scenario takes
it as its ``trajectory`` and every engine runs it.

**Interpolation: minimum-jerk segments.** Between waypoints ``k`` and ``k + 1`` (times ``t_k <
t_{k+1}``) the position is ``p_k + (p_{k+1} − p_k) σ(s)``, ``s = (t − t_k)/(t_{k+1} − t_k)``,
``σ(s) = 10 s³ − 15 s⁴ + 6 s⁵`` (Flash and Hogan's minimum-jerk profile): it starts and ends
each segment at rest, so velocity and acceleration are continuous (zero) at every waypoint — the
reference is C² — and the hand *passes each waypoint at its time*. The whole path is one sum
``p_0 + Σ_k Δp_k σ(clip(s_k, 0, 1))`` with no branch, the same expression for NumPy and CasADi,
and its velocity and acceleration are its exact derivatives (``σ'``, ``σ''`` vanish outside
each segment). Two equal consecutive waypoints hold the hand still between their times. Before
the first time the reference is the first waypoint, after the last the last.

**Orientation** (``orientation``, m = 6): rotation vectors [rad], interpolated the same way
component by component; the desired rates are the rotation vector's exact rates (the angular
velocity where the axis does not turn).

**The base** (``base``, at the same times): ``(x, y)`` or ``(x, y, φ)`` [m, rad], the same
profile. A holonomic base takes φ from the waypoints (0 without it). A differential drive heads
along the segment it drives (its direction, from the waypoints): it stops at each base waypoint
(the profile does) and the reference's heading switches there to the next segment's, which the
backstepping controller turns to in place. Without ``base`` the platform is asked to stay at the
origin.

**Compiled like the paper's trajectory:** the times and points are run-time parameters of the
compiled step, so one library serves any waypoints of the same count and dimensions.
"""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..ops import ops_of
from ..validation import qualified_name
from .trajectory import PlatformReference, TaskReference

__all__ = ["Waypoints", "load_waypoints"]


#: The profile's operations on NumPy arrays of times (:meth:`Waypoints.task`).
_ARRAYS = SimpleNamespace(fmin=np.minimum, fmax=np.maximum)


def _sigma(s):
    """σ, σ', σ'' of the minimum-jerk profile at ``s`` (module docstring)."""
    s2 = s * s
    f = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    return f, 30.0 * s2 * (1.0 - s) * (1.0 - s), 60.0 * s - 180.0 * s2 + 120.0 * s2 * s


def _array(value: Any, what: str, cols: tuple[int, ...] | None) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"Waypoints {what} must be numbers, got {value!r}") from None
    if cols is None:
        if a.ndim != 1:
            raise ConfigError(f"Waypoints {what} must be one time per waypoint (n,), got shape {a.shape}")
    elif a.ndim != 2 or a.shape[1] not in cols:
        raise ConfigError(
            f"Waypoints {what} must be one row per waypoint of {' or '.join(map(str, cols))} numbers, "
            f"got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"Waypoints {what} must be finite, got {value!r}")
    return a


class Waypoints:
    """The hand (and optionally the base) through waypoints at times ``t`` (module docstring).

    Args:
        t: Times (n,) [s], increasing, n ≥ 2.
        hand: Hand positions (n, 2) or (n, 3) [m], world frame.
        base: Optional base waypoints (n, 2) ``(x, y)`` or (n, 3) ``(x, y, φ)`` [m, rad].
        orientation: Optional hand orientations as rotation vectors (n, 3) [rad] (with a 3D
            ``hand``: the task is m = 6).

    Raises:
        ConfigError: For unsorted or repeated times, a single point, a NaN, mismatched counts.
    """

    def __init__(
        self,
        t: ArrayLike,
        hand: ArrayLike,
        base: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
    ) -> None:
        t = _array(t, "t", None)
        hand = _array(hand, "hand", (2, 3))
        if t.size < 2:
            raise ConfigError(f"Waypoints need at least 2 waypoints (a start and an end), got {t.size}")
        if not np.all(np.diff(t) > 0.0):
            k = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
            raise ConfigError(
                f"Waypoints times must increase, got t[{k}] = {t[k]:g} s then t[{k + 1}] = {t[k + 1]:g} s"
            )
        rows = {"hand": hand}
        if base is not None:
            rows["base"] = _array(base, "base", (2, 3))
        if orientation is not None:
            if hand.shape[1] != 3:
                raise ConfigError("Waypoints orientation needs a 3D hand path (hand of shape (n, 3))")
            rows["orientation"] = _array(orientation, "orientation", (3,))
        for name, a in rows.items():
            if len(a) != t.size:
                raise ConfigError(f"Waypoints {name} has {len(a)} rows for {t.size} times: one per time")
        self.t, self.hand = t, hand
        #: A differential drive's heading on each base segment [rad] (symbols, in a traced copy),
        #: derived once; ``None`` with φ given or without a base.
        self.segment_headings = _segment_headings(rows.get("base"))
        self.base = rows.get("base")
        self.orientation = rows.get("orientation")
        for a in (self.t, self.hand, self.base, self.orientation):
            if a is not None:
                a.flags.writeable = False

    # ------------------------------------------------------------------ values
    def __repr__(self) -> str:
        given = [n for n in ("base", "orientation") if getattr(self, n) is not None]
        extra = "".join(f", {n}={getattr(self, n).shape[1]}D" for n in given)
        span = f"t=[{self.t[0]:g} … {self.t[-1]:g}] s"
        return f"Waypoints(n={self.t.size}, {span}, hand={self.hand.shape[1]}D{extra})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Waypoints):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    def to_dict(self) -> dict[str, Any]:
        """Its waypoints as JSON data (:meth:`from_dict` reads them back)."""
        out: dict[str, Any] = {"type": "waypoints", "t": self.t.tolist(), "hand": self.hand.tolist()}
        for name in ("base", "orientation"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name).tolist()
        return out

    @classmethod
    def from_dict(cls, d: Any) -> Waypoints:
        """Waypoints of :meth:`to_dict`'s data (a mapping of ``t``, ``hand`` and the optional rows).

        Raises:
            ConfigError: If it is not one.
        """
        if not isinstance(d, dict) or "t" not in d or "hand" not in d:
            raise ConfigError(f"waypoints must be a mapping with 't' and 'hand', got {d!r}")
        unknown = sorted(set(d) - {"type", "t", "hand", "base", "orientation"})
        if unknown:
            raise ConfigError(f"waypoints have unknown fields {unknown}; expected t, hand, base, orientation")
        return cls(d["t"], d["hand"], d.get("base"), d.get("orientation"))

    @property
    def task_dim(self) -> int:
        """The task's dimension m: 2, 3, or 6 with orientations."""
        return 6 if self.orientation is not None else self.hand.shape[1]

    # ------------------------------------------------------------------ the reference
    def _profile(self, o, t, times, points):
        """Position, rate and acceleration of ``points`` (rows of numbers or symbols) at ``t``."""
        n = len(points)
        x = [points[0][c] for c in range(len(points[0]))]
        dx = [0.0 * t for _ in x]
        ddx = [0.0 * t for _ in x]
        for k in range(n - 1):
            T = times[k + 1] - times[k]
            s = o.fmin(o.fmax((t - times[k]) / T, 0.0), 1.0)
            f, df, ddf = _sigma(s)
            for c in range(len(x)):
                d = points[k + 1][c] - points[k][c]
                x[c] = x[c] + d * f
                dx[c] = dx[c] + d * df / T
                ddx[c] = ddx[c] + d * ddf / (T * T)
        return x, dx, ddx

    def _times(self) -> list:
        """The waypoints' times as a list (numbers, or a traced copy's symbols)."""
        return [self.t[k] for k in range(len(self.t))]

    def _rows(self, name: str):
        a = getattr(self, name)
        return None if a is None else [[a[k, c] for c in range(a.shape[1])] for k in range(a.shape[0])]

    def task_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired hand task ``(x, ẋ, ẍ)`` at ``t`` [s] (scalar arithmetic; symbolic too)."""
        o = ops_of(t, self.t[0])
        times = self._times()
        x, dx, ddx = self._profile(o, t, times, self._rows("hand"))
        if self.orientation is not None:
            r, dr, ddr = self._profile(o, t, times, self._rows("orientation"))
            x, dx, ddx = x + r, dx + dr, ddx + ddr
        return o.vector(x), o.vector(dx), o.vector(ddx)

    def task(self, t: float | np.ndarray) -> TaskReference:
        """:meth:`task_at` over times ``t`` (last axis: m), element by element the same arithmetic."""
        t = np.asarray(t, dtype=float)
        times = self._times()
        x, dx, ddx = self._profile(_ARRAYS, t, times, self._rows("hand"))
        if self.orientation is not None:
            r, dr, ddr = self._profile(_ARRAYS, t, times, self._rows("orientation"))
            x, dx, ddx = x + r, dx + dr, ddx + ddr
        stack = [np.stack(np.broadcast_arrays(*v, t)[:-1], axis=-1) for v in (x, dx, ddx)]
        return TaskReference(*stack)

    def platform(self, t: float) -> PlatformReference:
        """The desired platform pose and velocities at ``t`` [s] (module docstring)."""
        o = ops_of(t, self.t[0])
        if self.base is None:
            return PlatformReference(0.0 * t, 0.0 * t, 0.0, 0.0, 0.0)
        times = self._times()
        (x, y, *phi), (dx, dy, *dphi), _ = self._profile(o, t, times, self._rows("base"))
        heading = self._headings()
        if heading is None:  # a holonomic base: φ from the waypoints
            p, dp = (phi[0], dphi[0]) if phi else (0.0 * t, 0.0 * t)
            c, s = o.cos(p), o.sin(p)
            return PlatformReference(x, y, p, c * dx + s * dy, dp, -s * dx + c * dy)
        # a differential drive: the heading of the segment driven (switching at each waypoint)
        p = heading[0]
        for k in range(1, len(heading)):
            p = o.select(t > times[k], heading[k], p)
        c, s = o.cos(p), o.sin(p)
        return PlatformReference(x, y, p, c * dx + s * dy, 0.0 * t)

    def _headings(self):
        """Each base segment's direction [rad] for a differential drive (``base`` without φ);
        ``None`` with φ given or without a base."""
        return self.segment_headings

    def platform_path(self, t: np.ndarray) -> np.ndarray:
        """Desired platform positions at times ``t`` (N,) → (N, 2) [m]."""
        t = np.asarray(t, dtype=float)
        if self.base is None:
            return np.zeros((t.size, 2))
        times = self._times()
        (x, y, *_), _, _ = self._profile(_ARRAYS, t, times, self._rows("base"))
        return np.column_stack(np.broadcast_arrays(x, y, t)[:2])

    # ------------------------------------------------------------------ the compiled step's protocol
    def parameters(self) -> dict[str, tuple[float, ...]]:
        """The times and points (and a differential drive's segment headings), which the compiled
        step takes as run-time parameters."""
        out = {"t": tuple(self.t.tolist()), "hand": tuple(self.hand.ravel().tolist())}
        for name in ("base", "orientation"):
            if getattr(self, name) is not None:
                out[name] = tuple(getattr(self, name).ravel().tolist())
        heading = self._headings()
        if heading is not None:
            out["heading"] = tuple(heading)
        return out

    def structure(self) -> tuple:
        """What the compiled step bakes in: the count and the dimensions (every number is a parameter)."""
        return (
            qualified_name(self),
            self.t.size,
            self.hand.shape[1],
            None if self.base is None else self.base.shape[1],
            self.orientation is None,
        )

    def with_parameters(self, values: dict) -> Waypoints:
        """A copy whose numbers are ``values`` (e.g. CasADi symbols), without validation."""
        new = copy.copy(self)
        n = self.t.size
        new.t = _Rows([values["t"][k] for k in range(n)])
        for name in ("hand", "base", "orientation"):
            a = getattr(self, name)
            if a is not None:
                m = a.shape[1]
                v = values[name]
                setattr(new, name, _Rows([[v[k * m + c] for c in range(m)] for k in range(n)], (n, m)))
        if "heading" in values:
            new.segment_headings = tuple(values["heading"][k] for k in range(n - 1))
        return new


def _segment_headings(base: np.ndarray | None) -> tuple[float, ...] | None:
    """Each base segment's direction [rad] (``base`` without φ), the previous one's for a segment
    that does not move; ``None`` with φ given or without a base."""
    if base is None or base.shape[1] == 3:
        return None
    d = np.diff(base, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    angle = np.arctan2(d[:, 1], d[:, 0])
    out, last = [], float(angle[moving][0]) if moving.any() else 0.0
    for k in range(len(d)):  # a segment that does not move keeps the heading before it
        last = float(angle[k]) if moving[k] else last
        out.append(last)
    return tuple(out)


class _Rows:
    """Rows of symbols indexed like the numeric arrays (``a[k]``, ``a[k, c]``, ``shape``, ``size``)."""

    def __init__(self, rows, shape=None) -> None:
        self._rows = tuple(tuple(r) if isinstance(r, list) else r for r in rows)
        self.shape = shape if shape is not None else (len(rows),)
        self.size = self.shape[0]

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, key):
        if isinstance(key, tuple):
            k, c = key
            return self._rows[k][c]
        return self._rows[key]


def load_waypoints(path: str | Path) -> Waypoints:
    """Waypoints of a file: ``.json`` (:meth:`Waypoints.to_dict`'s mapping) or ``.csv`` (a header
    row naming ``t``, the hand's ``x, y[, z]``, then optionally ``base_x, base_y[, base_phi]`` and
    ``rx, ry, rz``).

    Raises:
        ConfigError: If the file is missing, cannot be parsed, or its waypoints are bad.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"waypoint file {str(p)!r} does not exist (expected a .json or .csv of waypoints)")
    if p.suffix.lower() == ".json":
        try:
            return Waypoints.from_dict(json.loads(p.read_text(encoding="utf-8")))
        except ValueError as exc:
            raise ConfigError(f"waypoint file {p.name} cannot be parsed: {exc}") from None
    with p.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ConfigError(f"waypoint file {p.name} has no rows (expected a header t, x, y[, z], …)")
    cols = set(rows[0])

    def take(names):
        have = [n for n in names if n in cols]
        if not have:
            return None
        try:
            return [[float(r[n]) for n in have] for r in rows]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"waypoint file {p.name} has a value that is not a number: {exc}") from None

    if "t" not in cols or not {"x", "y"} <= cols:
        raise ConfigError(f"waypoint file {p.name} needs the columns t, x, y (and z), got {sorted(cols)}")
    t = [r[0] for r in take(["t"])]
    base, rotations = take(["base_x", "base_y", "base_phi"]), take(["rx", "ry", "rz"])
    return Waypoints(t, take(["x", "y", "z"]), base, rotations)
