"""The coupled train–bridge system (issue 5): statics against the full FE model, the production
matrices against a hand assembly of the Appendix, steady state against the vehicle's frequency
response, Newmark's convergence and energy, continuity at the abutments, and bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from reference_vehicle import load_table2, reference_matrices
from tbsym.errors import InputError
from tbsym.solve.methods.analysis import mean_response
from tbsym.solve.model.bridge import BridgeSpec, build_bridge
from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import ConstantSystem
from tbsym.solve.engine.newmark_stability import NonFiniteStateError
from tbsym.solve.excitation.inputs import GroundHistory, IrregularityProfiles, ProfileTable
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.response import Output
from tbsym.solve.model.train import Train
from tbsym.solve.model.vehicle import load_vehicle
from tbsym.vehicle_schema import N_CONTACT, N_FREE

Y, THETA, PSI, Z, PHI = range(5)  # inside a body's block of the 15 free coordinates
CAR, BOGIE1, BOGIE2 = 0, 5, 10


@pytest.fixture(scope="module")
def paper():
    return build_bridge(BridgeSpec.paper())


@pytest.fixture(scope="module")
def loco():
    return load_vehicle("locomotive")


@pytest.fixture(scope="module")
def coach():
    return load_vehicle("coach")


def parked(train: Train, front_x: float) -> float:
    """The time (s) at which the front of ``train`` is at ``front_x`` (m)."""
    return (train.lead_in + front_x) / train.speed


def run_outputs(problem, outputs, t, u0=None, v0=None, **newmark_options) -> np.ndarray:
    """(n_out, nt) real outputs of the first column of a TrainBridgeProblem run."""
    history = np.zeros((len(outputs), t.size))

    def observe(step, time, u, v, a):
        history[:, step] = problem.evaluate(outputs, time, u, v, a)[:, 0].real

    newmark(problem, t, u0, v0, observe, **newmark_options)
    return history


# --------------------------------------------------------------------------------------------
# A train parked on the bridge under gravity
# --------------------------------------------------------------------------------------------


def wheel_loads(train: Train) -> tuple[np.ndarray, np.ndarray]:
    """Static rail load P (N, down) and torsional moment e·P (N·m) of every wheelset, (Nv·4,).

    Each vehicle is statically determinate in heave and pitch (car body on two bogies, each bogie
    on two wheelsets): every wheelset carries Mc/4 + Mt/2 + Mw whatever the deck does.
    """
    P, eP = [], []
    for vehicle in train.vehicles:
        p = load_table2(vehicle.name)
        load = (p["car_body_mass"] / 4 + p["bogie_mass"] / 2 + p["wheelset_mass"]) * p["gravity"]
        P += [load] * 4
        eP += [p["track_offset"] * load] * 4
    return np.array(P), np.array(eP)


def coupled_static(bridge, train, t):
    """Static solution z (vehicle coordinates, modal coordinates) of K(t)·z = gravity at t (s)."""
    system = TrainBridgeSystem(bridge, train)
    contact = system.contact(t)
    matrices = system.matrices(contact)
    return system, contact, np.linalg.solve(matrices.K, system.gravity_load(matrices))


def fe_static(bridge, x, P, eP) -> np.ndarray:
    """Full-DOF static displacement of the FE bridge (sparse solve of Kbb) under rail loads P (N)
    and torsional moments eP (N·m) at the deck positions x (m)."""
    loads = np.zeros((x.size, 3))  # (Yb, θb, Zb) generalised forces at each wheelset
    loads[:, 1] = eP
    loads[:, 2] = P
    nodal = bridge.deck_dof_interpolation(x).T @ loads.ravel()
    return bridge.full_vector(spla.spsolve(bridge.Kbb.tocsc(), nodal[bridge.free_dofs]))


# 60 modes leave out the residual flexibility Σ_{k>60} φ_k·φ_kᵀ/ω_k² of the higher modes. Under the
# wheels' concentrated forces that costs ~0.2 % of the peak vertical and lateral deflection; the
# concentrated torques e·P make θ(x) kinked under every wheelset (linear torsion shape functions),
# which smooth torsion modes represent worst: ~8 % of the peak twist at 60 modes.
TRUNCATION_TOLERANCE = {60: (0.005, 0.1, 0.004)}  # (lateral, torsion, vertical), of each peak


def test_parked_train_matches_the_static_fe_solution_within_the_modal_truncation(loco, coach):
    train = Train((loco, coach), speed=10.0)
    t = parked(train, 230.0)
    P, eP = wheel_loads(train)
    errors = {}
    for n_modes in (60, 120, 240):
        bridge = build_bridge(replace(BridgeSpec.paper(), n_modes=n_modes))
        system, contact, z = coupled_static(bridge, train, t)
        assert contact.on_bridge.all()
        x = contact.x.ravel()
        where = np.r_[bridge.length / 2, x]  # midspan of the 4th span and under every wheelset
        modal = np.einsum("pcn,n->pc", bridge.deck_modal_values(where), z[system.bridge_slice])
        exact = (bridge.deck_dof_interpolation(where) @ fe_static(bridge, x, P, eP)).reshape(-1, 3)
        peak = np.abs(exact).max(axis=0)
        assert np.all(peak > 0)
        errors[n_modes] = np.abs(modal - exact).max(axis=0) / peak
        # Without the truncation the two agree: the modal static solution of the bridge alone under
        # the determinate wheel loads (the vehicle adds only its warp redundancy, ~1e-5).
        rhs = np.einsum("pcn,pc->n", bridge.deck_modal_values(x), np.column_stack([0 * P, eP, P]))
        alone = np.einsum("pcn,n->pc", bridge.deck_modal_values(where), rhs / bridge.omega**2)
        np.testing.assert_allclose(modal, alone, rtol=0, atol=1e-4 * peak.max())
    assert np.all(errors[60] < TRUNCATION_TOLERANCE[60])
    # The error is the truncation's: it shrinks with more modes.
    assert np.all(errors[120] < errors[60]) and np.all(errors[240] < 0.2 * errors[60])


def test_parked_vehicle_sags_by_the_closed_form_suspension_deflections(paper, loco, coach):
    train = Train((loco, coach), speed=10.0)
    for front_x, on_bridge in ((230.0, True), (-10.0, False)):
        system, contact, z = coupled_static(paper, train, parked(train, front_x))
        assert contact.on_bridge.all() == on_bridge and contact.on_bridge.any() == on_bridge
        deck = np.einsum("vjn,n->vj", contact.G, z[system.bridge_slice]).reshape(-1, 4, 3)
        for i, vehicle in enumerate(train.vehicles):
            p = load_table2(vehicle.name)
            g, Mc, Mt = p["gravity"], p["car_body_mass"], p["bogie_mass"]
            secondary = Mc * g / 2 / (2 * p["secondary_vertical_stiffness"])  # both sides, per bogie
            primary = (Mc / 4 + Mt / 2) * g / (2 * p["primary_vertical_stiffness"])  # per wheelset
            Zw = deck[i, :, 2] + p["track_offset"] * deck[i, :, 1]  # Eq. (11)
            q = z[system.vehicle_slice(i)]
            bogies = [Zw[:2].mean() + primary, Zw[2:].mean() + primary]
            scale = primary + secondary
            assert q[BOGIE1 + Z] == pytest.approx(bogies[0], abs=1e-6 * scale)
            assert q[BOGIE2 + Z] == pytest.approx(bogies[1], abs=1e-6 * scale)
            assert q[CAR + Z] == pytest.approx(np.mean(bogies) + secondary, abs=1e-6 * scale)
            s = p["bogie_half_distance"]
            assert q[CAR + PHI] == pytest.approx((bogies[1] - bogies[0]) / (2 * s), abs=1e-6 * scale / s)
            if not on_bridge:  # rigid ground: nothing but the sag
                others = np.delete(q, [BOGIE1 + Z, BOGIE2 + Z, CAR + Z])
                assert np.abs(others).max() < 1e-9 * scale


def test_gravity_mean_of_a_very_slow_crossing_is_the_static_deflection(loco, coach):
    bridge = build_bridge(BridgeSpec(spans=(40.0,), deck_elements=20, n_modes=24))
    train = Train((loco, coach), speed=2.0, lead_in=0.0)
    system = TrainBridgeSystem(bridge, train)
    outputs = [Output("mid", "vertical", 0, x=20.0), Output("car", "vertical", 0, vehicle=0)]
    t = np.arange(0.0, train.time_to_clear(bridge.length) + 1.0, 0.02)
    mean = mean_response(system, outputs, t)
    problem = TrainBridgeProblem(system, [], gravity=True)
    every = slice(None, None, 10)
    static = np.zeros((len(outputs), t[every].size))
    for k, time in enumerate(t[every]):
        _, _, K = problem.matrices(time)
        u = np.linalg.solve(K, problem.loads(time))
        static[:, k] = problem.evaluate(outputs, time, u, 0 * u, 0 * u)[:, 0]
    # A load moving slowly over a span L is quasi-static up to terms of order α = πV/(ω1·L).
    alpha = np.pi * train.speed / (bridge.omega[0] * bridge.length)
    assert alpha < 0.01
    peak = np.abs(static).max(axis=1)
    assert np.all(np.abs(mean[:, every] - static).max(axis=1) < alpha * peak)
    assert peak[0] > 1e-3  # the train really loaded the span (m)


# --------------------------------------------------------------------------------------------
# Production matrices against a hand assembly of the Appendix
# --------------------------------------------------------------------------------------------


def hand_assembly(bridge, train, contact):
    """M, C, K (n_dof²), Pb (Nv, n, 36) and fgb (n) from the Appendix, with reference_vehicle's
    matrices and the deck's modal values R' under each wheelset: per wheelset the projections
    R'_h = R'_Y + h4·R'_θ, R'_θ, R'_v = R'_Z + e·R'_θ (Eq. 11) and, per component c with the
    wheelset's diagonal inertia/stiffness/damping m_c, k_c, c_c,
    M_BB = I + Σ m_c R'_c R'_cᵀ, K_BB = Λ + Σ k_c R'_c R'_cᵀ, C_BB = 2ζΩ + Σ c_c R'_c R'_cᵀ,
    K_vB = Σ K_vw[:, c] R'_cᵀ, C_vB likewise."""
    nv, n = train.n_vehicles, bridge.n_modes
    nq = N_FREE * nv
    # DOF order: vehicle 1 (15), …, vehicle Nv (15), bridge modes (n)
    M = np.zeros((nq + n, nq + n))
    C = np.zeros_like(M)
    K = np.zeros_like(M)
    M[nq:, nq:] = np.eye(n)
    C[nq:, nq:] = np.diag(bridge.modal_damping)
    K[nq:, nq:] = np.diag(bridge.omega**2)
    Pb = np.zeros((nv, n, 3 * N_CONTACT))
    fgb = np.zeros(n)
    for i, vehicle in enumerate(train.vehicles):
        p = load_table2(vehicle.name)
        ref = reference_matrices(p)
        rows = slice(N_FREE * i, N_FREE * (i + 1))
        M[rows, rows], C[rows, rows], K[rows, rows] = ref["Mvv"], ref["Cvv"], ref["Kvv"]
        for kind in ("Mww", "Cww", "Kww"):  # the Appendix's per-component sums need diagonal blocks
            assert np.count_nonzero(ref[kind] - np.diag(np.diag(ref[kind]))) == 0
        for l in range(4):
            if not contact.on_bridge[i, l]:
                continue  # a wheelset off the bridge is not coupled to it
            Yb, thb, Zb = bridge.deck_modal_values(np.array([contact.x[i, l]]))[0]  # (n,) each
            R = np.array([Yb + p["axle_height"] * thb, thb, Zb + p["track_offset"] * thb])  # (3, n)
            cols = slice(3 * l, 3 * l + 3)
            for X, name in ((M, "Mww"), (C, "Cww"), (K, "Kww")):
                X[nq:, nq:] += R.T @ np.diag(np.diag(ref[name][cols, cols])) @ R
            K[rows, nq:] += ref["Kvw"][:, cols] @ R
            C[rows, nq:] += ref["Cvw"][:, cols] @ R
            for block, name in enumerate(("Kww", "Cww", "Mww")):  # loads per unit w, ẇ, ẅ
                Pb[i, :, block * N_CONTACT + 3 * l : block * N_CONTACT + 3 * l + 3] = -R.T @ ref[name][cols, cols]
            fgb += R.T @ ref["fg_w"][cols]
        K[nq:, rows] = K[rows, nq:].T
        C[nq:, rows] = C[rows, nq:].T
    return M, C, K, Pb, fgb


