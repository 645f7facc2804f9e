"""Generic PEM and frequency grids against closed forms and an independent Lyapunov solution."""

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import eigh, solve_continuous_lyapunov

from tbsym.errors import InputError
from tbsym.solve.engine.linear_system import CallbackSystem, ConstantSystem, OutputMatrices
from tbsym.solve.engine.frequency import FrequencyGrid, grid_convergence, refined_grid, uniform_grid
from tbsym.solve.methods.pem import PseudoResponseAccumulator, pem_modulated, pseudo_excitation_amplitudes

DISPLACEMENT = OutputMatrices(u_rows=[[1.0]])


def white(level):
    return lambda omega: np.full(omega.shape, level)


def sdof(omega0, zeta):
    return ConstantSystem([[1.0]], [[2.0 * zeta * omega0]], [[omega0**2]])


# ---------------------------------------------------------------- frequency grids


def test_uniform_grid_simpson_is_exact_for_cubics_with_odd_and_even_node_counts():
    def cubic(w):
        return 2.0 - w + 0.3 * w**2 - 0.01 * w**3

    exact = 2.0 * (2.0 * 7.0 - 7.0**2 / 2 + 0.1 * 7.0**3 - 0.0025 * 7.0**4 - (2.0 * 1.0 - 0.5 + 0.1 - 0.0025))
    for n in (3, 4, 9, 10, 11):
        grid = uniform_grid((1.0, 7.0), n)
        assert grid.variance(cubic(grid.omega)) == pytest.approx(exact, rel=1e-12)


def test_refined_grid_integrates_lightly_damped_peaks_with_few_nodes():
    omega0 = 10.0
    band = (0.0, 200.0)
    for zeta in (0.002, 0.01, 0.05):
        def peak(w):
            return 1.0 / ((omega0**2 - w**2) ** 2 + (2.0 * zeta * omega0 * w) ** 2)

        exact = 2.0 * quad(peak, *band, points=[omega0], limit=500, epsabs=0.0, epsrel=1e-13)[0]
        refined = refined_grid(band, [omega0], [zeta], n_base=40, points_per_halfwidth=2.0)
        assert refined.size < 100
        assert refined.variance(peak(refined.omega)) == pytest.approx(exact, rel=2e-4)
        # The same number of uniform nodes misses the peak badly.
        uniform = uniform_grid(band, refined.size)
        assert abs(uniform.variance(peak(uniform.omega)) / exact - 1.0) > 0.05


def test_gregory_weights_integrate_cubics_exactly_and_fall_back_to_simpson_on_few_nodes():
    from tbsym.solve.engine.frequency import gregory_weights

    for n in (6, 7, 12, 51):
        x = np.arange(n, dtype=float)
        for degree in range(4):  # quadratic at each end, and symmetric: cubics too
            assert gregory_weights(n) @ x**degree == pytest.approx((n - 1) ** (degree + 1) / (degree + 1), rel=1e-13)
        assert gregory_weights(n) @ x**4 != pytest.approx((n - 1) ** 5 / 5, rel=1e-9)
    for n in (3, 4, 5):
        x = np.arange(n, dtype=float)
        assert gregory_weights(n) @ x**3 == pytest.approx((n - 1) ** 4 / 4, rel=1e-13)  # Simpson / 3/8


def test_refined_grid_error_on_a_peak_falls_geometrically_as_exp_of_minus_pi_squared_p():
    # A lone peak is sech(s/p) in the grid's coordinate s: the trapezoid's error is about
    # exp(−π²·p); Simpson's alternate weights would keep that of every second node, exp(−π²·p/2).
    omega0, band = 10.0, (0.0, 200.0)
    for zeta in (0.002, 0.01, 0.05):
        def peak(w):
            return 1.0 / ((omega0**2 - w**2) ** 2 + (2.0 * zeta * omega0 * w) ** 2)

        exact = 2.0 * quad(peak, *band, points=[omega0], limit=500, epsabs=0.0, epsrel=1e-13)[0]
        errors = []
        for p in (0.5, 1.0):
            grid = refined_grid(band, [omega0], [zeta], n_base=40, points_per_halfwidth=p)
            errors.append(abs(grid.variance(peak(grid.omega)) / exact - 1.0))
        assert errors[0] / errors[1] > 0.4 * np.exp(np.pi**2 * 0.5)  # ≈ 55; Simpson's rate: ≈ 12


