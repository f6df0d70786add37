"""The few operations the control parts need that NumPy floats and CasADi expressions spell differently.

The parts of the controller (the trajectory, the fuzzy table, the backstepping law, the weightings
and the prioritized law) are written once. Called with NumPy arrays and Python floats they are the
reference engine; called with CasADi ``SX`` expressions they *are* the symbolic step the fast
engine compiles (:mod:`mobman_pin.sim.engine`). Arithmetic, ``@``, ``.T`` and slicing are common
to both; what differs is here. ``ops_of(x)`` gives the namespace for a value:

============  =============================  =====================================
operation     numeric (:data:`NUMERIC`)      symbolic (:data:`SYMBOLIC`)
============  =============================  =====================================
``sin`` …     :mod:`math`                    ``casadi.sin`` …
``select``    ``a if c else b``              ``casadi.if_else(c, a, b)``
``vector``    ``np.array(list)``             ``casadi.vertcat``
``inv``       ``np.linalg.inv``              ``casadi.inv`` (symbolic)
``log3``      ``pin.log3``                   the same formula, branch-free
============  =============================  =====================================

The numeric functions are the very calls the reference engine made before this module existed:
its results are bit for bit unchanged (tests/test_golden.py).
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin

__all__ = ["NUMERIC", "SYMBOLIC", "is_symbolic", "ops_of"]


def _casadi():
    import casadi

    return casadi


def is_symbolic(x: Any) -> bool:
    """Whether ``x`` is a CasADi expression (``SX``/``MX``/``DM``) rather than a number or an array."""
    return type(x).__module__.startswith("casadi")


# ---- numeric ------------------------------------------------------------------------------------


def _np_select(c, a, b):
    return a if c else b


@functools.lru_cache(maxsize=16)
def _np_eye(n: int) -> np.ndarray:
    """The identity (n, n), made once and read-only (the projectors' hot path)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def _np_scale_rows(d, A):
    return d[:, None] * A


NUMERIC = SimpleNamespace(
    symbolic=False,
    sin=math.sin,
    cos=math.cos,
    sqrt=math.sqrt,
    fabs=abs,
    fmin=min,
    fmax=max,
    floor=math.floor,
    select=_np_select,
    vector=np.array,
    matrix=np.array,
    concat=np.concatenate,
    vmax=lambda v: float(v.max()),
    vmin=lambda v: float(v.min()),
    gather=lambda table, idx: [table[k] for k in idx],
    zeros=np.zeros,
    eye=_np_eye,
    inv=np.linalg.inv,
    spd_inv=np.linalg.inv,
    spd_solve=np.linalg.solve,
    scale_rows=_np_scale_rows,
    norm=lambda v: math.hypot(*v.tolist()),
    exp3=pin.exp3,
    log3=pin.log3,
    singular_values=lambda W: np.linalg.svd(W, compute_uv=False),
    symmetric_singular_values=lambda W: np.linalg.svd(W, compute_uv=False),
    const=lambda a: a,
    expm1=math.expm1,
    take=lambda v, idx: v[idx],
    diag=np.diag,
    vabs=np.abs,
    vsqrt=np.sqrt,
    maximum=np.maximum,
    minimum=np.minimum,
    where=np.where,
    vstack=np.vstack,
    row_norms=lambda A: np.linalg.norm(A, axis=1),
    div_rows=lambda A, d: A / d[:, None],
    scale_cols=lambda A, d: A * d[None, :],
)
"""Numeric operations (Python floats, NumPy arrays)."""


# ---- symbolic -----------------------------------------------------------------------------------


def _skew_vee(A):
    ca = _casadi()
    return ca.vertcat(A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1])