def test_production_matrices_equal_the_hand_assembly_of_the_appendix(paper, loco, coach):
    train = Train((loco, coach, loco), speed=50.0)
    system = TrainBridgeSystem(paper, train)
    # entering (part of the train on the left ground), fully on, leaving, and off again
    on_bridge = []
    for front_x in (12.0, 120.0, 230.0, 410.0, 520.0):
        contact = system.contact(parked(train, front_x))
        on_bridge.append(int(contact.on_bridge.sum()))
        produced = system.matrices(contact)
        M, C, K, Pb, fgb = hand_assembly(paper, train, contact)
        for name, mine, theirs in (("M", M, produced.M), ("C", C, produced.C), ("K", K, produced.K)):
            scale = np.abs(mine).max()
            np.testing.assert_allclose(theirs, mine, rtol=0, atol=1e-11 * scale, err_msg=f"{name} at front {front_x}")
        np.testing.assert_allclose(produced.Pb, Pb, rtol=0, atol=1e-11 * np.abs(Pb).max(initial=1.0))
        np.testing.assert_allclose(produced.fgb, fgb, rtol=0, atol=1e-11 * np.abs(fgb).max(initial=1.0))
    assert on_bridge[0] < 12 and on_bridge[1] == on_bridge[2] == 12 and 0 < on_bridge[3] < 12 and on_bridge[4] == 0