def test_overlapping_refinements_merge_into_one_increasing_grid():
    band = (0.5, 50.0)
    single = refined_grid(band, [10.0], [0.02], n_base=50, points_per_halfwidth=3.0)
    double = refined_grid(band, [10.0, 10.0], [0.02, 0.02], n_base=50, points_per_halfwidth=3.0)
    close = refined_grid(band, [10.0, 10.05, 60.0], 0.02, n_base=50, points_per_halfwidth=3.0)
    for grid in (single, double, close):
        assert np.all(np.diff(grid.omega) > 0.0)
        assert grid.band == band
        # The weights integrate a constant: they partition the band.
        assert np.sum(grid.weights) == pytest.approx(band[1] - band[0], rel=1e-6)
    # Two refinements at one frequency equal one refinement twice as dense, not two grids.
    assert double.size == refined_grid(band, [10.0], [0.02], n_base=50, points_per_halfwidth=6.0).size
    assert double.size < 2 * single.size


def test_bad_grid_parameters_raise_input_error():
    with pytest.raises(InputError, match="band"):
        uniform_grid((5.0, 1.0), 11)
    with pytest.raises(InputError, match="damping_ratios"):
        refined_grid((0.0, 10.0), [3.0], [0.0])
    with pytest.raises(InputError, match="natural_frequencies"):
        refined_grid((0.0, 10.0), [-3.0], [0.1])
    with pytest.raises(InputError, match="increasing"):
        FrequencyGrid(np.array([1.0, 1.0]), np.array([0.5, 0.5]))


# ---------------------------------------------------------------- PEM, stationary and transient


def test_sdof_white_noise_steady_state_start_gives_the_stationary_variance_and_psd():
    omega0, zeta, level = 2.0 * np.pi, 0.02, 0.3
    grid = refined_grid((0.0, 40.0 * omega0), [omega0], [zeta])
    t = np.arange(0.0, 3.0, 0.002)
    outputs = OutputMatrices(u_rows=[[1.0], [0.0]], v_rows=[[0.0], [1.0]])
    result = pem_modulated(sdof(omega0, zeta), [[1.0]], white(level), None, grid, t, outputs,
                           steady_state_start=True, psd_times=[0.0, 1.5])
    displacement = np.pi * level / (2.0 * zeta * omega0**3)
    velocity = np.pi * level / (2.0 * zeta * omega0)
    assert np.max(np.abs(result.total_variance()[0] / displacement - 1.0)) < 0.01
    assert np.max(np.abs(result.total_variance()[1] / velocity - 1.0)) < 0.01
    # S_uu(ω, t) = |H(ω)|²·S0 at the nodes, at both requested times (Newmark's own steady state
    # differs from the exact one by O((ωΔt)²), visible only far out in the tail).
    exact = level / np.abs(omega0**2 - grid.omega**2 + 2j * zeta * omega0 * grid.omega) ** 2
    np.testing.assert_allclose(result.total_psd()[0].T, np.broadcast_to(exact, (2, grid.size)), rtol=0.01,
                               atol=1e-4 * exact.max())
    np.testing.assert_allclose(result.psd_time, [0.0, 1.5])


def caughey_stumpf_error(zeta, n_base, points, top=60.0, steps_per_period=500):
    """Largest relative error of PEM σ²(t) against Caughey–Stumpf where σ² > 10 % of stationary."""
    omega0, level = 2.0 * np.pi, 1.0
    stationary = np.pi * level / (2.0 * zeta * omega0**3)
    decay = zeta * omega0
    damped = omega0 * np.sqrt(1.0 - zeta**2)
    t = np.arange(0.0, 4.0 / decay, 1.0 / steps_per_period)
    exact = stationary * (
        1.0
        - np.exp(-2.0 * decay * t)
        * (1.0 + decay / damped * np.sin(2.0 * damped * t) + 2.0 * (decay / damped) ** 2 * np.sin(damped * t) ** 2)
    )
    grid = refined_grid((0.0, top * omega0), [omega0], [zeta], n_base=n_base, points_per_halfwidth=points)
    result = pem_modulated(sdof(omega0, zeta), [[1.0]], white(level), None, grid, t, DISPLACEMENT)
    shown = exact > 0.1 * stationary
    return result.total_variance()[0, 0], np.max(np.abs(result.total_variance()[0, shown] / exact[shown] - 1.0))


