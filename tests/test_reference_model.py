"""Checks of the closed-form reference model, and of the package against it.

The first half only needs ``tests/reference_model.py`` (sympy + numpy): it makes sure
the reference itself is right (symmetry/definiteness, constraints, finite differences,
an independent body-by-body kinetic energy, the constrained (KKT) dynamics, power
balance and energy conservation).  The second half compares ``mobman_pin`` (Pinocchio)
with it at random states.

(``reference_model`` is imported from this directory, which pytest's default "prepend"
import mode puts on ``sys.path``.)
"""

from __future__ import annotations

import numpy as np
import pytest

from reference_model import N_Q, N_Z, PaperParams, ReferenceModel, reference_model

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick

SEED = 20240613
N_STATES = 64

# A more general parameter set (chassis COM ahead of the axle, fatter wheels, heavier
# arm) so that the self-checks also exercise terms that vanish with Table 2's values.
OTHER_PARAMS = PaperParams(d_c=0.07, I_wd=0.003, I_w=0.004, m_2=2.3, l_cm2=0.3, I_c=0.5)


def random_states(n: int, seed: int = SEED) -> list[tuple[np.ndarray, np.ndarray]]:
    """(q, ż) pairs: positions within ±3 m, angles within ±2 turns, rates within ±5 rad/s."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        q = np.concatenate([rng.uniform(-3.0, 3.0, 2), rng.uniform(-4 * np.pi, 4 * np.pi, 5)])
        dz = rng.uniform(-5.0, 5.0, N_Z)
        states.append((q, dz))
    return states


STATES = random_states(N_STATES)


@pytest.fixture(scope="module", params=["paper", "other"])
def ref(request) -> ReferenceModel:
    return reference_model() if request.param == "paper" else reference_model(OTHER_PARAMS)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1.0))


# ---------------------------------------------------------------------------------------
# Self-consistency of the reference
# ---------------------------------------------------------------------------------------


def test_parameters_default_to_table_2_and_can_be_changed():
    p = PaperParams()
    assert (p.r, p.b, p.l_a, p.m_c, p.M_w, p.I_c, p.I_w) == (0.0508, 0.182, 0.1, 17.25, 0.159, 0.297, 0.0002)
    assert (p.l_1, p.l_2, p.l_cm1, p.l_cm2, p.m_1, p.m_2, p.I_1, p.I_2) == (
        0.514,
        0.362,
        0.252,
        0.243,
        2.56,
        1.07,
        0.148,
        0.0228,
    )
    assert p.d_c == 0.0
    assert p.wheel_diameter_inertia == pytest.approx(0.159 * 0.0508**2 / 4, rel=1e-15)
    q, dz = STATES[0]
    heavy = reference_model({"m_2": 5.0})
    assert heavy.params.m_2 == 5.0
    assert not np.allclose(heavy.dynamics(q, dz).M, reference_model().dynamics(q, dz).M)
    assert reference_model() is reference_model(PaperParams())  # cached


def test_H_symmetric_positive_definite(ref):
    for q, _ in STATES:
        H = ref.H(q)
        assert H.shape == (N_Q, N_Q)
        np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(H).min() > 0
        # wheel spin inertias sit alone on their diagonal entries
        assert H[3, 3] == pytest.approx(ref.params.I_w, rel=1e-14)
        assert H[4, 4] == pytest.approx(ref.params.I_w, rel=1e-14)
        # the total mass on the translational block
        p = ref.params
        m_tot = p.m_c + 2 * p.M_w + p.m_1 + p.m_2
        np.testing.assert_allclose(H[:2, :2], m_tot * np.eye(2), rtol=1e-14, atol=1e-14)
        M = ref.dynamics(q, np.zeros(N_Z)).M
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


def test_constraints_and_null_space(ref):
    p = ref.params
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        assert d.A.shape == (3, N_Q) and d.S.shape == (N_Q, N_Z)
        np.testing.assert_allclose(d.A @ d.S, 0.0, atol=1e-15)
        assert np.linalg.matrix_rank(d.A) == 3
        np.testing.assert_array_equal(d.S[3:, :], np.eye(N_Z))
        # differential-drive kinematics written out directly
        phi = q[2]
        v = p.r * (dz[0] + dz[1]) / 2
        w = p.r * (dz[0] - dz[1]) / (2 * p.b)
        np.testing.assert_allclose(d.dq[:3], [v * np.cos(phi), v * np.sin(phi), w], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(d.dq, d.S @ dz, rtol=1e-15, atol=1e-15)
        # each wheel centre moves along the heading at r·θ̇ (rolling, no slip)
        heading = np.array([np.cos(phi), np.sin(phi)])
        left = np.array([-np.sin(phi), np.cos(phi)])
        for sign, rate in ((-1.0, dz[0]), (+1.0, dz[1])):  # right wheel at −b, left at +b
            v_wheel = d.dq[:2] + sign * p.b * w * (-heading)  # d/dt(±b·left) = ∓b ω heading
            np.testing.assert_allclose(v_wheel, p.r * rate * heading, rtol=1e-12, atol=1e-15)
            assert abs(v_wheel @ left) < 1e-15


def test_end_effector_position_formula(ref):
    p = ref.params
    for q, _ in STATES:
        x, y, phi, _, _, t1, t2 = q
        X = [
            x + p.l_a * np.cos(phi) + p.l_1 * np.cos(phi + t1) + p.l_2 * np.cos(phi + t1 + t2),
            y + p.l_a * np.sin(phi) + p.l_1 * np.sin(phi + t1) + p.l_2 * np.sin(phi + t1 + t2),
        ]
        np.testing.assert_allclose(ref.X(q), X, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(ref.dynamics(q, np.zeros(N_Z)).X, X, rtol=1e-14, atol=1e-14)


H_FD = 1e-6  # central-difference step; truncation ~h², rounding ~eps/h -> ~1e-10 absolute
FD_TOL = 1e-7


def test_J_matches_finite_differences_of_X(ref):
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        fd = (ref.X(q + H_FD * d.dq) - ref.X(q - H_FD * d.dq)) / (2 * H_FD)
        assert _rel(d.J @ dz, fd) < FD_TOL
        np.testing.assert_allclose(d.J, ref.J(q), rtol=1e-13, atol=1e-14)
        # column by column: moving one feasible velocity at a time
        for k in range(N_Z):
            e = np.zeros(N_Z)
            e[k] = 1.0
            dq = d.S @ e
            fd = (ref.X(q + H_FD * dq) - ref.X(q - H_FD * dq)) / (2 * H_FD)
            assert _rel(d.J[:, k], fd) < FD_TOL


def test_Jdot_dz_matches_finite_differences_of_J(ref):
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        Jdot = (ref.J(q + H_FD * d.dq) - ref.J(q - H_FD * d.dq)) / (2 * H_FD)
        assert _rel(d.Jdot_dz, Jdot @ dz) < FD_TOL
        Sdot = (ref.S(q + H_FD * d.dq) - ref.S(q - H_FD * d.dq)) / (2 * H_FD)
        assert _rel(d.Sdot, Sdot) < FD_TOL


def test_Jdot_dz_is_end_effector_acceleration_at_zero_zddot():
    """Second difference of X along the true motion with z̈ = 0 (ż frozen, q̇ = S(q) ż)."""
    ref = reference_model()
    h = 1e-4
    for q, dz in STATES[:16]:
        d = ref.dynamics(q, dz)

        def flow(q0, t, dz=dz):  # RK4 of q̇ = S(q) ż with ż constant, few sub-steps
            qq = q0.copy()
            n = 4
            dt = t / n
            for _ in range(n):
                k1 = ref.S(qq) @ dz
                k2 = ref.S(qq + dt / 2 * k1) @ dz
                k3 = ref.S(qq + dt / 2 * k2) @ dz
                k4 = ref.S(qq + dt * k3) @ dz
                qq = qq + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return qq

        acc = (ref.X(flow(q, h)) - 2 * ref.X(q) + ref.X(flow(q, -h))) / h**2
        assert _rel(d.Jdot_dz, acc) < 1e-5


def test_V_matches_lagrange_equations_by_finite_differences(ref):
    """V = Ḣ q̇ − ½ ∂(q̇ᵀ H q̇)/∂q, with H differentiated numerically (generic q̇, not constrained)."""
    rng = np.random.default_rng(SEED + 1)
    for q, _ in STATES:
        dq = rng.uniform(-5, 5, N_Q)
        Hdot = (ref.H(q + H_FD * dq) - ref.H(q - H_FD * dq)) / (2 * H_FD)
        grad = np.empty(N_Q)
        for k in range(N_Q):
            e = np.zeros(N_Q)
            e[k] = H_FD
            grad[k] = (dq @ ref.H(q + e) @ dq - dq @ ref.H(q - e) @ dq) / (2 * H_FD)
        expected = Hdot @ dq - 0.5 * grad
        assert _rel(ref.V(q, dq), expected) < FD_TOL
        assert ref.kinetic_energy_q(q, dq) == pytest.approx(0.5 * dq @ ref.H(q) @ dq, rel=1e-13)


def _body_by_body_kinetic_energy(p: PaperParams, q: np.ndarray, dq: np.ndarray) -> float:
    """T from the robot description, in plain numpy.

    Body-point velocities are directional derivatives ∂p/∂q · q̇ taken by complex step
    (p(q + i h q̇).imag / h, exact to round-off for analytic p), so nothing here shares code
    or algebra with the sympy derivation beyond the robot description itself.
    """

    def points(q):
        x, y, phi, _, _, t1, t2 = q
        mid = np.array([x, y])
        heading = np.array([np.cos(phi), np.sin(phi)])
        left = np.array([-np.sin(phi), np.cos(phi)])
        j1 = mid + p.l_a * heading
        e1 = np.array([np.cos(phi + t1), np.sin(phi + t1)])
        e2 = np.array([np.cos(phi + t1 + t2), np.sin(phi + t1 + t2)])
        return [
            mid + p.d_c * heading,
            mid - p.b * left,
            mid + p.b * left,
            j1 + p.l_cm1 * e1,
            j1 + p.l_1 * e1 + p.l_cm2 * e2,
        ]

    masses = [p.m_c, p.M_w, p.M_w, p.m_1, p.m_2]
    h = 1e-30
    T = 0.0
    for m, pc in zip(masses, points(q + 1j * h * dq), strict=True):
        v = pc.imag / h
        T += 0.5 * m * v @ v
    w = dq[2]
    T += 0.5 * (p.I_c + 2 * p.wheel_diameter_inertia) * w**2
    T += 0.5 * p.I_w * (dq[3] ** 2 + dq[4] ** 2)
    T += 0.5 * p.I_1 * (w + dq[5]) ** 2 + 0.5 * p.I_2 * (w + dq[5] + dq[6]) ** 2
    return T


def test_kinetic_energy_independent_of_sympy(ref):
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        assert d.T == pytest.approx(0.5 * dz @ d.M @ dz, rel=1e-13)
        assert d.T == pytest.approx(0.5 * d.dq @ d.H @ d.dq, rel=1e-13)
        assert ref.kinetic_energy(q, dz) == pytest.approx(d.T, rel=1e-15)
        assert d.T == pytest.approx(_body_by_body_kinetic_energy(ref.params, q, d.dq), rel=1e-12)


def test_M_and_C_invariant_under_base_pose_and_wheel_angles(ref):
    """The reduced model cannot depend on where the robot is, its heading, or the wheel angles."""
    rng = np.random.default_rng(SEED + 2)
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        q2 = q.copy()
        q2[:5] = rng.uniform(-10, 10, 5)
        d2 = ref.dynamics(q2, dz)
        assert _rel(d2.M, d.M) < 1e-13
        assert _rel(d2.C, d.C) < 1e-13


def test_reduced_dynamics_matches_constrained_lagrange_multipliers(ref):
    """Solve eq. 1 with the multipliers (KKT system) and compare with M z̈ + C = τ."""
    rng = np.random.default_rng(SEED + 3)
    E = np.vstack([np.zeros((3, N_Z)), np.eye(N_Z)])  # inputs on θ_R, θ_L, θ_1, θ_2
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        tau = rng.uniform(-10, 10, N_Z)
        np.testing.assert_allclose(d.S.T @ E, np.eye(N_Z), atol=1e-15)
        Adot_dq = (ref.A(q + H_FD * d.dq) - ref.A(q - H_FD * d.dq)) / (2 * H_FD) @ d.dq
        K = np.block([[d.H, d.A.T], [d.A, np.zeros((3, 3))]])
        sol = np.linalg.solve(K, np.concatenate([E @ tau - d.V, -Adot_dq]))
        ddq = sol[:N_Q]
        ddz = ref.forward_dynamics(q, dz, tau)
        assert _rel(ddz, ddq[3:]) < 1e-7
        assert _rel(d.S @ ddz + d.Sdot @ dz, ddq) < 1e-7
        # the resulting q̈ = S z̈ + Ṡ ż satisfies the differentiated constraint A q̈ + Ȧ q̇ = 0
        assert np.linalg.norm(d.A @ (d.S @ ddz + d.Sdot @ dz) + Adot_dq) < 1e-8
        np.testing.assert_array_equal(d.G, np.zeros(N_Z))


def test_power_balance(ref):
    """dT/dt = τ·ż along the reduced dynamics, i.e. ½ żᵀ Ṁ ż = żᵀ C (no work by constraints)."""
    for q, dz in STATES:
        d = ref.dynamics(q, dz)
        Mdot = (ref.dynamics(q + H_FD * d.dq, dz).M - ref.dynamics(q - H_FD * d.dq, dz).M) / (2 * H_FD)
        lhs, rhs = 0.5 * dz @ Mdot @ dz, dz @ d.C
        assert abs(lhs - rhs) <= FD_TOL * max(abs(rhs), 1.0)


def test_energy_conservation_rk4():
    """M z̈ = −C from the paper's initial pose, RK4 over 2 s at dt = 1e-4: |ΔT|/T ≤ 1e-8."""
    ref = reference_model()
    q = np.array([0.0, 0.0, np.pi / 2, 0.0, 0.0, np.pi / 4, -np.pi / 2])
    dz = np.array([4.0, -2.5, 1.5, -3.0])
    dt, n_steps = 1e-4, 20_000
    f = ref.state_derivative
    T0 = ref.kinetic_energy(q, dz)
    worst = 0.0
    for i in range(n_steps):
        k1q, k1z = f(q, dz)
        k2q, k2z = f(q + dt / 2 * k1q, dz + dt / 2 * k1z)
        k3q, k3z = f(q + dt / 2 * k2q, dz + dt / 2 * k2z)
        k4q, k4z = f(q + dt * k3q, dz + dt * k3z)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dz = dz + dt / 6 * (k1z + 2 * k2z + 2 * k3z + k4z)
        if i % 100 == 99:
            worst = max(worst, abs(ref.kinetic_energy(q, dz) - T0) / T0)
    # the motion is not trivial: the arm has swung and the base has turned
    assert abs(q[2] - np.pi / 2) > 0.1 and abs(q[5] - np.pi / 4) > 0.1
    assert worst <= 1e-8, f"relative kinetic-energy drift {worst:.3e}"