def _sx_log3(R):
    """``log₃(R)`` (3,) of a rotation matrix, as Pinocchio computes it away from θ = π.

    ``θ = acos((tr R − 1)/2)``, ``ω = θ / (2 sin θ) · vee(R − Rᵀ)``, with the Taylor series
    ``θ/(2 sin θ) ≈ ½ + θ²/12`` below θ = 1e-4 (where the closed form loses digits).
    """
    ca = _casadi()
    c = ca.fmin(ca.fmax(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    th = ca.acos(c)
    small = th < 1e-4
    safe = ca.if_else(small, 1.0, th)
    k = ca.if_else(small, 0.5 + th * th / 12.0, safe / (2.0 * ca.sin(safe)))
    return k * _skew_vee(R)


def _sx_exp3(w):
    """Rodrigues' formula ``exp₃(ω)`` (3, 3), with its Taylor series below θ = 1e-4."""
    ca = _casadi()
    th2 = ca.sumsqr(w)
    th = ca.sqrt(th2)
    small = th < 1e-4
    safe = ca.if_else(small, 1.0, th)
    a = ca.if_else(small, 1.0 - th2 / 6.0, ca.sin(safe) / safe)
    b = ca.if_else(small, 0.5 - th2 / 24.0, (1.0 - ca.cos(safe)) / (safe * safe))
    K = ca.skew(w)
    return ca.SX.eye(3) + a * K + b * (K @ K)


def _sx_singular_values(W, sweeps: int = 8):
    """Singular values of a small square ``W`` (one-sided Jacobi, ``sweeps`` fixed sweeps).

    Hestenes' method: rotate column pairs of ``U = W`` until they are orthogonal; the column norms
    are then the singular values. It converges quadratically; eight sweeps reach machine precision
    for the 3×3 and 6×6 ``J Q⁻¹ Jᵀ`` of the spatial tasks. Returned unsorted.
    """
    ca = _casadi()
    n = W.shape[0]
    cols = [W[:, k] for k in range(n)]
    for _ in range(sweeps):
        for i in range(n - 1):
            for j in range(i + 1, n):
                a, b = ca.sumsqr(cols[i]), ca.sumsqr(cols[j])
                g = ca.dot(cols[i], cols[j])
                zeta = (b - a) / (2.0 * g + 1e-300)
                t = ca.sign(zeta) / (ca.fabs(zeta) + ca.sqrt(1.0 + zeta * zeta))
                t = ca.if_else(ca.fabs(g) <= 1e-300, 0.0, ca.if_else(zeta == 0.0, 1.0, t))
                c = 1.0 / ca.sqrt(1.0 + t * t)
                s = c * t
                ci, cj = cols[i], cols[j]
                cols[i], cols[j] = c * ci - s * cj, s * ci + c * cj
    return ca.vertcat(*[ca.norm_2(v) for v in cols])


def _sx_ldl(M):
    """``M = L D Lᵀ`` of a symmetric positive definite ``M`` (its lower triangle read): ``L``'s
    rows below the diagonal (unit diagonal) and ``D``, as lists of expressions (no square root:
    about a fifth of the operations of CasADi's ``solve`` on a 9 × 9 mass matrix)."""
    n = M.shape[0]
    L: list[list] = [[None] * n for _ in range(n)]
    d: list = [None] * n
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k] * d[k]
        d[j] = s
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t = t - L[i][k] * L[j][k] * d[k]
            L[i][j] = t / s
    return L, d


def _sx_spd_solve(M, b):
    """``M⁻¹ b`` for a symmetric positive definite ``M`` (by :func:`_sx_ldl`)."""
    ca = _casadi()
    n = M.shape[0]
    L, d = _sx_ldl(M)
    y = []
    for i in range(n):  # L y = b
        t = b[i]
        for k in range(i):
            t = t - L[i][k] * y[k]
        y.append(t)
    x: list = [None] * n
    for i in reversed(range(n)):  # D Lᵀ x = y
        t = y[i] / d[i]
        for k in range(i + 1, n):
            t = t - L[k][i] * x[k]
        x[i] = t
    return ca.vertcat(*x)


def _sx_spd_inv(M):
    """``M⁻¹`` of a symmetric positive definite ``M`` as ``L⁻ᵀ D⁻¹ L⁻¹`` (by :func:`_sx_ldl`),
    exactly symmetric."""
    ca = _casadi()
    n = M.shape[0]
    L, d = _sx_ldl(M)
    X: list[list] = [[None] * n for _ in range(n)]  # X = L⁻¹, unit lower triangular
    for j in range(n):
        X[j][j] = ca.SX(1.0)
        for i in range(j + 1, n):
            t = -L[i][j]
            for k in range(j + 1, i):
                t = t - L[i][k] * X[k][j]
            X[i][j] = t
    out: list[list] = [[None] * n for _ in range(n)]
    for a in range(n):
        for b in range(a, n):  # (L⁻ᵀ D⁻¹ L⁻¹)_ab = Σ_k X_ka X_kb / d_k, k ≥ max(a, b)
            t = X[b][a] * X[b][b] / d[b]
            for k in range(b + 1, n):
                t = t + X[k][a] * X[k][b] / d[k]
            out[a][b] = out[b][a] = t
    return ca.vertcat(*[ca.horzcat(*row) for row in out])


def _sx_symmetric_singular_values(W, sweeps: int | None = None):
    """Singular values of a small symmetric positive semi-definite ``W`` (its upper triangle
    read): the magnitudes of its eigenvalues, by cyclic Jacobi rotations (``sweeps`` fixed
    sweeps: 5 up to 3 × 3, else 7, one more than reach machine precision on random and
    rank-deficient ``J Jᵀ``). A rotation updates two rows and columns, not two columns' norms
    and products: on the 3 × 3 ``J M⁻¹ Jᵀ``, 674 operations against :func:`_sx_singular_values`'
    1 569. Returned unsorted."""
    ca = _casadi()
    n = W.shape[0]
    sweeps = (5 if n <= 3 else 7) if sweeps is None else sweeps
    A = [[W[min(i, j), max(i, j)] for j in range(n)] for i in range(n)]
    for _ in range(sweeps):
        for p in range(n - 1):
            for q in range(p + 1, n):
                g = A[p][q]
                zeta = (A[q][q] - A[p][p]) / (2.0 * g + 1e-300)
                t = ca.sign(zeta) / (ca.fabs(zeta) + ca.sqrt(1.0 + zeta * zeta))
                t = ca.if_else(ca.fabs(g) <= 1e-300, 0.0, ca.if_else(zeta == 0.0, 1.0, t))
                c = 1.0 / ca.sqrt(1.0 + t * t)
                s = c * t
                A[p][p], A[q][q] = A[p][p] - t * g, A[q][q] + t * g
                A[p][q] = A[q][p] = ca.SX(0.0)
                for r in range(n):
                    if r not in (p, q):
                        rp, rq = A[r][p], A[r][q]
                        A[r][p] = A[p][r] = c * rp - s * rq
                        A[r][q] = A[q][r] = s * rp + c * rq
    return ca.vertcat(*[ca.fabs(A[i][i]) for i in range(n)])


def _sx_gather(table, idx):
    """``[table[k] for k in idx]`` for symbolic integer-valued indices.

    The table is held by a CasADi linear interpolant on the grid ``0 … len − 1`` (a call node,
    kept out of the ``SX`` graph; the same C in generated code). At an integer ``k`` it returns
    ``table[k]`` exactly: its weights are 1 and 0.
    """
    ca = _casadi()
    hit = _GATHERS.get(id(table))
    if hit is None or hit[0] is not table:
        values = np.asarray(table, dtype=float)
        f = ca.interpolant(f"table{len(_GATHERS)}", "linear", [np.arange(values.size, dtype=float)], values)
        hit = _GATHERS[id(table)] = (table, f)
    f = hit[1]
    return [f(k) for k in idx]


_GATHERS: dict[int, tuple] = {}


def _sx_norm(v):
    return _casadi().norm_2(v)


def _sx_scale_rows(d, A):
    return _casadi().diag(d) @ A


def _lazy(name: str):
    def call(*args):
        return getattr(_casadi(), name)(*args)

    call.__name__ = name
    return call


SYMBOLIC = SimpleNamespace(
    symbolic=True,
    sin=_lazy("sin"),
    cos=_lazy("cos"),
    sqrt=_lazy("sqrt"),
    fabs=_lazy("fabs"),
    fmin=_lazy("fmin"),
    fmax=_lazy("fmax"),
    floor=_lazy("floor"),
    select=_lazy("if_else"),
    vector=lambda items: _casadi().vertcat(*items),
    matrix=lambda rows: _casadi().vertcat(*[_casadi().horzcat(*r) for r in rows]),
    concat=lambda parts: _casadi().vertcat(*parts),
    vmax=_lazy("mmax"),
    vmin=_lazy("mmin"),
    gather=_sx_gather,
    zeros=lambda n: _casadi().SX.zeros(n) if isinstance(n, int) else _casadi().SX.zeros(*n),
    eye=lambda n: _casadi().SX.eye(n),
    inv=_lazy("inv"),
    spd_inv=_sx_spd_inv,
    spd_solve=_sx_spd_solve,
    scale_rows=_sx_scale_rows,
    norm=_sx_norm,
    exp3=_sx_exp3,
    log3=_sx_log3,
    singular_values=_sx_singular_values,
    symmetric_singular_values=_sx_symmetric_singular_values,
    const=lambda a: _casadi().DM(np.asarray(a, dtype=float)),
    expm1=_lazy("expm1"),
    take=lambda v, idx: v[[int(i) for i in idx], :],
    diag=_lazy("diag"),
    vabs=_lazy("fabs"),
    vsqrt=_lazy("sqrt"),
    maximum=_lazy("fmax"),
    minimum=_lazy("fmin"),
    where=_lazy("if_else"),
    vstack=lambda parts: _casadi().vertcat(*parts),
    row_norms=lambda A: _casadi().sqrt(_casadi().sum2(A * A)),
    div_rows=lambda A, d: A / _casadi().repmat(d, 1, A.shape[1]),
    scale_cols=lambda A, d: A * _casadi().repmat(_casadi().DM(np.asarray(d, dtype=float)).T, A.shape[0], 1),
)
"""Symbolic operations (CasADi ``SX``)."""


def ops_of(*xs: Any) -> SimpleNamespace:
    """:data:`SYMBOLIC` if any of ``xs`` is a CasADi expression, else :data:`NUMERIC`."""
    for x in xs:
        if is_symbolic(x):
            return SYMBOLIC
    return NUMERIC