@pytest.mark.slow
def test_caughey_stumpf_transient_for_very_light_damping():
    start, error = caughey_stumpf_error(zeta=0.005, n_base=1200, points=10.0, top=100.0)
    assert start == 0.0 and error < 0.01


def test_caughey_stumpf_transient_for_white_noise_switched_on_from_rest():
    # A sudden start makes the PSD oscillate in ω (period ~2π/t): a finer grid than for stationary
    # responses, and a band wide enough for the 1/ω_hi tail of ideal white noise.
    start, error = caughey_stumpf_error(zeta=0.02, n_base=600, points=10.0)
    assert start == 0.0 and error < 0.01


def kanai_tajimi_case():
    """2-DOF chain with time-varying stiffness under modulated Kanai–Tajimi ground acceleration."""
    level, omega_g, zeta_g = 0.01, 15.0, 0.6
    rise, hold, fall = 1.0, 4.0, 0.5

    def envelope(t):
        return (t / rise) ** 2 if t < rise else (1.0 if t < hold else np.exp(-fall * (t - hold)))

    M = np.diag([1.0, 1.5])

    def stiffness(t):
        k2 = 60.0 * (1.0 + 0.4 * np.sin(0.7 * t))
        return np.array([[100.0 + k2, -k2], [-k2, k2]])

    C = 0.3 * M + 0.004 * stiffness(0.0)
    pattern = -M @ np.ones((2, 1))  # ground acceleration loads the masses

    def spectrum(w):
        return level * (omega_g**4 + 4 * zeta_g**2 * omega_g**2 * w**2) / (
            (omega_g**2 - w**2) ** 2 + 4 * zeta_g**2 * omega_g**2 * w**2
        )

    return dict(level=level, omega_g=omega_g, zeta_g=zeta_g, breaks=(rise, hold), envelope=envelope, M=M, C=C,
                stiffness=stiffness, pattern=pattern, spectrum=spectrum)


def lyapunov_variances(case, t):
    """Variances of u, u̇ (relative to the ground) and of the absolute acceleration.

    Exact covariance of the state [x_f, ẋ_f, u, u̇] (Kanai–Tajimi filter driven by
    white noise, stationary at t = 0; structure at rest) by solve_ivp.
    """
    omega_g, zeta_g = case["omega_g"], case["zeta_g"]
    M_inverse = np.linalg.inv(case["M"])
    filter_matrix = np.array([[0.0, 1.0], [-(omega_g**2), -2.0 * zeta_g * omega_g]])
    ground = np.array([-(omega_g**2), -2.0 * zeta_g * omega_g])  # a_g = ground·[x_f, ẋ_f]

    def system_matrix(time):
        A = np.zeros((6, 6))
        A[:2, :2] = filter_matrix
        A[2:4, 4:6] = np.eye(2)
        A[4:6, 2:4] = -M_inverse @ case["stiffness"](time)
        A[4:6, 4:6] = -M_inverse @ case["C"]
        A[4:6, 0:2] = np.outer(M_inverse @ case["pattern"][:, 0], case["envelope"](time) * ground)
        return A

    noise = np.zeros((6, 6))
    noise[1, 1] = 2.0 * np.pi * case["level"]  # two-sided white noise S0 -> intensity 2πS0

    def rhs(time, flat):
        P = flat.reshape(6, 6)
        A = system_matrix(time)
        return (A @ P + P @ A.T + noise).ravel()

    P0 = np.zeros((6, 6))
    P0[:2, :2] = solve_continuous_lyapunov(filter_matrix, -noise[:2, :2])  # stationary excitation
    edges = (t[0], *case["breaks"], t[-1])
    segment = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(edges) - 2)
    pieces, state = [], P0.ravel()
    for index, (start, end) in enumerate(zip(edges[:-1], edges[1:])):  # restart at the envelope's kinks
        inside = t[segment == index]
        evaluate = inside if inside[-1] == end else np.append(inside, end)
        solution = solve_ivp(rhs, (start, end), state, t_eval=evaluate, rtol=1e-10, atol=1e-16,
                             method="DOP853")
        pieces.append(solution.y[:, : inside.size])
        state = solution.y[:, -1]
    covariance = np.concatenate(pieces, axis=1).T.reshape(-1, 6, 6)
    # Absolute acceleration ü + g·a_g = −M⁻¹(K u + C u̇): the state rows without the load.
    acceleration_rows = np.array([system_matrix(time)[4:6] for time in t])
    acceleration_rows[:, :, :2] = 0.0
    accelerations = np.einsum("tij,tjk,tik->ti", acceleration_rows, covariance, acceleration_rows)
    return np.diagonal(covariance, axis1=1, axis2=2)[:, 2:6].T, accelerations.T