# ---------------------------------------------------------------------------------------
# The package against the reference
# ---------------------------------------------------------------------------------------
#
# Tolerance: ‖a − b‖ ≤ 1e-9 · max(‖b‖, 1) (Frobenius norm, b = reference).  Both sides are
# double-precision evaluations of the same smooth functions by different routes (closed-form
# sympy vs Pinocchio's CRBA/RNEA and the package's projection), so they should agree to a
# few 1e-15 relative, times modest condition numbers (cond(M) is O(10²)).  1e-9 leaves six
# orders of magnitude of margin for round-off yet is far below any modelling discrepancy:
# the smallest physical contributions (I_w = 2e-4, M_w r²/4 ≈ 1e-4 kg·m²) change M by
# ≳ 1e-4.  The floor of 1 turns the test absolute for entries that are small or zero (G, C
# at low speed), where a relative test would demand agreement below round-off.

PKG_TOL = 1e-9
PKG_STATES = random_states(N_STATES, seed=SEED + 100)


@pytest.fixture(scope="session")
def robot():
    import mobman_pin  # the package may not exist yet: the comparison tests then error here

    return mobman_pin.load_paper_robot()


@pytest.fixture(scope="module")
def paper_ref() -> ReferenceModel:
    return reference_model()


def _compare(name: str, got_and_ref, shape: tuple[int, ...]) -> None:
    """Check shapes and the norm-relative error at every state; report the worst state."""
    failures = []
    worst = (-1.0, None)
    for i, (q, dz, got, want) in enumerate(got_and_ref):
        got = np.asarray(got, dtype=float)
        if got.shape != shape:
            failures.append(f"state {i}: shape {got.shape}, expected {shape}")
            continue
        err = float(np.linalg.norm(got - want))
        scale = max(float(np.linalg.norm(want)), 1.0)
        if err / scale > worst[0]:
            worst = (err / scale, i)
        if not np.all(np.isfinite(got)) or err > PKG_TOL * scale:
            k = np.unravel_index(np.argmax(np.abs(got - want)), shape)
            failures.append(
                f"state {i}: ‖Δ‖={err:.3e} (‖ref‖={np.linalg.norm(want):.3e}), worst entry {k}: "
                f"package {got[k]!r} vs reference {want[k]!r}\n    q={q.tolist()}\n    dz={dz.tolist()}"
            )
    msg = f"{name}: {len(failures)}/{len(got_and_ref)} states fail (tol {PKG_TOL:g}·max(‖ref‖,1))"
    assert not failures, msg + "\n  " + "\n  ".join(failures[:5])
    assert worst[1] is not None


