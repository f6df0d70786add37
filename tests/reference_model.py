"""Independent closed-form model of the paper's mobile manipulator (no Pinocchio).

The robot of "A Fuzzy Backstepping Control of a Mobile Manipulator with Torque Limits
Avoidance" (Sec. 2, Table 2) is derived here with sympy, by Lagrange in world
coordinates, and lambdified once to numpy.  It is the yardstick the package's
Pinocchio-based dynamics are checked against, so it shares no code with the package.

Conventions (the same ones the package's URDF follows):

* q = [x, y, φ, θ_R, θ_L, θ_1, θ_2] (n = 7): (x, y) is the midpoint of the wheel axle,
  φ the heading (platform forward axis measured from world x), θ_R/θ_L the wheel
  angles, θ_1 the first arm joint (from the heading), θ_2 the second (from link 1).
* ż = [θ̇_R, θ̇_L, θ̇_1, θ̇_2] (h = 4), q̇ = S(q) ż.
* b is HALF the axle track; the right wheel is at −b along the platform's left axis.
  v = r(θ̇_R + θ̇_L)/2, ω = φ̇ = r(θ̇_R − θ̇_L)/(2b).
* A(q) q̇ = 0 with rows: no lateral slip, right wheel rolls, left wheel rolls.
* Motion is planar, gravity along −z, so the potential energy is constant and G = 0.

Kinetic energy (all bodies):

* chassis, mass m_c at (x, y) + d_c·heading (d_c = 0 in the paper), yaw inertia I_c;
* each wheel, mass M_w at its centre, spin inertia I_w about the axle and I_wd
  (default M_w r²/4) about a diameter, which is the inertia it adds in yaw; the wheel's
  angular velocity φ̇ e_z + θ̇ e_axle is along two principal axes, so there is no cross
  term between spin and yaw;
* link 1, mass m_1 at joint1 + l_cm1·e(φ+θ_1), yaw inertia I_1 about its COM, angular
  rate φ̇ + θ̇_1; joint 1 is at (x, y) + l_a·heading;
* link 2, mass m_2 at joint1 + l_1·e(φ+θ_1) + l_cm2·e(φ+θ_1+θ_2), inertia I_2, angular
  rate φ̇ + θ̇_1 + θ̇_2.

Then H(q) = ∂²T/∂q̇², V_i = Σ_jk Γ_ijk q̇_j q̇_k with the Christoffel symbols of the
first kind Γ_ijk = ½(∂H_ij/∂q_k + ∂H_ik/∂q_j − ∂H_jk/∂q_i), and the reduced model (eq. 6)
M = Sᵀ H S, C = Sᵀ(H Ṡ ż + V(q, S ż)), G = 0.  τ = Sᵀ E T = T because the inputs act
directly on θ_R, θ_L, θ_1, θ_2 and the lower 4×4 block of S is the identity.

Usage::

    ref = reference_model()               # Table 2 parameters, compiled once
    d = ref.dynamics(q, dz)               # RefDynamics with H, V, A, S, Sdot, M, C, G, ...
    ddz = ref.forward_dynamics(q, dz, tau)
    ref2 = reference_model(PaperParams(m_2=2.0))   # other values, no re-derivation
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.simplify.fu import TR8

N_Q = 7
N_Z = 4
N_CONSTRAINTS = 3

Q_NAMES = ("x", "y", "phi", "theta_R", "theta_L", "theta_1", "theta_2")
DZ_NAMES = ("dtheta_R", "dtheta_L", "dtheta_1", "dtheta_2")


@dataclass(frozen=True)
class PaperParams:
    """Geometric and inertial parameters (SI units); defaults are the paper's Table 2.

    ``I_wd`` is the wheel's inertia about a diameter (its contribution to the yaw
    inertia); ``None`` means the thin-disc value M_w r²/4.  ``d_c`` is the distance of the
    chassis COM ahead of the axle midpoint (0 in the paper; kept as a parameter so that
    the self-checks can exercise a more general model).
    """

    r: float = 0.0508
    b: float = 0.182
    l_a: float = 0.1
    m_c: float = 17.25
    I_c: float = 0.297
    d_c: float = 0.0
    M_w: float = 0.159
    I_w: float = 0.0002
    I_wd: float | None = None
    l_1: float = 0.514
    l_cm1: float = 0.252
    m_1: float = 2.56
    I_1: float = 0.148
    l_2: float = 0.362
    l_cm2: float = 0.243
    m_2: float = 1.07
    I_2: float = 0.0228

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> PaperParams:
        return cls(**values)

    def as_dict(self) -> dict[str, float]:
        d = dataclasses.asdict(self)
        d["I_wd"] = self.wheel_diameter_inertia
        return d

    @property
    def wheel_diameter_inertia(self) -> float:
        return self.M_w * self.r**2 / 4.0 if self.I_wd is None else float(self.I_wd)

    def vector(self) -> np.ndarray:
        """Values in the order of :data:`PARAM_NAMES` (the lambdified functions' last argument)."""
        d = self.as_dict()
        return np.array([float(d[name]) for name in PARAM_NAMES])


PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PaperParams))