def test_modulated_kanai_tajimi_on_a_time_varying_2dof_system_matches_the_lyapunov_covariance():
    case = kanai_tajimi_case()
    t = np.arange(0.0, 12.0 + 1e-9, 0.002)
    displacement_velocity, acceleration = lyapunov_variances(case, t)
    exact = np.vstack([displacement_velocity, acceleration])
    system = CallbackSystem(lambda time: (case["M"], case["C"], case["stiffness"](time)), n_dof=2)
    zero, eye = np.zeros((2, 2)), np.eye(2)
    # Rows: u1, u2, v1, v2 (relative) and the absolute accelerations ü + g·a_g, whose ground
    # part is the pseudo load coefficient itself (load_rows feed-through).
    outputs = OutputMatrices(u_rows=np.vstack([eye, zero, zero]), v_rows=np.vstack([zero, eye, zero]),
                             a_rows=np.vstack([zero, zero, eye]), load_rows=np.array([[0], [0], [0], [0], [1], [1]]))
    frequencies = np.sqrt(np.linalg.eigvals(np.linalg.solve(case["M"], case["stiffness"](0.0))).real)
    grid = refined_grid((0.0, 400.0), frequencies, 0.04, n_base=400, points_per_halfwidth=4.0)
    result = pem_modulated(system, case["pattern"], case["spectrum"], case["envelope"], grid, t, outputs)
    for name, computed, reference in zip(("u1", "u2", "v1", "v2", "a1", "a2"), result.total_variance(), exact):
        shown = reference > 0.05 * reference.max()
        error = np.max(np.abs(computed[shown] / reference[shown] - 1.0))
        assert error < 0.01, (name, error)


# ---------------------------------------------------------------- superposition and bookkeeping


def two_source_case():
    M = np.diag([1.0, 2.0, 1.0])
    K = np.array([[300.0, -100.0, 0.0], [-100.0, 250.0, -150.0], [0.0, -150.0, 150.0]])
    C = 0.01 * K + 0.1 * M
    patterns = np.array([[1.0, 0.0], [0.0, 0.5], [0.5, 1.0]])
    t = np.arange(0.0, 6.0, 0.005)
    frequencies = np.sqrt(eigh(K, M, eigvals_only=True))
    grid = refined_grid((0.0, 150.0), frequencies, 0.05, n_base=80)
    # Outputs: u1, u2, u3 and the mean acceleration of the three masses.
    outputs = OutputMatrices(u_rows=np.vstack([np.eye(3), np.zeros((1, 3))]),
                             a_rows=np.vstack([np.zeros((3, 3)), np.full((1, 3), 1.0 / 3.0)]))
    return ConstantSystem(M, C, K), patterns, grid, t, outputs