def test_irregularity_loads_equal_the_appendix_p_r_blocks(paper, loco, coach):
    train = Train((loco, coach), speed=50.0)
    system = TrainBridgeSystem(paper, train)
    contact = system.contact(parked(train, 150.0))
    matrices = system.matrices(contact)
    rng = np.random.default_rng(5)
    r, rd, rdd = (rng.standard_normal((2, N_CONTACT, 3)) for _ in range(3))
    F = system.irregularity_load(matrices, r, rd, rdd)
    _, _, _, Pb, _ = hand_assembly(paper, train, contact)
    expected_bridge = sum(Pb[i] @ np.concatenate([r[i], rd[i], rdd[i]]) for i in range(2))
    for i, vehicle in enumerate(train.vehicles):
        ref = reference_matrices(load_table2(vehicle.name))
        expected = -(ref["Kvw"] @ r[i] + ref["Cvw"] @ rd[i])
        np.testing.assert_allclose(F[system.vehicle_slice(i)], expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(F[system.bridge_slice], expected_bridge, rtol=0,
                               atol=1e-12 * np.abs(expected_bridge).max())


# --------------------------------------------------------------------------------------------
# One vehicle on rigid ground, harmonic irregularity
# --------------------------------------------------------------------------------------------


def test_vehicle_on_rigid_ground_reaches_the_frequency_response_amplitude(paper, loco):
    speed, wavelength = 30.0, 30.0
    Omega = 2 * np.pi / wavelength  # rad/m
    omega = Omega * speed  # rad/s, between the locomotive's lateral and vertical modes
    train = Train((loco,), speed=speed, lead_in=1000.0)
    t = np.arange(0.0, 20.0, 0.01)
    assert np.all(train.wheelset_x(t[-1]) < 0.0)  # never reaches the bridge
    # ry, rθ, rz = Im(A·e^{iΩx}) with different amplitudes and phases
    A = np.array([2e-3, 4e-4 * np.exp(1j), 3e-3 * np.exp(2j)])
    x = np.arange(-1100.0, 0.0, 0.1)
    table = ProfileTable(x, np.imag(A[:, None] * np.exp(1j * Omega * x)))
    system = TrainBridgeSystem(paper, train)
    problem = TrainBridgeProblem(system, [IrregularityProfiles(table, speed)])
    outputs = [Output(f"{b}.{d}", d, 0, vehicle=0, body=b)
               for b in ("c", "t1", "t2") for d in ("lateral", "roll", "yaw", "vertical", "pitch")]
    history = run_outputs(problem, outputs, t)
    # Least-squares fit Re(q̂)·sin ωt + Im(q̂)·cos ωt over the last three periods: q = Im(q̂·e^{iωt}).
    last = t > t[-1] - 3 * 2 * np.pi / omega
    basis = np.column_stack([np.sin(omega * t[last]), np.cos(omega * t[last]), np.ones(last.sum())])
    coefficients = np.linalg.lstsq(basis, history[:, last].T, rcond=None)[0]
    measured = coefficients[0] + 1j * coefficients[1]
    # (K − ω²M + iωC)·q̂ = −(Kvw + iωCvw)·r̂ with r̂ of wheelset q = A·e^{−iΩ·c_q}, x_q = Vt − c_q
    ref = reference_matrices(load_table2("locomotive"))
    c_q = train.lead_in + train.wheelset_setback[0]
    r_hat = (A[None, :] * np.exp(-1j * Omega * c_q)[:, None]).ravel()
    dynamic = ref["Kvv"] - omega**2 * ref["Mvv"] + 1j * omega * ref["Cvv"]
    expected = np.linalg.solve(dynamic, -(ref["Kvw"] + 1j * omega * ref["Cvw"]) @ r_hat)
    for body in range(3):  # per body, the DOFs that carry its motion (translations and rotations apart)
        for block in ([Y, Z], [THETA, PSI, PHI]):
            index = [5 * body + k for k in block]
            large = np.abs(expected[index]) > 1e-2 * np.abs(expected[index]).max()
            np.testing.assert_allclose(np.abs(measured[index][large]), np.abs(expected[index][large]), rtol=5e-3)
            np.testing.assert_allclose(measured[index][large], expected[index][large], rtol=5e-3)


# --------------------------------------------------------------------------------------------
# Newmark on the coupled system
# --------------------------------------------------------------------------------------------


def smooth_profile(x_from: float, x_to: float, wavelength: float = 12.0) -> ProfileTable:
    """A sinusoidal irregularity (ry, rθ, rz; m, rad, m) switched on by a C² ramp over 40 m."""
    x = np.arange(x_from, x_to, 0.05)
    ramp = np.clip((x - x_from - 40.0) / 40.0, 0.0, 1.0)
    ramp = ramp**3 * (10 - 15 * ramp + 6 * ramp**2)
    phase = 2 * np.pi * x / wavelength
    return ProfileTable(x, np.stack([2e-3 * np.sin(phase), 1e-4 * np.cos(phase), 3e-3 * np.sin(phase + 1)]) * ramp)


def test_halving_the_step_on_a_coupled_crossing_shows_second_order_convergence(paper, loco, coach):
    train = Train((loco, coach), speed=50.0, lead_in=0.0)
    system = TrainBridgeSystem(paper, train)
    profile = IrregularityProfiles(smooth_profile(-100.0, 500.0), train.speed)
    outputs = [Output("car.lateral", "lateral", 2, vehicle=0), Output("car.vertical", "vertical", 2, vehicle=1),
               Output("mid.vertical", "vertical", 0, x=200.0)]
    t_start = parked(train, 150.0)  # all wheelsets on the deck, crossing deck elements all the time
    assert system.contact(t_start).on_bridge.all()
    coarse = 0.01
    solutions = []
    for refinement in (1, 2, 4):
        dt = coarse / refinement
        t = t_start + np.arange(100 * refinement + 1) * dt
        solutions.append(run_outputs(TrainBridgeProblem(system, [profile]), outputs, t)[:, ::refinement])
    first = np.abs(solutions[0] - solutions[1]).max(axis=1)
    second = np.abs(solutions[1] - solutions[2]).max(axis=1)
    assert np.all(first < 0.1 * np.abs(solutions[2]).max(axis=1))  # in the asymptotic range
    np.testing.assert_allclose(first / second, 4.0, rtol=0.1)  # error ∝ Δt²


def parked_free_vibration(paper, loco, coach, gamma):
    train = Train((loco, coach), speed=50.0)
    system = TrainBridgeSystem(paper, train)
    matrices = system.matrices(system.contact(parked(train, 230.0)))
    M, K = matrices.M, matrices.K
    rng = np.random.default_rng(11)
    u0 = np.linalg.solve(K, system.gravity_load(matrices)) * (1 + 0.3 * rng.standard_normal(system.n_dof))
    v0 = 0.01 * rng.standard_normal(system.n_dof) / np.sqrt(np.diag(M))
    energy = []

    def observe(step, t, u, v, a):
        energy.append(0.5 * v[:, 0] @ M @ v[:, 0] + 0.5 * u[:, 0] @ K @ u[:, 0])

    undamped = ConstantSystem(M, np.zeros_like(M), K)
    newmark(undamped, np.arange(2001) * 0.005, u0[:, None], v0[:, None], observe, gamma=gamma,
            beta=0.25 * (gamma + 0.5) ** 2)
    return np.array(energy)


def test_free_vibration_of_the_parked_coupled_system_keeps_its_energy(paper, loco, coach):
    energy = parked_free_vibration(paper, loco, coach, gamma=0.5)
    assert np.abs(energy / energy[0] - 1.0).max() < 1e-10
    # the same check sees numerical damping where there is some (γ > 1/2)
    damped = parked_free_vibration(paper, loco, coach, gamma=0.6)
    assert damped[-1] < 0.99 * damped[0]


# --------------------------------------------------------------------------------------------
# Wave passage: continuity of the contact motion at the abutments
# --------------------------------------------------------------------------------------------


def gaussian_cosine(t, amplitude, centre, width, omega):
    """Displacement (m), velocity, acceleration of ``amplitude·exp(−((t−centre)/width)²)·cos(ω(t−centre))``."""
    s = (t - centre) / width
    envelope = np.exp(-(s**2))
    d_envelope = -2 * s / width * envelope
    dd_envelope = (4 * s**2 - 2) / width**2 * envelope
    c, sn = np.cos(omega * (t - centre)), np.sin(omega * (t - centre))
    return (amplitude * envelope * c,
            amplitude * (d_envelope * c - envelope * omega * sn),
            amplitude * (dd_envelope * c - 2 * d_envelope * omega * sn - envelope * omega**2 * c))


def abutment_crossing(paper, loco, ground):
    """Car-body and front-bogie accelerations (4, nt) of one locomotive entering the bridge under a
    smooth wave-passage ground motion centred on its entry; entry times (4,) s; step (s)."""
    train = Train((loco,), speed=50.0, lead_in=130.0)
    entries = (train.lead_in + train.wheelset_setback[0]) / train.speed
    record_dt = 0.001
    record_t = np.arange(0.0, 5.0, record_dt)
    components = [gaussian_cosine(record_t, amplitude, entries.mean(), 0.5, 2 * np.pi)
                  for amplitude in (0.05, 0.03)]  # lateral, vertical (m)
    assert max(np.abs(c[k][0]) for c in components for k in range(3)) < 1e-9  # quiet at t = 0
    history = GroundHistory(record_dt, *(np.stack([c[k] for c in components])[:, :, None] for k in range(3)),
                            paper.foundation_x, 1000.0)
    system = TrainBridgeSystem(paper, train, ground)
    outputs = [Output(f"{b}.{d}", d, 2, vehicle=0, body=b) for b in ("c", "t1") for d in ("lateral", "vertical")]
    dt = 0.004
    t = np.arange(0.0, 3.6, dt)
    return run_outputs(TrainBridgeProblem(system, [history]), outputs, t), t, entries, dt


def near(t, times, steps, dt):
    return np.any(np.abs(t[:, None] - times[None, :]) < (steps + 0.5) * dt, axis=1)


def test_car_body_accelerations_do_not_jump_when_wheelsets_cross_the_abutment(paper, loco):
    moving, t, entries, dt = abutment_crossing(paper, loco, "moving")
    rigid, *_ = abutment_crossing(paper, loco, "rigid")
    car, bogie = slice(0, 2), slice(2, 4)
    # Second differences: a jump J between two steps gives ~J, a kink (slope jump s) ~s·Δt and a
    # smooth history ~ä·Δt² — the same near the entries as anywhere else.
    second = np.abs(np.diff(moving, 2, axis=1))
    first = np.abs(np.diff(moving, axis=1))
    at_entry2 = near(t[1:-1], entries, 2, dt)
    at_entry1 = near(t[:-1] + dt / 2, entries, 2, dt)
    smooth_car = second[car][:, ~at_entry2].max(axis=1)
    assert np.all(second[car][:, at_entry2].max(axis=1) <= 1.5 * smooth_car)
    # The paper's rigid ground makes every wheelset jump by the abutment's displacement as it enters:
    # the bogie accelerations jump by ~2k_h1·u_abutment/M_t (the moving ground leaves them only a
    # kink, from the slope of the quasi-static deck field at the abutment), and the car body behind
    # the secondary suspension turns a sharp corner (its jerk jumps), far beyond the smooth level.
    rigid_second = np.abs(np.diff(rigid, 2, axis=1))
    rigid_first = np.abs(np.diff(rigid, axis=1))
    assert np.all(rigid_second[car][:, at_entry2].max(axis=1) > 10 * smooth_car)
    assert np.all(rigid_first[bogie][:, at_entry1].max(axis=1) > 100 * first[bogie][:, at_entry1].max(axis=1))


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.0, -5.0, np.nan, np.inf])
def test_train_speed_must_be_positive_and_finite(loco, speed):
    with pytest.raises(InputError, match=r"train\.speed"):
        Train((loco,), speed=speed)