@dataclass(frozen=True)
class RefDynamics:
    """Everything the reference model gives at one state (q, ż)."""

    q: np.ndarray  # (7,)
    dz: np.ndarray  # (4,)
    dq: np.ndarray  # (7,) q̇ = S ż
    H: np.ndarray  # (7, 7) inertia matrix of eq. 1
    V: np.ndarray  # (7,) Coriolis/centripetal vector of eq. 1 at q̇ = S ż
    A: np.ndarray  # (3, 7) constraint matrix
    S: np.ndarray  # (7, 4) null-space matrix, A S = 0
    Sdot: np.ndarray  # (7, 4) dS/dt along q̇ = S ż
    M: np.ndarray  # (4, 4) Sᵀ H S
    C: np.ndarray  # (4,) Sᵀ (H Ṡ ż + V)
    G: np.ndarray  # (4,) zeros (planar motion)
    J: np.ndarray  # (2, 4) ∂X/∂q · S
    Jdot_dz: np.ndarray  # (2,) J̇ ż (end-effector acceleration when z̈ = 0)
    X: np.ndarray  # (2,) end-effector position
    T: float  # kinetic energy ½ q̇ᵀ H q̇


@dataclass(frozen=True)
class _Compiled:
    """Lambdified numpy functions; the last argument of each is the parameter vector."""

    H: Callable  # (q, p) -> (7, 7)
    V: Callable  # (q, dq, p) -> (7, 1), generic q̇
    T: Callable  # (q, dq, p) -> scalar, generic q̇
    A: Callable  # (q, p) -> (3, 7)
    S: Callable  # (q, p) -> (7, 4)
    X: Callable  # (q, p) -> (2, 1)
    Jq: Callable  # (q, p) -> (2, 7)  ∂X/∂q
    all: Callable  # (q, dz, p) -> tuple for RefDynamics
    rhs: Callable  # (q, dz, p) -> (S ż, M, C)  fast path for integration
    symbols: dict  # the sympy objects, for inspection


def _trig_expand(ex: sp.Expr) -> sp.Expr:
    """Cheap, exact simplification: expand, products of sin/cos to sums (TR8), expand.

    It turns e.g. cos²φ + sin²φ into 1 and cos φ cos(φ+θ) + sin φ sin(φ+θ) into cos θ,
    far faster than ``trigsimp``.
    """
    return sp.expand(TR8(sp.expand(ex)))


