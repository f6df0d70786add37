"""The compiled evaluator's lookup table: the exact inference on a grid, built once per process."""

from __future__ import annotations

import functools
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from .inference import mamdani_normalized
from .rules import PAPER_RULE_TABLE, RuleTable, table_indices, validate_rule_table

__all__ = ["DEFAULT_RESOLUTION", "LookupTable", "compiled_table", "lookup_table", "validate_resolution"]

DEFAULT_RESOLUTION: int = 301
"""Default number of lookup-table nodes per axis on ``[-1, 1]`` (step 1/150, all breakpoints are
nodes)."""

_MIN_RESOLUTION = 2
_MAX_RESOLUTION = 4001


def validate_resolution(resolution: object) -> int:
    if (
        isinstance(resolution, bool)
        or not isinstance(resolution, numbers.Integral)
        or not _MIN_RESOLUTION <= int(resolution) <= _MAX_RESOLUTION
    ):
        raise ConfigError(
            f"resolution must be an integer in [{_MIN_RESOLUTION}, {_MAX_RESOLUTION}] "
            f"(lookup-table nodes per axis), got {resolution!r}"
        )
    return int(resolution)


def _grid(resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Lookup-table nodes on [-1, 1] and cell centres, exactly symmetric about 0.

    Returns:
        ``(nodes, centres)`` of shapes ``(R,)`` and ``(R−1,)``: ``(2i − (R−1))/(R−1)`` and the
        midpoints ``(2i + 1 − (R−1))/(R−1)``.
    """
    r1 = resolution - 1
    nodes = (2.0 * np.arange(resolution) - r1) / r1
    centres = (2.0 * np.arange(r1) + 1.0 - r1) / r1
    return nodes, centres


@dataclass(frozen=True)
class LookupTable:
    """Normalized output at the grid nodes ``(R, R)`` and the cell centres ``(R−1, R−1)``."""

    nodes: np.ndarray
    centres: np.ndarray
    flat_nodes: tuple[float, ...]
    flat_centres: tuple[float, ...]


@functools.lru_cache(maxsize=8)
def compiled_table(resolution: int, table: RuleTable) -> LookupTable:
    """The table for a validated resolution and rule table (cached per process)."""
    g, gc = _grid(resolution)
    idx = table_indices(table)
    nodes = mamdani_normalized(*np.meshgrid(g, g, indexing="ij"), idx)
    centres = mamdani_normalized(*np.meshgrid(gc, gc, indexing="ij"), idx)
    nodes.setflags(write=False)
    centres.setflags(write=False)
    return LookupTable(nodes, centres, tuple(nodes.ravel().tolist()), tuple(centres.ravel().tolist()))


def lookup_table(
    resolution: int = DEFAULT_RESOLUTION, rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE
) -> tuple[np.ndarray, np.ndarray]:
    """The normalized lookup table of the compiled evaluator (built once per process, cached).

    The compiled evaluator interpolates linearly on the four triangles that the two diagonals
    cut each cell into (the "union-jack" triangulation, a node at each cell centre). The kinks
    of the Mamdani surface lie on lines ``e = const``, ``ė = const`` and on diagonals
    ``e ± ė = k/3`` (normalized; where the ``min`` of two memberships switches); with ``R − 1``
    a multiple of 12 they all run along cell edges or cell diagonals, which this triangulation
    follows, so the error falls as the square of the cell size (bilinear interpolation smears
    the diagonal kinks: error proportional to the cell size, 1.7e-3 of the range at R = 301).

    Args:
        resolution: Nodes per axis ``R``; node ``i`` is at ``−1 + 2i/(R−1)`` of the normalized
            universe. With ``R − 1`` a multiple of 12 every breakpoint, set crossing and kink
            line passes through nodes.
        rule_table: 5×5 rule table (default: Table 1).

    Returns:
        Read-only arrays ``(nodes, centres)`` of shapes ``(R, R)`` and ``(R−1, R−1)``:
        ``nodes[i, j] = fuzzy(e_i, ė_j) / u_max`` at the grid nodes and ``centres[i, j]`` at the
        centre of cell ``(i, j)``, from the exact Mamdani inference; rows position error,
        columns velocity error.

    Raises:
        ConfigError: For an invalid resolution or table.
    """
    t = compiled_table(validate_resolution(resolution), validate_rule_table(rule_table))
    return t.nodes, t.centres