@pytest.mark.parametrize("step", [0.0, -0.01])
def test_engine_rejects_a_non_positive_time_step(paper, loco, step):
    system = TrainBridgeSystem(paper, Train((loco,), speed=50.0))
    problem = TrainBridgeProblem(system, [], gravity=True)
    with pytest.raises(InputError, match="dt|step"):
        newmark(problem, np.arange(5) * step)


def test_an_unstable_coupled_run_stops_naming_the_time_and_the_dof(paper, loco):
    train = Train((loco,), speed=50.0, lead_in=0.0)
    problem = TrainBridgeProblem(TrainBridgeSystem(paper, train), [], gravity=True)
    t = np.arange(400) * 0.2  # β ≈ 0 is only conditionally stable: ω·Δt ≫ 2 for the stiff modes
    reached = []
    with pytest.raises(NonFiniteStateError, match=r"t = [0-9.]+ s") as raised:
        newmark(problem, t, observe=lambda step, *_: reached.append(step), beta=1e-9)
    assert 0 < raised.value.time <= t[-1] and raised.value.time == pytest.approx(t[len(reached)])
    assert 0 <= raised.value.dof < problem.n_dof
    assert f"DOF {raised.value.dof}" in str(raised.value)


def test_ground_motion_reaches_the_wheelsets_past_the_bridge_as_the_dense_map_says(paper):
    """ground_to_wheelsets (the points past the bridge applied as 3 × 2 blocks) equals W·ground."""
    from tbsym.solve.model.coupled import StepState, TrainBridgeSystem
    from tbsym.solve.model.train import Train

    train = Train.from_names(["locomotive", "coach", "coach"], 50.0, 10.0)
    system = TrainBridgeSystem(paper, train)
    t = (paper.length + 10.0 + 30.0) / 50.0  # the front vehicle past the right abutment, the others on
    step = StepState(system, t)
    W, beyond = step.wheelset_map
    assert beyond.size >= 4
    rng = np.random.default_rng(2)
    ground = rng.standard_normal((W.shape[-1], 5)) + 1j * rng.standard_normal((W.shape[-1], 5))
    dense = np.einsum("vrg,gk->vrk", W, ground)
    np.testing.assert_allclose(system.ground_to_wheelsets(step.contact, W, ground), dense, rtol=0, atol=1e-13)


