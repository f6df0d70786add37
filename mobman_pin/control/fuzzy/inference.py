"""Exact vectorized Mamdani inference in NumPy (min for AND, max aggregation, centroid).

The aggregated output membership is piecewise linear; its kinks are computed (the structural
nodes of the output sets and the crossings with every clipping level), so the centroid is exact.
scikit-fuzzy's differs from it only by its sampling of the universe (≲ 2e-5 of the range).
"""

from __future__ import annotations

import numpy as np

from .rules import MEMBERSHIP_PARAMS, OUTPUT_TERMS

__all__ = ["mamdani_normalized"]

_CHUNK = 8192  # points per block (bounds the temporary arrays to a few MB)


def _knots(params: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Strictly increasing knots ``(xp, fp)`` of a trimf/trapmf, for ``np.interp`` on ``[-1, 1]``."""
    fvals = (0.0, 1.0, 1.0, 0.0) if len(params) == 4 else (0.0, 1.0, 0.0)
    xp: list[float] = []
    fp: list[float] = []
    for x, f in zip(params, fvals, strict=True):
        if xp and x == xp[-1]:
            fp[-1] = max(fp[-1], f)  # a vertical edge (a == b): keep the shoulder value
        else:
            xp.append(x)
            fp.append(f)
    return np.asarray(xp), np.asarray(fp)


_SETS = tuple(_knots(p) for p in MEMBERSHIP_PARAMS)


def _memberships(x: np.ndarray) -> list[np.ndarray]:
    """Memberships of the five sets at ``x`` (any shape), one array per set."""
    return [np.interp(x, xp, fp) for xp, fp in _SETS]


def _support(k: int) -> tuple[float, float]:
    xp, fp = _SETS[k]
    return (-1.0 if fp[0] > 0 else float(xp[0])), (1.0 if fp[-1] > 0 else float(xp[-1]))


def _cut_crossings() -> tuple[tuple[int, float, float, float], ...]:
    """``(cut set k, x0, f0, dx/df)`` for every sloped piece of an output set and every set ``k``
    whose support overlaps it: the piece reaches the clipping level of set ``k`` at
    ``x0 + (cut_k − f0)·dx/df`` (for its own set this is the clipping corner, for a neighbour
    the crossing with the neighbour's clipped plateau)."""
    out = []
    for xp, fp in _SETS:
        for m in range(len(xp) - 1):
            if fp[m + 1] == fp[m]:
                continue
            x0, x1 = float(xp[m]), float(xp[m + 1])
            slope = (x1 - x0) / float(fp[m + 1] - fp[m])
            for k in range(len(_SETS)):
                lo, hi = _support(k)
                if max(lo, x0) < min(hi, x1):
                    out.append((k, x0, float(fp[m]), slope))
    return tuple(out)


def _structural_nodes() -> np.ndarray:
    """Breakpoints of the output sets and crossings of any two of their linear pieces in [-1, 1].

    Between these nodes and the :func:`_cut_crossings` points, the aggregated output membership
    ``max_k min(cut_k, μ_k(u))`` is linear, so the trapezoid-exact centroid on those nodes is exact.
    """
    nodes = {-1.0, 1.0}
    pieces = []
    for xp, fp in _SETS:
        nodes.update(float(v) for v in xp)
        xs = np.concatenate([[-1.0], xp, [1.0]])
        fs = np.concatenate([[fp[0]], fp, [fp[-1]]])
        pieces += [(xs[m], fs[m], xs[m + 1], fs[m + 1]) for m in range(len(xs) - 1) if xs[m + 1] > xs[m]]
    for a in range(len(pieces)):
        for b in range(a + 1, len(pieces)):
            xa0, fa0, xa1, fa1 = pieces[a]
            xb0, fb0, xb1, fb1 = pieces[b]
            lo, hi = max(xa0, xb0), min(xa1, xb1)
            if hi <= lo:
                continue
            sa, sb = (fa1 - fa0) / (xa1 - xa0), (fb1 - fb0) / (xb1 - xb0)
            if sa == sb:
                continue
            # fa0 + sa (x − xa0) = fb0 + sb (x − xb0)
            x = (fb0 - fa0 + sa * xa0 - sb * xb0) / (sa - sb)
            if lo < x < hi:
                nodes.add(float(x))
    return np.asarray(sorted(nodes))


_NODES = _structural_nodes()
_CROSSINGS = _cut_crossings()


def _mamdani_block(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Normalized Mamdani inference for 1-D blocks of clipped normalized inputs ``x``, ``y``."""
    n = x.shape[0]
    mu_e = _memberships(x)
    mu_d = _memberships(y)
    cuts = [np.zeros(n) for _ in OUTPUT_TERMS]
    for (i, j), k in np.ndenumerate(idx):
        if k >= 0:  # AND = min, aggregation of the rules of one output set = max
            np.maximum(cuts[k], np.minimum(mu_e[i], mu_d[j]), out=cuts[k])
    # Nodes of the piecewise-linear aggregated membership: structural + clipping crossings.
    m0 = _NODES.size
    u = np.empty((n, m0 + len(_CROSSINGS)))
    u[:, :m0] = _NODES
    for c, (k, x0, f0, slope) in enumerate(_CROSSINGS):
        u[:, m0 + c] = x0 + (cuts[k] - f0) * slope
    u.sort(axis=1)
    mu = np.zeros_like(u)  # clipped output sets, aggregated with max
    for k, (xp, fp) in enumerate(_SETS):
        np.maximum(mu, np.minimum(np.interp(u, xp, fp), cuts[k][:, None]), out=mu)
    # Centroid of the piecewise-linear membership (the formula of skfuzzy.defuzzify.centroid).
    du = u[:, 1:] - u[:, :-1]
    ysum = mu[:, :-1] + mu[:, 1:]
    area = (du * ysum).sum(axis=1) * 0.5
    moment = (du * (u[:, :-1] * ysum * 0.5 + du * (mu[:, 1:] + ysum) * (1.0 / 6.0))).sum(axis=1)
    out = np.zeros(n)
    fired = area > 0.0
    out[fired] = moment[fired] / area[fired]  # no rule fired: no action, output 0
    return out


def mamdani_normalized(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Exact normalized inference for arrays of the same shape (inputs clipped here)."""
    xf = np.clip(np.asarray(x, dtype=float).ravel(), -1.0, 1.0)
    yf = np.clip(np.asarray(y, dtype=float).ravel(), -1.0, 1.0)
    out = np.empty(xf.size)
    for s in range(0, xf.size, _CHUNK):
        out[s : s + _CHUNK] = _mamdani_block(xf[s : s + _CHUNK], yf[s : s + _CHUNK], idx)
    return out.reshape(np.shape(x))