DYN_FIELDS = {"M": (N_Z, N_Z), "C": (N_Z,), "G": (N_Z,), "J": (2, N_Z), "Jdot_dz": (2,), "S": (N_Q, N_Z)}


@pytest.mark.parametrize("field", list(DYN_FIELDS))
def test_package_dynamics_field(robot, paper_ref, field):
    rows = []
    for q, dz in PKG_STATES:
        d = robot.dynamics(q.copy(), dz.copy())
        rows.append((q, dz, getattr(d, field), getattr(paper_ref.dynamics(q, dz), field)))
    _compare(f"dynamics().{field}", rows, DYN_FIELDS[field])


def test_package_constraint_matrix(robot, paper_ref):
    rows = [(q, dz, robot.constraint_matrix(q.copy()), paper_ref.A(q)) for q, dz in PKG_STATES]
    _compare("constraint_matrix", rows, (3, N_Q))


def test_package_end_effector_position(robot, paper_ref):
    rows = [(q, dz, robot.end_effector_position(q.copy()), paper_ref.X(q)) for q, dz in PKG_STATES]
    _compare("end_effector_position", rows, (2,))


def test_package_forward_dynamics(robot, paper_ref):
    rng = np.random.default_rng(SEED + 200)
    rows = []
    for q, dz in PKG_STATES:
        tau = rng.uniform(-10.0, 10.0, N_Z)
        rows.append(
            (
                q,
                dz,
                robot.forward_dynamics(q.copy(), dz.copy(), tau.copy()),
                paper_ref.forward_dynamics(q, dz, tau),
            )
        )
    _compare("forward_dynamics", rows, (N_Z,))