@pytest.mark.parametrize("complex_columns", [True, False])
def test_ground_loads_equal_the_wheelset_space_loads_plus_the_support_load(paper, complex_columns):
    """ground_load (the foundations' load rows in one product, the points past the bridge each on
    its own vehicle) equals the loads formed through wheelset space: irregularity_load of the
    wheelset motion W·ground, plus the Eq. (17) support load of the foundations' accelerations."""
    from tbsym.solve.model.coupled import StepState, TrainBridgeSystem
    from tbsym.solve.model.train import Train

    train = Train.from_names(["locomotive", "coach", "coach", "coach"], 50.0, 10.0)
    system = TrainBridgeSystem(paper, train)
    t = (paper.length + 10.0 + 60.0) / 50.0  # two vehicles past the right abutment, the others on it
    step = StepState(system, t)
    W, beyond = step.wheelset_map
    assert beyond.size >= 8 and np.any(step.contact.on_bridge)
    rng = np.random.default_rng(3)
    motion = [rng.standard_normal((W.shape[-1], 6)) for _ in range(3)]
    if complex_columns:
        motion = [m + 1j * rng.standard_normal(m.shape) for m in motion]
    loads = system.ground_load(step.matrices, step.contact, W, motion)
    wheelsets = [np.einsum("vrg,gk->vrk", W, m) for m in motion]
    reference = system.irregularity_load(step.matrices, *wheelsets)
    reference[system.bridge_slice] += system.support_load(motion[2][:2 * system.n_foundations])
    np.testing.assert_allclose(loads, reference, rtol=0, atol=1e-10 * np.abs(reference).max())