def test_variances_of_independent_sources_add():
    system, patterns, grid, t, outputs = two_source_case()

    def first(w):
        return 0.2 / (1.0 + (w / 20.0) ** 2)

    def second(w):
        return 0.05 + 0 * w

    def envelope(time):
        return np.array([min(time / 2.0, 1.0), np.exp(-0.2 * time)])  # one modulation per component

    def both(w):
        spectra = np.zeros((w.size, 2, 2))
        spectra[:, 0, 0], spectra[:, 1, 1] = first(w), second(w)
        return spectra

    alone = [
        pem_modulated(system, patterns[:, [i]], spectrum, lambda time, i=i: envelope(time)[i], grid, t, outputs,
                      psd_times=[3.0])
        for i, spectrum in enumerate((first, second))
    ]
    together = pem_modulated(system, patterns, both, envelope, grid, t, outputs, psd_times=[3.0])
    np.testing.assert_allclose(together.total_variance(), alone[0].total_variance() + alone[1].total_variance(), rtol=1e-9, atol=1e-30)
    np.testing.assert_allclose(together.psd, alone[0].psd + alone[1].psd, rtol=1e-9, atol=1e-30)
    assert together.total_variance()[:, -1].min() > 0.0


def test_a_zero_intensity_source_contributes_zero():
    system, patterns, grid, t, outputs = two_source_case()

    def with_silent_second(w):
        spectra = np.zeros((w.size, 2, 2))
        spectra[:, 0, 0] = 0.2 / (1.0 + (w / 20.0) ** 2)
        return spectra

    first_only = pem_modulated(system, patterns[:, [0]], lambda w: with_silent_second(w)[:, :1, :1], None, grid, t,
                               outputs, steady_state_start=True)
    silent_added = pem_modulated(system, patterns, with_silent_second, None, grid, t, outputs,
                                 steady_state_start=True)
    np.testing.assert_allclose(silent_added.total_variance(), first_only.total_variance(), rtol=1e-12)
    assert silent_added.attrs["n_columns"] == first_only.attrs["n_columns"] == grid.size
    silent = pem_modulated(system, patterns, lambda w: np.zeros((w.size, 2, 2)), None, grid, t, outputs)
    assert silent.attrs["n_columns"] == 0 and np.all(silent.total_variance() == 0.0)


def test_correlated_components_and_callable_outputs():
    system, patterns, grid, t, outputs = two_source_case()
    t = t[:300]

    def correlated(w):
        s11, s22 = 0.2 / (1.0 + (w / 20.0) ** 2), 0.05 + 0 * w
        cross = 0.6 * np.sqrt(s11 * s22) * np.exp(-0.3j * w)
        return np.stack([np.stack([s11, cross], -1), np.stack([np.conj(cross), s22], -1)], -2)

    result = pem_modulated(system, patterns, correlated, None, grid, t, outputs, steady_state_start=True)
    # Stationary check without PEM: σ² = 2Σ w_k·diag(H B S Bᴴ Hᴴ).
    M, C, K = system.matrices(0.0)
    spectra = correlated(grid.omega)
    expected = np.zeros(3)
    for w, weight, S in zip(grid.omega, grid.weights, spectra):
        H = np.linalg.solve(K - w * w * M + 1j * w * C, patterns)
        expected += 2.0 * weight * np.real(np.diag(H @ S @ H.conj().T))
    np.testing.assert_allclose(result.total_variance()[:3], np.broadcast_to(expected[:, None], (3, t.size)), rtol=1e-3)

    rows = outputs.u_rows[:3]
    by_callback = pem_modulated(system, patterns, correlated, None, grid, t,
                                lambda time, u, v, a: rows @ u, steady_state_start=True)
    np.testing.assert_allclose(by_callback.total_variance(), result.total_variance()[:3], rtol=1e-10)


