"""The world around the robot: static obstacles, and scene files of them.

Three shapes, in the world frame [m, rad]: :class:`Box` (its full side lengths), :class:`Cylinder`
(its axis along its own z) and :class:`Sphere`; ``rpy`` is roll, pitch, yaw about the fixed x,
y, z axes (the URDF's convention). Each is validated when made (a positive size, a finite
pose) and is a frozen, hashable value: a scenario holds a tuple of them (``obstacles``), a result
saves them, a sweep can vary them.

**As the collision limits see them.** The world-collision rows and the compiled loop work on
convex polytopes (:meth:`Box.vertices` …): a box is its 8 corners; a cylinder a prism of
:data:`ROUND_SIDES` sides and a sphere a polyhedron, each *circumscribed* (it contains the round
shape), so a distance to the polytope is never larger than to the shape: the limit is
conservative, by at most 0.86 % of a cylinder's radius (``1/cos(π/24) − 1``) and 3.1 % of a
sphere's.

**Scene files** (:func:`load_scene`, :func:`save_scene`): JSON, or YAML where PyYAML is
installed — a list of shapes, each a mapping with its ``type`` (``box``, ``cylinder``,
``sphere``) and its fields::

    [{"type": "box", "size": [1.2, 0.8, 0.75], "pos": [1.5, 0.9, 0.375]},
     {"type": "cylinder", "radius": 0.1, "length": 2.0, "pos": [1.0, -0.6, 1.0]}]
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError

__all__ = [
    "OBSTACLE_TYPES",
    "ROUND_SIDES",
    "Box",
    "Cylinder",
    "Obstacle",
    "Sphere",
    "load_scene",
    "obstacle_from_dict",
    "obstacles_of",
    "save_scene",
]

#: Sides of the prism a cylinder is seen as, and segments of the sphere's polyhedron (its rings: half).
ROUND_SIDES = 24
SPHERE_SIDES = 16


def _vector(value: Any, n: int, what: str, shape: str) -> tuple[float, ...]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{shape} {what} must be {n} numbers, got {value!r}") from None
    if len(v) != n:
        raise ConfigError(f"{shape} {what} must be {n} numbers, got {len(v)}: {value!r}")
    if not all(math.isfinite(x) for x in v):
        raise ConfigError(f"{shape} {what} must be finite, got {value!r}")
    return v


def _positive(value: Any, what: str, shape: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{shape} {what} must be a number > 0 [m], got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigError(f"{shape} {what} must be a finite number > 0 [m], got {value!r}")
    return x


def rotation(rpy: tuple[float, float, float]) -> np.ndarray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` (the URDF's ``rpy``)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class _Shape:
    """What every obstacle has: its pose, its vertices in the world, its dict for files."""

    kind: ClassVar[str]
    pos: tuple[float, float, float]
    rpy: tuple[float, float, float]

    def _check_pose(self) -> None:
        name = type(self).__name__
        object.__setattr__(self, "pos", _vector(self.pos, 3, "pos [m]", name))
        object.__setattr__(self, "rpy", _vector(self.rpy, 3, "rpy [rad]", name))

    @property
    def rotation(self) -> np.ndarray:
        """Its orientation in the world (3, 3)."""
        return rotation(self.rpy)

    def local_vertices(self) -> np.ndarray:  # pragma: no cover - each shape's own
        raise NotImplementedError

    def vertices(self) -> np.ndarray:
        """The vertices (k, 3) [m, world] of the convex polytope the limits see (module docstring)."""
        return self.local_vertices() @ self.rotation.T + np.asarray(self.pos)

    def to_dict(self) -> dict[str, Any]:
        """Its fields as JSON data, with its ``type``."""
        out: dict[str, Any] = {"type": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Box(_Shape):
    """A box of full side lengths ``size`` (x, y, z in its own frame) [m], centred at ``pos``."""

    kind: ClassVar[str] = "box"
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        size = _vector(self.size, 3, "size [m]", "Box")
        if not all(s > 0.0 for s in size):
            raise ConfigError(f"Box size must be three lengths > 0 [m], got {self.size!r}")
        object.__setattr__(self, "size", size)
        self._check_pose()

    def local_vertices(self) -> np.ndarray:
        h = 0.5 * np.asarray(self.size)
        return np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])])


@dataclass(frozen=True)
class Cylinder(_Shape):
    """A cylinder of ``radius`` and ``length`` [m], its axis along its own z, centred at ``pos``."""

    kind: ClassVar[str] = "cylinder"
    radius: float
    length: float
    pos: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, "radius", "Cylinder"))
        object.__setattr__(self, "length", _positive(self.length, "length", "Cylinder"))
        self._check_pose()

    def local_vertices(self) -> np.ndarray:
        n = ROUND_SIDES
        a = 2.0 * np.pi * (np.arange(n) + 0.5) / n
        rho = self.radius / math.cos(math.pi / n)  # circumscribed: the sides touch the circle
        ring = np.column_stack([rho * np.cos(a), rho * np.sin(a)])
        hl = 0.5 * self.length
        return np.vstack([np.column_stack([ring, np.full(n, z)]) for z in (-hl, hl)])


@dataclass(frozen=True)
class Sphere(_Shape):
    """A sphere of ``radius`` [m] centred at ``pos``."""

    kind: ClassVar[str] = "sphere"
    radius: float
    pos: tuple[float, float, float]
    rpy: ClassVar[tuple[float, float, float]] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, "radius", "Sphere"))
        object.__setattr__(self, "pos", _vector(self.pos, 3, "pos [m]", "Sphere"))

    def local_vertices(self) -> np.ndarray:
        return self.radius * _unit_sphere_polytope()


_UNIT_SPHERE: list[np.ndarray] = []


def _unit_sphere_polytope() -> np.ndarray:
    """Vertices of a polyhedron that contains the unit sphere (its faces' smallest distance from
    the centre is 1): rings of a UV sphere, scaled by its inradius."""
    if not _UNIT_SPHERE:
        from scipy.spatial import ConvexHull

        n = SPHERE_SIDES
        pts = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])]
        for i in range(1, n // 2):
            theta = np.pi * i / (n // 2)
            a = 2.0 * np.pi * (np.arange(n) + 0.5 * (i % 2)) / n
            st, ct = np.sin(theta), np.cos(theta)
            ring = np.column_stack([st * np.cos(a), st * np.sin(a), np.full(n, ct)])
            pts += list(ring)
        p = np.array(pts)
        inradius = float(-ConvexHull(p).equations[:, 3].max())  # offsets are −distance
        _UNIT_SPHERE.append(p / inradius)
    return _UNIT_SPHERE[0]


#: An obstacle: one of the three shapes.
Obstacle = Box | Cylinder | Sphere

#: The shapes by their ``type`` in a scene file.
OBSTACLE_TYPES: dict[str, type] = {cls.kind: cls for cls in (Box, Cylinder, Sphere)}


def obstacle_from_dict(d: Any, where: str = "an obstacle") -> Obstacle:
    """A shape of its :meth:`~_Shape.to_dict` data.

    Raises:
        ConfigError: If it is not a mapping with a known ``type`` and that shape's fields.
    """
    if isinstance(d, tuple(OBSTACLE_TYPES.values())):
        return d
    if not isinstance(d, dict) or "type" not in d:
        raise ConfigError(
            f"{where} must be a Box, Cylinder or Sphere, or a mapping with a 'type' "
            f"({', '.join(OBSTACLE_TYPES)}), got {d!r}"
        )
    kind = OBSTACLE_TYPES.get(str(d["type"]).lower())
    if kind is None:
        raise ConfigError(f"{where} has an unknown type {d['type']!r}; expected one of {[*OBSTACLE_TYPES]}")
    known = {f.name for f in fields(kind)}
    args = {k: v for k, v in d.items() if k != "type"}
    unknown = sorted(set(args) - known)
    if unknown:
        raise ConfigError(f"{where} ({kind.kind}) has unknown fields {unknown}; expected {sorted(known)}")
    try:
        return kind(**args)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except TypeError:
        msg = f"{where} ({kind.kind}) needs the fields {sorted(known)}, got {sorted(args)}"
        raise ConfigError(msg) from None


def obstacles_of(value: Any, name: str = "obstacles") -> tuple[Obstacle, ...]:
    """A tuple of shapes of: shapes, their dicts, a scene file's path, or ``None`` (none).

    Raises:
        ConfigError: For anything else (one line, naming the entry).
    """
    if value is None:
        return ()
    if isinstance(value, (str, Path)):
        return load_scene(value)
    if isinstance(value, (dict, *OBSTACLE_TYPES.values())):
        value = [value]
    try:
        items = list(value)
    except TypeError:
        raise ConfigError(f"{name} must be a list of Box, Cylinder or Sphere, got {value!r}") from None
    return tuple(obstacle_from_dict(d, f"{name}[{k}]") for k, d in enumerate(items))


def load_scene(path: str | Path) -> tuple[Obstacle, ...]:
    """The obstacles of a scene file (module docstring): ``.json``, or ``.yaml`` / ``.yml``.

    Raises:
        ConfigError: If the file is missing, cannot be parsed, or holds anything but shapes.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"scene file {str(p)!r} does not exist (expected a JSON or YAML list of shapes)")
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError:
                msg = f"reading {p.name} needs PyYAML: pip install pyyaml (or write it as .json)"
                raise ConfigError(msg) from None
            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except (ValueError, ImportError) as exc:
        raise ConfigError(f"scene file {p.name} cannot be parsed: {str(exc).splitlines()[0]}") from None
    except Exception as exc:  # yaml.YAMLError
        raise ConfigError(f"scene file {p.name} cannot be parsed: {str(exc).splitlines()[0]}") from None
    if isinstance(data, dict) and "obstacles" in data:
        data = data["obstacles"]
    if not isinstance(data, list):
        raise ConfigError(f"scene file {p.name} must hold a list of shapes, got {type(data).__name__}")
    return tuple(obstacle_from_dict(d, f"{p.name}[{k}]") for k, d in enumerate(data))


def save_scene(obstacles, path: str | Path) -> None:
    """Write obstacles as a JSON scene file (:func:`load_scene` reads it back)."""
    from ..files import atomic_write

    text = json.dumps([o.to_dict() for o in obstacles_of(obstacles)], indent=1)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n", encoding="utf-8"))