@pytest.mark.parametrize("complex_columns", [False, True])
def test_loads_written_into_a_single_precision_block_are_the_double_ones_rounded(paper, complex_columns):
    """ground_load and irregularity_load form their products in the precision of the block they
    write into: in float32 / complex64 they equal the float64 loads to float32 rounding."""
    from tbsym.solve.model.coupled import StepState, TrainBridgeSystem
    from tbsym.solve.model.train import Train

    train = Train.from_names(["locomotive", "coach", "coach", "coach"], 50.0, 10.0)
    system = TrainBridgeSystem(paper, train)
    step = StepState(system, (paper.length + 10.0 + 60.0) / 50.0)  # vehicles on the bridge and past it
    W, _ = step.wheelset_map
    rng = np.random.default_rng(4)
    motion = [rng.standard_normal((W.shape[-1], 5)) for _ in range(3)]
    track = [rng.standard_normal((system.n_vehicles, 12, 5)) for _ in range(3)]
    if complex_columns:
        motion = [m + 1j * rng.standard_normal(m.shape) for m in motion]
        track = [r + 1j * rng.standard_normal(r.shape) for r in track]
    single = np.complex64 if complex_columns else np.float32
    for form in (lambda out: system.ground_load(step.matrices, step.contact, W, motion, out=out),
                 lambda out: system.irregularity_load(step.matrices, *track, contact=step.contact, out=out)):
        double = form(np.zeros((system.n_dof, 5), dtype=np.result_type(single, np.float64)))
        rounded = form(np.zeros((system.n_dof, 5), dtype=single))
        assert rounded.dtype == single
        scale = np.abs(double).max()
        assert scale > 0.0
        np.testing.assert_allclose(rounded, double, rtol=0, atol=2e-6 * scale)