def _derive() -> _Compiled:
    q = sp.symbols(Q_NAMES, real=True)
    dq = sp.symbols(tuple("d" + n for n in Q_NAMES), real=True)
    dz = sp.symbols(DZ_NAMES, real=True)
    p = sp.symbols(PARAM_NAMES, real=True)
    P = dict(zip(PARAM_NAMES, p, strict=True))
    x, y, phi, _thR, _thL, th1, th2 = q
    qv, dqv, dzv = sp.Matrix(q), sp.Matrix(dq), sp.Matrix(dz)

    def e(angle: sp.Expr) -> sp.Matrix:
        return sp.Matrix([sp.cos(angle), sp.sin(angle)])

    heading = e(phi)
    left = sp.Matrix([-sp.sin(phi), sp.cos(phi)])
    mid = sp.Matrix([x, y])
    joint1 = mid + P["l_a"] * heading
    elbow = joint1 + P["l_1"] * e(phi + th1)

    # (mass, COM position in the world plane)
    masses = [
        (P["m_c"], mid + P["d_c"] * heading),
        (P["M_w"], mid - P["b"] * left),  # right wheel
        (P["M_w"], mid + P["b"] * left),  # left wheel
        (P["m_1"], joint1 + P["l_cm1"] * e(phi + th1)),
        (P["m_2"], elbow + P["l_cm2"] * e(phi + th1 + th2)),
    ]
    # (inertia, angular rate as a row of coefficients on q̇)
    unit = sp.eye(N_Q)
    rate_phi, rate_R, rate_L, rate_1, rate_2 = (unit[i, :] for i in (2, 3, 4, 5, 6))
    rotations = [
        (P["I_c"], rate_phi),  # chassis yaw
        (P["I_wd"], rate_phi),  # right wheel about a diameter (yaw)
        (P["I_wd"], rate_phi),  # left wheel about a diameter (yaw)
        (P["I_w"], rate_R),  # right wheel spin
        (P["I_w"], rate_L),  # left wheel spin
        (P["I_1"], rate_phi + rate_1),
        (P["I_2"], rate_phi + rate_1 + rate_2),
    ]

    # H = Σ m Jvᵀ Jv + Σ I jωᵀ jω; identical to ∂²T/∂q̇² for T = Σ ½ m|v|² + ½ I ω².
    H = sp.zeros(N_Q, N_Q)
    for m, pos in masses:
        Jv = pos.jacobian(qv)
        H += m * (Jv.T * Jv)
    for inertia, row in rotations:
        H += inertia * (row.T * row)
    H = H.applyfunc(_trig_expand)
    T = sp.Rational(1, 2) * (dqv.T * H * dqv)[0, 0]

    # Christoffel symbols of the first kind -> V(q, q̇)
    dH = [H.diff(qk) for qk in q]
    V = sp.zeros(N_Q, 1)
    for i in range(N_Q):
        acc = sp.Integer(0)
        for j in range(N_Q):
            for k in range(N_Q):
                gamma = (dH[k][i, j] + dH[j][i, k] - dH[i][j, k]) / 2
                if gamma != 0:
                    acc += gamma * dq[j] * dq[k]
        V[i] = sp.expand(acc)

    r, b = P["r"], P["b"]
    A = sp.Matrix(
        [
            [-sp.sin(phi), sp.cos(phi), 0, 0, 0, 0, 0],
            [sp.cos(phi), sp.sin(phi), b, -r, 0, 0, 0],
            [sp.cos(phi), sp.sin(phi), -b, 0, -r, 0, 0],
        ]
    )
    S = sp.Matrix(
        [
            [r / 2 * sp.cos(phi), r / 2 * sp.cos(phi), 0, 0],
            [r / 2 * sp.sin(phi), r / 2 * sp.sin(phi), 0, 0],
            [r / (2 * b), -r / (2 * b), 0, 0],
            [1, 0, 0, 0],
            [0, 1, 0, 0],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
        ]
    )
    dq_z = S * dzv  # q̇ = S ż
    along = dict(zip(dq, dq_z, strict=True))

    def ddt(mat: sp.Matrix) -> sp.Matrix:
        """Time derivative of a q-dependent matrix along q̇ = S ż."""
        out = sp.zeros(*mat.shape)
        for k in range(N_Q):
            out += mat.diff(q[k]) * dq_z[k]
        return out

    Sdot = ddt(S)
    V_z = V.subs(along)
    # Product-to-sum and expansion cancel the heading φ out of M and C (they only
    # depend on θ_1, θ_2), which keeps the lambdified code short.
    M = (S.T * H * S).applyfunc(_trig_expand)
    C = (S.T * (H * Sdot * dzv + V_z)).applyfunc(_trig_expand)
    X = elbow + P["l_2"] * e(phi + th1 + th2)
    Jq = X.jacobian(qv)
    J = Jq * S
    Jdot_dz = ddt(J) * dzv
    T_z = sp.Rational(1, 2) * (dq_z.T * H * dq_z)[0, 0]

    def lam(args, expr):
        return sp.lambdify(args, expr, modules="numpy", cse=True)

    qa, qda, pa = list(q), list(dq), list(p)
    za = list(dz)
    compiled = _Compiled(
        H=lam([qa, pa], H),
        V=lam([qa, qda, pa], V),
        T=lam([qa, qda, pa], T),
        A=lam([qa, pa], A),
        S=lam([qa, pa], S),
        X=lam([qa, pa], X),
        Jq=lam([qa, pa], Jq),
        all=lam([qa, za, pa], (dq_z, H, V_z, A, S, Sdot, M, C, J, Jdot_dz, X, T_z)),
        rhs=lam([qa, za, pa], (dq_z, M, C)),
        symbols={
            "q": q,
            "dq": dq,
            "dz": dz,
            "p": p,
            "H": H,
            "V": V,
            "T": T,
            "A": A,
            "S": S,
            "Sdot": Sdot,
            "M": M,
            "C": C,
            "X": X,
            "J": J,
            "Jdot_dz": Jdot_dz,
        },
    )
    return compiled


@functools.lru_cache(maxsize=1)
def compiled() -> _Compiled:
    """The symbolic derivation and lambdification, done once per process."""
    return _derive()