def test_accumulator_gives_the_same_result_when_columns_arrive_in_pieces():
    rng = np.random.default_rng(4)
    grid = uniform_grid((0.0, 10.0), 7)
    column_frequency = rng.integers(0, grid.size, 20)
    column_group = rng.integers(0, 2, 20)
    y = rng.standard_normal((3, 20)) + 1j * rng.standard_normal((3, 20))
    whole = PseudoResponseAccumulator(grid, column_frequency, 3, 2, column_group=column_group, psd_steps=[1])
    pieces = PseudoResponseAccumulator(grid, column_frequency, 3, 2, column_group=column_group, psd_steps=[1])
    whole.add(1, y)
    pieces.add(1, y[:, :8], columns=slice(0, 8))
    pieces.add(1, y[:, 8:], columns=np.arange(8, 20))
    np.testing.assert_allclose(pieces.variance, whole.variance, rtol=1e-13)
    np.testing.assert_allclose(pieces.psd_of(0), whole.psd_of(0), rtol=1e-13)
    np.testing.assert_allclose(pieces.psd_of(1), whole.psd_of(1), rtol=1e-13)
    # Variance = 2·Σ w·PSD, per group.
    for g in range(2):
        np.testing.assert_allclose(whole.variance[g, :, 1], 2.0 * whole.psd_of(g)[:, :, 0] @ grid.weights, rtol=1e-13)
    manual = sum(2.0 * grid.weights[column_frequency[j]] * np.abs(y[:, j]) ** 2 for j in range(20))
    np.testing.assert_allclose(whole.variance[:, :, 1].sum(axis=0), manual, rtol=1e-13)


def test_bad_psd_matrices_raise_input_error():
    with pytest.raises(InputError, match="positive semi-definite"):
        pseudo_excitation_amplitudes(np.array([[[1.0, 2.0], [2.0, 1.0]]]))
    system, patterns, grid, t, outputs = two_source_case()
    with pytest.raises(InputError, match="Hermitian"):
        pem_modulated(system, patterns, lambda w: np.tile([[1.0, 0.5], [0.0, 1.0]], (w.size, 1, 1)), None, grid,
                      t[:10], outputs)
    with pytest.raises(InputError, match="components"):
        pem_modulated(system, patterns, lambda w: np.ones((w.size, 3, 3)), None, grid, t[:10], outputs)


# ---------------------------------------------------------------- grid convergence


def test_default_refined_grid_is_converged_to_one_percent_on_a_lightly_damped_system():
    M = np.diag([1.0, 1.2, 0.8])
    K = np.array([[700.0, -300.0, 0.0], [-300.0, 500.0, -200.0], [0.0, -200.0, 200.0]])
    squared, modes = eigh(K, M)
    frequencies, zeta = np.sqrt(squared), 0.01
    C = M @ modes @ np.diag(2.0 * zeta * frequencies) @ modes.T @ M  # 1 % modal damping
    system = ConstantSystem(M, C, K)
    pattern = np.array([[1.0], [0.0], [0.5]])
    t = np.arange(0.0, 0.4, 0.002)
    band = (0.0, 20.0 * frequencies[-1])

    def evaluate_sd(grid):
        return pem_modulated(system, pattern, white(1.0), None, grid, t, OutputMatrices(u_rows=np.eye(3)),
                             steady_state_start=True).total_sd()

    def factory(level):
        return refined_grid(band, frequencies, zeta) if level == "default" else refined_grid(
            band, frequencies, zeta, n_base=480, points_per_halfwidth=12.0)

    study = grid_convergence(evaluate_sd, factory, ["default", "fine"])
    assert study.converged(0.01)
    assert study.n_nodes[0] < 300 < study.n_nodes[1]
    # And it is the right answer: the stationary covariance of the state-space model.
    state = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    forcing = np.concatenate([np.zeros(3), np.linalg.solve(M, pattern[:, 0])])
    exact = np.sqrt(np.diag(solve_continuous_lyapunov(state, -2.0 * np.pi * np.outer(forcing, forcing)))[:3])
    assert np.max(np.abs(study.sd[0][:, 0] / exact - 1.0)) < 0.01
    # Single precision changes nothing that matters, over a long lightly damped run.
    long_t = np.arange(0.0, 8.0, 0.002)
    sd_double, sd_single = (
        pem_modulated(system, pattern, white(1.0), None, refined_grid(band, frequencies, zeta), long_t,
                      OutputMatrices(u_rows=np.eye(3)), steady_state_start=True, precision=precision).total_sd()
        for precision in ("double", "single")
    )
    assert np.max(np.abs(sd_single / sd_double - 1.0)) < 1e-4
    # A uniform grid with as many nodes is far from converged.
    uniform = grid_convergence(evaluate_sd, lambda n: uniform_grid(band, n), [study.n_nodes[0], 4 * study.n_nodes[0]])
    assert not uniform.converged(0.01)