# Not part of the required API: checked when the package provides them.


def test_package_unconstrained_H_and_V(robot, paper_ref):
    if not hasattr(robot, "unconstrained_dynamics"):
        pytest.skip("package has no unconstrained_dynamics()")
    rng = np.random.default_rng(SEED + 300)
    rows_H, rows_V = [], []
    for q, dz in PKG_STATES:
        dq = rng.uniform(-5.0, 5.0, N_Q)  # any q̇, not only a feasible one
        u = robot.unconstrained_dynamics(q.copy(), dq.copy())
        rows_H.append((q, dz, u.H, paper_ref.H(q)))
        rows_V.append((q, dz, u.V, paper_ref.V(q, dq)))
    _compare("unconstrained_dynamics().H", rows_H, (N_Q, N_Q))
    _compare("unconstrained_dynamics().V", rows_V, (N_Q,))


def test_package_kinetic_energy(robot, paper_ref):
    if not hasattr(robot, "kinetic_energy"):
        pytest.skip("package has no kinetic_energy()")
    rows = [
        (
            q,
            dz,
            np.atleast_1d(robot.kinetic_energy(q.copy(), dz.copy())),
            np.atleast_1d(paper_ref.kinetic_energy(q, dz)),
        )
        for q, dz in PKG_STATES
    ]
    _compare("kinetic_energy", rows, (1,))
