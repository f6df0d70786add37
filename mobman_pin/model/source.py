"""Where a robot comes from: a registry name or a URDF, with the loader's options and a payload.

A :class:`RobotSource` is what a :class:`~mobman_pin.model.robot.MobileManipulator` remembers of
how it was built, so that a saved result can name its robot and be animated later without the
caller saying again which robot it was (:func:`~mobman_pin.model.registry.robot_from_source` builds it).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path
from typing import Any

from ..errors import InputError

__all__ = ["RobotSource", "SourceKind"]


class SourceKind(str, Enum):
    """How a robot was built."""

    REGISTRY = "registry"  #: a loader of the robot registry (:mod:`mobman_pin.model.registry`)
    URDF = "urdf"  #: :meth:`MobileManipulator.from_urdf`
    MOUNT = "mount"  #: :func:`~mobman_pin.model.mount.mount`: an arm on a base, by their description


@dataclass(frozen=True)
class RobotSource:
    """How to build a robot again.

    Attributes:
        kind: :class:`SourceKind`.
        name: The registry name, or the URDF's path.
        options: The loader's keyword arguments, as JSON text (``"{}"`` for none).
        payload: Point mass added at the end effector [kg].
        wheel_armature: Reflected inertia of each wheel's drive [kg·m²].
    """

    kind: SourceKind
    name: str
    options: str = "{}"
    payload: float = 0.0
    wheel_armature: float = 0.0

    @classmethod
    def registry(cls, name: str, options: dict[str, Any] | None = None, payload: float = 0.0) -> RobotSource:
        """The source of a registry robot."""
        return cls(SourceKind.REGISTRY, name, json.dumps(options or {}, sort_keys=True), float(payload))

    @classmethod
    def urdf(cls, path: str | os.PathLike, options: dict[str, Any], payload: float = 0.0) -> RobotSource:
        """The source of a robot loaded from a URDF (its absolute path)."""
        return cls(SourceKind.URDF, str(Path(path).absolute()), json.dumps(options, sort_keys=True), payload)

    def with_payload(self, payload: float) -> RobotSource:
        """The same robot with another payload [kg]."""
        return replace(self, payload=float(payload))

    def with_wheel_armature(self, armature: float) -> RobotSource:
        """The same robot with another wheel armature [kg·m²]."""
        return replace(self, wheel_armature=float(armature))

    @property
    def kwargs(self) -> dict[str, Any]:
        """The loader's keyword arguments."""
        return json.loads(self.options)

    def describe(self) -> str:
        """One line for reports: ``paper``, ``urdf:/path/robot.urdf``, with the payload if any."""
        what = {SourceKind.REGISTRY: self.name, SourceKind.URDF: f"urdf:{self.name}"}.get(
            self.kind, f"mount:{self.name}"
        )
        what += f" + {self.payload:g} kg" if self.payload else ""
        return what + (f" + wheel armature {self.wheel_armature:g} kg·m²" if self.wheel_armature else "")

    def to_json(self) -> str:
        """JSON text (the inverse of :meth:`from_json`)."""
        return json.dumps(
            {
                "kind": self.kind.value,
                "name": self.name,
                "options": self.kwargs,
                "payload": self.payload,
                "wheel_armature": self.wheel_armature,
            },
            sort_keys=True,
        )

    @classmethod
    def from_json(cls, text: str) -> RobotSource:
        """A source from :meth:`to_json`'s text.

        Raises:
            InputError: If the text is not such a record.
        """
        try:
            d = json.loads(text)
            kind = SourceKind(d["kind"])
            name, options, payload = d["name"], d["options"], float(d["payload"])
            armature = float(d.get("wheel_armature", 0.0))  # results written before it existed
            finite = math.isfinite(payload) and math.isfinite(armature)
            if not isinstance(name, str) or not isinstance(options, dict) or not finite:
                raise TypeError("wrong field types")
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"not a robot source record: {exc}") from exc
        return cls(kind, name, json.dumps(options, sort_keys=True), payload, armature)