def _vec(a, n: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {a.shape}")
    return a


class ReferenceModel:
    """Closed-form dynamics of the paper's robot for one parameter set."""

    def __init__(self, params: PaperParams | dict | None = None) -> None:
        if params is None:
            params = PaperParams()
        elif isinstance(params, dict):
            params = PaperParams.from_dict(params)
        self.params = params
        self._p = params.vector()
        self._f = compiled()

    # --- configuration-space (n = 7) quantities -------------------------------------
    def H(self, q) -> np.ndarray:
        return np.asarray(self._f.H(_vec(q, N_Q, "q"), self._p), dtype=float)

    def V(self, q, dq) -> np.ndarray:
        """Coriolis/centripetal vector of eq. 1 for an arbitrary q̇ (7,)."""
        V = self._f.V(_vec(q, N_Q, "q"), _vec(dq, N_Q, "dq"), self._p)
        return np.asarray(V, dtype=float).reshape(N_Q)

    def kinetic_energy_q(self, q, dq) -> float:
        return float(self._f.T(_vec(q, N_Q, "q"), _vec(dq, N_Q, "dq"), self._p))

    def A(self, q) -> np.ndarray:
        return np.asarray(self._f.A(_vec(q, N_Q, "q"), self._p), dtype=float)

    def S(self, q) -> np.ndarray:
        return np.asarray(self._f.S(_vec(q, N_Q, "q"), self._p), dtype=float)

    def X(self, q) -> np.ndarray:
        return np.asarray(self._f.X(_vec(q, N_Q, "q"), self._p), dtype=float).reshape(2)

    def Jq(self, q) -> np.ndarray:
        """∂X/∂q (2, 7)."""
        return np.asarray(self._f.Jq(_vec(q, N_Q, "q"), self._p), dtype=float)

    def J(self, q) -> np.ndarray:
        """J = ∂X/∂q · S (2, 4)."""
        return self.Jq(q) @ self.S(q)

    # --- feasible-motion-space (h = 4) quantities -----------------------------------
    def dynamics(self, q, dz) -> RefDynamics:
        q = _vec(q, N_Q, "q")
        dz = _vec(dz, N_Z, "dz")
        dq, H, V, A, S, Sdot, M, C, J, Jdd, X, T = self._f.all(q, dz, self._p)

        def arr(a, shape):
            return np.asarray(a, dtype=float).reshape(shape)

        return RefDynamics(
            q=q.copy(),
            dz=dz.copy(),
            dq=arr(dq, (N_Q,)),
            H=arr(H, (N_Q, N_Q)),
            V=arr(V, (N_Q,)),
            A=arr(A, (N_CONSTRAINTS, N_Q)),
            S=arr(S, (N_Q, N_Z)),
            Sdot=arr(Sdot, (N_Q, N_Z)),
            M=arr(M, (N_Z, N_Z)),
            C=arr(C, (N_Z,)),
            G=np.zeros(N_Z),
            J=arr(J, (2, N_Z)),
            Jdot_dz=arr(Jdd, (2,)),
            X=arr(X, (2,)),
            T=float(T),
        )

    def M(self, q) -> np.ndarray:
        return self.dynamics(q, np.zeros(N_Z)).M

    def C(self, q, dz) -> np.ndarray:
        return self.dynamics(q, dz).C

    def G(self, q) -> np.ndarray:
        _vec(q, N_Q, "q")
        return np.zeros(N_Z)

    def Sdot(self, q, dz) -> np.ndarray:
        return self.dynamics(q, dz).Sdot

    def Jdot_dz(self, q, dz) -> np.ndarray:
        return self.dynamics(q, dz).Jdot_dz

    def kinetic_energy(self, q, dz) -> float:
        """T(q, ż) = ½ żᵀ M ż."""
        return self.dynamics(q, dz).T

    def forward_dynamics(self, q, dz, tau) -> np.ndarray:
        """z̈ = M⁻¹ (τ − C − G)."""
        d = self.dynamics(q, dz)
        return np.linalg.solve(d.M, _vec(tau, N_Z, "tau") - d.C - d.G)

    def state_derivative(self, q, dz, tau=None) -> tuple[np.ndarray, np.ndarray]:
        """(q̇, z̈) for the reduced dynamics; the fast path used by integrators."""
        dq, M, C = self._f.rhs(q, dz, self._p)
        rhs = -np.asarray(C, dtype=float).reshape(N_Z)
        if tau is not None:
            rhs = rhs + tau
        return np.asarray(dq, dtype=float).reshape(N_Q), np.linalg.solve(np.asarray(M, dtype=float), rhs)


@functools.lru_cache(maxsize=16)
def _cached_model(params: PaperParams) -> ReferenceModel:
    return ReferenceModel(params)


def reference_model(params: PaperParams | dict | None = None) -> ReferenceModel:
    """Cached :class:`ReferenceModel` (the sympy derivation itself is shared by all)."""
    if params is None:
        params = PaperParams()
    elif isinstance(params, dict):
        params = PaperParams.from_dict(params)
    return _cached_model(params)
