"""Batched Newmark engine: closed forms, convergence order, energy, complex columns, ODE cross-check."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tbsym.errors import InputError
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.harmonic import harmonic_steady_state
from tbsym.solve.engine.linear_system import CallbackSystem, ConstantSystem, FactoredLoad, OutputMatrices
from tbsym.solve.engine.newmark_stability import NonFiniteStateError


def record_displacement(system, t, u0=None, v0=None, **kwargs):
    history = []
    newmark(system, t, u0, v0, observe=lambda step, _t, u, v, a: history.append(u.copy()), **kwargs)
    return np.array(history)


def sdof_forced_exact(t, m, c, k, force, frequency, u0, v0):
    """Closed form of m·ü + c·u̇ + k·u = force·cos(frequency·t) from (u0, v0)."""
    omega = np.sqrt(k / m)
    zeta = c / (2.0 * np.sqrt(k * m))
    damped = omega * np.sqrt(1.0 - zeta**2)
    gain = force / (k - m * frequency**2 + 1j * c * frequency)
    particular = (gain * np.exp(1j * frequency * t)).real
    particular_u0 = gain.real
    particular_v0 = (1j * frequency * gain).real
    a = u0 - particular_u0
    b = (v0 - particular_v0 + zeta * omega * a) / damped
    return particular + np.exp(-zeta * omega * t) * (a * np.cos(damped * t) + b * np.sin(damped * t))


def test_sdof_free_vibration_matches_closed_form():
    m, k, zeta = 2.0, 800.0, 0.03
    omega = np.sqrt(k / m)
    c = 2.0 * zeta * np.sqrt(k * m)
    period = 2.0 * np.pi / omega
    t = np.linspace(0.0, 5.0 * period, 1001)  # 200 steps per period
    u = record_displacement(ConstantSystem([[m]], [[c]], [[k]]), t, [[0.01]], [[0.2]])[:, 0, 0]
    exact = sdof_forced_exact(t, m, c, k, 0.0, 1.0, 0.01, 0.2)
    assert np.max(np.abs(u - exact)) < 0.01 * np.max(np.abs(exact))


def test_harmonic_forcing_from_rest_matches_closed_form():
    m, c, k = 1.0, 0.4, 100.0
    frequency, force = 7.0, 3.0
    t = np.linspace(0.0, 20.0, 8001)
    system = ConstantSystem([[m]], [[c]], [[k]], loads=lambda time: np.array([[force * np.cos(frequency * time)]]))
    u = record_displacement(system, t)[:, 0, 0]
    exact = sdof_forced_exact(t, m, c, k, force, frequency, 0.0, 0.0)
    assert np.max(np.abs(u - exact)) < 0.01 * np.max(np.abs(exact))


def test_halving_the_step_shows_second_order_convergence():
    m, c, k = 1.0, 0.5, 400.0
    frequency, force = 13.0, 1.0
    system = ConstantSystem([[m]], [[c]], [[k]], loads=lambda time: np.array([[force * np.cos(frequency * time)]]))
    errors = []
    for n_steps in (200, 400, 800):
        t = np.linspace(0.0, 4.0, n_steps + 1)
        u = record_displacement(system, t, [[0.001]], [[0.0]])[:, 0, 0]
        errors.append(np.max(np.abs(u - sdof_forced_exact(t, m, c, k, force, frequency, 0.001, 0.0))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.1), orders


def test_undamped_free_vibration_keeps_energy_over_many_periods():
    rng = np.random.default_rng(1)
    n = 6
    root = rng.standard_normal((n, n))
    M = np.diag(rng.uniform(1.0, 3.0, n))
    K = root @ root.T + n * np.eye(n)
    highest = np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    lowest = np.sqrt(np.min(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    t = np.arange(0, 4001) * (0.5 / highest)  # coarse: ωmax·Δt = 0.5
    u0 = rng.standard_normal((n, 3))
    v0 = rng.standard_normal((n, 3))
    energies = []

    def observe(step, _t, u, v, a):
        energies.append(0.5 * np.einsum("ij,ik,kj->j", v, M, v) + 0.5 * np.einsum("ij,ik,kj->j", u, K, u))

    newmark(ConstantSystem(M, np.zeros((n, n)), K), t, u0, v0, observe=observe)
    energies = np.array(energies)
    assert t[-1] * lowest / (2 * np.pi) > 50  # many periods of the slowest mode
    assert np.max(np.abs(energies / energies[0] - 1.0)) < 1e-10


def test_complex_columns_equal_real_and_imaginary_parts_run_separately():
    rng = np.random.default_rng(2)
    n, ncols = 5, 4
    root = rng.standard_normal((n, n))
    M = np.eye(n) + 0.1 * (root @ root.T)
    K = 50.0 * (root @ root.T) + 10.0 * np.eye(n)
    C = 0.01 * K + 0.2 * M
    pattern = rng.standard_normal((n, 2))
    amplitude = rng.standard_normal((2, ncols)) + 1j * rng.standard_normal((2, ncols))
    frequencies = np.array([1.0, 3.0, 5.0, 8.0])

    def complex_loads(time):
        return FactoredLoad(pattern, amplitude * np.exp(1j * frequencies * time))

    u0 = rng.standard_normal((n, ncols)) + 1j * rng.standard_normal((n, ncols))
    t = np.linspace(0.0, 3.0, 601)
    together = record_displacement(ConstantSystem(M, C, K, loads=complex_loads), t, u0)
    def part_loads(part):
        return lambda time: FactoredLoad(pattern, part(complex_loads(time).coefficients))

    parts = [
        record_displacement(ConstantSystem(M, C, K, loads=part_loads(part)), t, part(u0))
        for part in (np.real, np.imag)
    ]
    assert np.max(np.abs(together - (parts[0] + 1j * parts[1]))) < 1e-12 * np.max(np.abs(together))


def test_time_varying_stiffness_matches_solve_ivp():
    M = np.diag([1.0, 2.0])
    C = np.array([[0.3, -0.1], [-0.1, 0.2]])

    def stiffness(time):
        k2 = 80.0 * (1.0 + 0.5 * np.sin(1.3 * time))
        return np.array([[150.0 + k2, -k2], [-k2, k2]])

    def force(time):
        return np.array([np.sin(4.0 * time), 0.5 * np.cos(9.0 * time)])

    u0 = np.array([0.01, -0.02])
    v0 = np.array([0.0, 0.1])

    def rhs(time, state):
        u, v = state[:2], state[2:]
        return np.concatenate([v, np.linalg.solve(M, force(time) - C @ v - stiffness(time) @ u)])

    system = CallbackSystem(lambda time: (M, C, stiffness(time)), lambda time: force(time)[:, None])
    solutions = []
    for n_steps in (4000, 8000):
        t = np.linspace(0.0, 10.0, n_steps + 1)
        solutions.append(record_displacement(system, t, u0[:, None], v0[:, None])[::n_steps // 4000, :, 0])
    t = np.linspace(0.0, 10.0, 4001)
    reference = solve_ivp(rhs, (0.0, 10.0), np.concatenate([u0, v0]), t_eval=t, rtol=1e-12, atol=1e-15,
                          method="DOP853").y[:2].T
    scale = np.max(np.abs(reference))
    coarse, fine = (np.max(np.abs(u - reference)) for u in solutions)
    assert fine < 1e-3 * scale
    assert abs(np.log2(coarse / fine) - 2.0) < 0.1
    # Richardson extrapolation removes the O(Δt²) term; what is left is far smaller.
    extrapolated = (4.0 * solutions[1] - solutions[0]) / 3.0
    assert np.max(np.abs(extrapolated - reference)) < min(0.02 * fine, 2e-5 * scale)


def test_harmonic_steady_state_matches_closed_form_frf():
    m, c, k = 2.0, 0.8, 300.0
    omega = np.array([0.0, 5.0, 12.247, 30.0, 5.0])
    force = np.array([[1.0, 2.0j, 1.0 + 1.0j, -0.5, 3.0]])
    u, v, a = harmonic_steady_state([[m]], [[c]], [[k]], force, omega)
    expected = force[0] / (k - m * omega**2 + 1j * c * omega)
    np.testing.assert_allclose(u[0], expected, rtol=1e-12)
    np.testing.assert_allclose(v[0], 1j * omega * expected, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(a[0], -(omega**2) * expected, rtol=1e-12, atol=1e-300)

    # 2-DOF: the closed-form inverse of the 2×2 dynamic stiffness.
    M = np.diag([1.0, 0.5])
    C = np.array([[0.2, -0.05], [-0.05, 0.1]])
    K = np.array([[300.0, -100.0], [-100.0, 100.0]])
    F = np.array([[1.0, 0.0, 2.0], [0.5j, 1.0, 0.0]])
    w = np.array([3.0, 17.0, 3.0])
    u, _, _ = harmonic_steady_state(M, C, K, F, w)
    for column in range(3):
        D = K - w[column] ** 2 * M + 1j * w[column] * C
        inverse = np.array([[D[1, 1], -D[0, 1]], [-D[1, 0], D[0, 0]]]) / (D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0])
        np.testing.assert_allclose(u[:, column], inverse @ F[:, column], rtol=1e-12)


def test_newmark_started_in_steady_state_stays_there():
    M = np.diag([1.0, 0.5])
    C = np.array([[0.2, -0.05], [-0.05, 0.1]])
    K = np.array([[300.0, -100.0], [-100.0, 100.0]])
    F = np.array([[1.0, 2.0], [0.5j, 0.0]])
    w = np.array([3.0, 17.0])
    u0, v0, _ = harmonic_steady_state(M, C, K, F, w)
    t = np.linspace(0.0, 10.0, 10001)
    u = record_displacement(ConstantSystem(M, C, K, loads=lambda time: F * np.exp(1j * w * time)), t, u0, v0)
    exact = u0[None] * np.exp(1j * w[None, None, :] * t[:, None, None])
    assert np.max(np.abs(u - exact)) < 0.005 * np.max(np.abs(exact))


def test_output_matrices_equal_outputs_formed_from_the_state():
    rng = np.random.default_rng(3)
    n, m, ncols = 4, 2, 3
    root = rng.standard_normal((n, n))
    M = np.eye(n)
    K = 40.0 * (root @ root.T) + np.eye(n)
    C = 0.02 * K

    def matrices(time):
        return M, C, K * (1.0 + 0.2 * np.sin(time))

    pattern = rng.standard_normal((n, m))

    def loads(time):
        coefficients = np.exp(1j * time * np.arange(1, ncols + 1))[None] * np.ones((m, 1))
        return FactoredLoad(pattern * (1.0 + 0.1 * time), coefficients)

    rows = OutputMatrices(rng.standard_normal((2, n)), rng.standard_normal((2, n)), rng.standard_normal((2, n)),
                          rng.standard_normal((2, m)))
    from_state, from_rows = [], []

    def observe(step, time, u, v, a):
        coefficients = loads(time).coefficients
        from_state.append(rows.u_rows @ u + rows.v_rows @ v + rows.a_rows @ a + rows.load_rows @ coefficients)

    t = np.linspace(0.0, 2.0, 401)
    newmark(CallbackSystem(matrices, loads), t, observe=observe, outputs=rows,
            observe_outputs=lambda step, time, y: from_rows.append(y.copy()))
    from_state, from_rows = np.array(from_state), np.array(from_rows)
    assert np.max(np.abs(from_rows - from_state)) < 1e-10 * np.max(np.abs(from_state))


def test_factorisation_is_reused_only_while_the_matrices_do_not_change():
    M, C, K = np.eye(2), 0.1 * np.eye(2), np.array([[2.0, -1.0], [-1.0, 2.0]])
    t = np.linspace(0.0, 1.0, 11)
    u0 = np.ones((2, 1))
    assert newmark(ConstantSystem(M, C, K), t, u0).n_factorisations == 1
    # Fresh but equal arrays every step: still one factorisation.
    assert newmark(CallbackSystem(lambda time: (M.copy(), C.copy(), K.copy())), t, u0).n_factorisations == 1
    changing = CallbackSystem(lambda time: (M, C, K * (1.0 + (time > 0.55))))
    assert newmark(changing, t, u0).n_factorisations == 2


def test_bad_time_grids_raise_input_error():
    system = ConstantSystem(np.eye(1), np.eye(1), np.eye(1))
    for bad in ([0.0, 0.0, 0.0], [0.0, -1.0, -2.0], [0.0, 0.1, 0.3], [0.0, np.nan, 0.2], [0.0]):
        with pytest.raises(InputError, match="t_grid"):
            newmark(system, bad)


def test_non_finite_state_names_the_time_and_the_dof():
    M, C, K = np.eye(3), 0.1 * np.eye(3), np.diag([1.0, 2.0, 3.0])

    def loads(time):
        column = np.zeros((3, 1))
        if time > 0.5:
            column[2, 0] = np.inf
        return FactoredLoad(np.eye(3), column)

    with pytest.raises(NonFiniteStateError, match=r"t = 0\.51") as caught:
        newmark(ConstantSystem(M, C, K, loads=loads), np.linspace(0.0, 1.0, 101))
    assert caught.value.time == pytest.approx(0.51)

    # An unstable integrator (β far below the stability limit) overflows: the DOF is named.
    with pytest.raises(NonFiniteStateError, match="DOF") as caught:
        newmark(ConstantSystem(M, 0 * C, 1e4 * K), np.linspace(0.0, 100.0, 2001), np.ones((3, 1)),
                gamma=0.5, beta=1e-3)
    assert 0 <= caught.value.dof < 3


def test_single_precision_tracks_double_precision_over_a_long_run():
    rng = np.random.default_rng(5)
    n, ncols = 8, 50
    root = rng.standard_normal((n, n))
    M = np.eye(n) + 0.05 * root @ root.T
    K = 100.0 * root @ root.T + 10.0 * np.eye(n)
    C = 0.002 * K  # lightly damped: rounding errors are not damped out quickly
    pattern = rng.standard_normal((n, 2))
    amplitudes = rng.standard_normal((2, ncols)) + 1j * rng.standard_normal((2, ncols))
    omega = np.linspace(0.5, 30.0, ncols)

    def matrices(time):
        return M, C, K * (1.0 + 0.1 * np.sin(0.5 * time))

    def loads(time):
        return FactoredLoad(pattern, amplitudes * np.exp(1j * omega * time))

    rows = OutputMatrices(u_rows=rng.standard_normal((3, n)), a_rows=rng.standard_normal((3, n)))
    t = np.arange(0, 4001) * 0.005
    histories = {}
    for precision in ("double", "single"):
        history = []
        newmark(CallbackSystem(matrices, loads), t, outputs=rows, precision=precision,
                observe_outputs=lambda step, time, y: history.append(np.array(y, dtype=np.complex128)))
        histories[precision] = np.array(history)
    scale = np.max(np.abs(histories["double"]), axis=(0, 2), keepdims=True)
    assert np.max(np.abs(histories["single"] - histories["double"]) / scale) < 1e-4


def test_harmonic_steady_state_batches_and_loops_agree_and_name_a_singular_frequency():
    rng = np.random.default_rng(6)
    n = 7
    root = rng.standard_normal((n, n))
    M, K = np.eye(n), root @ root.T + np.eye(n)
    C = 0.05 * K
    F = rng.standard_normal((n, 90)) + 1j * rng.standard_normal((n, 90))
    equal_counts = np.repeat(np.linspace(0.0, 20.0, 45), 2)  # two columns per ω: batched path
    unequal = equal_counts.copy()
    unequal[-1] = 21.0  # one ω with a single column: per-ω path
    for omega in (equal_counts, unequal):
        u, _, _ = harmonic_steady_state(M, C, K, F, omega)
        for column in (0, 1, 57, 89):
            w = omega[column]
            np.testing.assert_allclose(u[:, column], np.linalg.solve(K - w * w * M + 1j * w * C, F[:, column]),
                                       rtol=1e-10)
    with pytest.raises(InputError, match="ω = 0"):
        harmonic_steady_state(M, np.zeros((n, n)), np.zeros((n, n)), F[:, :2], [0.0, 1.0])
