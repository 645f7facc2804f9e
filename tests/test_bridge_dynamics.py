"""Bridge dynamics through the production path: moving load (Frýba) and multi-support ground motion.

1. A constant force crossing a simply supported span: the production modal model (BridgeModel
   modes and damping, ``deck_modal_values``) integrated by the engine against Frýba's analytic
   modal series (Frýba, *Vibration of solids and structures under moving loads*, 1999, Ch. 1).
2. The bridge alone under a deterministic wave-passage ground motion: the quasi-static + modal
   split of ``TrainBridgeProblem`` against a direct Newmark integration of the full free-DOF FE
   model in absolute coordinates with prescribed support displacements.
"""

from functools import lru_cache

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from tbsym.solve.model.bridge import BridgeSpec, Section, build_bridge
from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import ConstantSystem, OutputMatrices
from tbsym.solve.excitation.inputs import GroundHistory
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.response import parse_output
from tbsym.solve.model.train import Train

VERTICAL = 2  # component index of Zb in deck_*_values


# --------------------------------------------------------------------------------------------
# 1. Frýba: a constant force crossing a simply supported beam
# --------------------------------------------------------------------------------------------

SPAN = 40.0  # m
DECK = Section.paper()
BENDING_STIFFNESS = DECK.youngs_modulus * DECK.I_vertical  # E·I, N·m²
LINE_MASS = DECK.density * DECK.area  # μ, kg/m
FIRST_OMEGA = (np.pi / SPAN) ** 2 * np.sqrt(BENDING_STIFFNESS / LINE_MASS)  # rad/s
FORCE = 1.0e5  # N, positive down (+z)
SPEED_PARAMETER = 0.25  # Frýba's α = c / (2·f1·L): well below the critical α = 1, yet a DAF ≈ 1.25


def fryba_deflection(x, t, speed, omega_b, n_terms=300):
    """Deflection w(x, t) (m, +down) of a simply supported Euler–Bernoulli beam (SPAN, E·I, μ)
    under FORCE (N) entering at x = 0 at t = 0 with ``speed`` c (m/s), from rest.

    Frýba's modal series: w = Σ_j sin(jπx/L)·q_j(t) with, for 0 ≤ t ≤ L/c,
    q̈_j + 2ω_b·q̇_j + ω_j²·q_j = (2P/(μL))·sin(jπct/L) (ω_b his viscous damping, 1/s) solved in
    closed form; after the force leaves, free vibration from the state at t = L/c. Undamped this
    is his v0·Σ [sin(jωt) − (α/j)·sin(ω_j t)]·sin(jπx/L) / (j²(j² − α²)), v0 = 2PL³/(π⁴EI).
    """
    j = np.arange(1, n_terms + 1)[:, None]
    omega_j = j**2 * FIRST_OMEGA
    forcing = j * np.pi * speed / SPAN  # rad/s
    damped = np.sqrt(omega_j**2 - omega_b**2)
    gain = (2.0 * FORCE / (LINE_MASS * SPAN)) / (omega_j**2 - forcing**2 + 2j * omega_b * forcing)
    # homogeneous part e^{−ω_b t}(A cos ω_d t + B sin ω_d t) cancelling the particular one at t = 0
    A = -gain.imag
    B = (-forcing * gain.real + omega_b * A) / damped

    def crossing(time):
        harmonic = gain * np.exp(1j * forcing * time)
        decay = np.exp(-omega_b * time)
        cos, sin = np.cos(damped * time), np.sin(damped * time)
        q = harmonic.imag + decay * (A * cos + B * sin)
        q_dot = (1j * forcing * harmonic).imag + decay * (
            (-omega_b * A + damped * B) * cos - (omega_b * B + damped * A) * sin
        )
        return q, q_dot

    exit_time = SPAN / speed
    t = np.asarray(t, float)[None, :]
    q, _ = crossing(np.minimum(t, exit_time))
    q_exit, v_exit = crossing(np.array([[exit_time]]))
    after = np.maximum(t - exit_time, 0.0)
    free = np.exp(-omega_b * after) * (
        q_exit * np.cos(damped * after) + (v_exit + omega_b * q_exit) / damped * np.sin(damped * after)
    )
    q = np.where(t <= exit_time, q, free)
    return (np.sin(j * np.pi * x / SPAN) * q).sum(axis=0)


def test_fryba_series_helper_is_his_printed_undamped_formula():
    alpha = SPEED_PARAMETER
    speed = alpha * FIRST_OMEGA * SPAN / np.pi
    t = np.linspace(0.0, SPAN / speed, 301)
    j = np.arange(1, 301)[:, None]
    v0 = 2 * FORCE * SPAN**3 / (np.pi**4 * BENDING_STIFFNESS)
    omega = np.pi * speed / SPAN
    printed = v0 * (
        (np.sin(j * omega * t) - alpha / j * np.sin(j**2 * FIRST_OMEGA * t)) * np.sin(j * np.pi / 2) / (j**2 * (j**2 - alpha**2))
    ).sum(axis=0)
    np.testing.assert_allclose(fryba_deflection(SPAN / 2, t, speed, 0.0), printed, atol=1e-12 * np.max(np.abs(printed)))


@pytest.mark.parametrize("damping_ratio", [0.0, 0.02])
def test_constant_force_crossing_a_simple_span_matches_fryba(damping_ratio):
    """Midspan deflection history within 1 % of its peak, during the crossing and two periods after.

    Frýba's damping 2μω_b·ẇ is mass-proportional: Rayleigh α = 2ω_b, β = 0 gives every FE mode
    the same modal damping 2ω_b. The FE beam keeps 24 modes (7 of them vertical, up to 49·ω1)."""
    omega_b = damping_ratio * FIRST_OMEGA
    bridge = build_bridge(
        BridgeSpec(spans=(SPAN,), deck=DECK, deck_elements=40, n_modes=24, rayleigh_alpha=2 * omega_b, rayleigh_beta=0.0)
    )
    np.testing.assert_allclose(bridge.modal_damping, 2 * omega_b, atol=1e-9)
    first_period = 2 * np.pi / FIRST_OMEGA
    speed = SPEED_PARAMETER * FIRST_OMEGA * SPAN / np.pi  # c = 2α·f1·L, 76 m/s here
    exit_time = SPAN / speed
    dt = first_period / 200
    t = np.arange(0.0, exit_time + 2 * first_period + dt / 2, dt)

    n = bridge.n_modes

    def modal_load(time):  # (n, 1) modal force of FORCE at x = c·t, zero once it has left
        x = speed * time
        if x > SPAN:
            return np.zeros((n, 1))
        return FORCE * bridge.deck_modal_values([x])[0, VERTICAL, :, None]

    # DOF order: the bridge's modal coordinates (Φᵀ·Mbb·Φ = I).
    system = ConstantSystem(np.eye(n), np.diag(bridge.modal_damping), np.diag(bridge.omega**2), loads=modal_load)
    midspan_rows = bridge.deck_modal_values([SPAN / 2])[:, VERTICAL, :]  # (1, n)
    history = []
    newmark(system, t, outputs=OutputMatrices(u_rows=midspan_rows),
            observe_outputs=lambda step, time, y: history.append(float(y[0, 0])))
    computed = np.array(history)
    analytic = fryba_deflection(SPAN / 2, t, speed, omega_b)

    peak = np.max(np.abs(analytic))
    assert np.max(np.abs(computed - analytic)) < 0.01 * peak

    # Non-trivial case: the dynamic answer is far from the quasi-static influence line
    # P·a(3L² − 4a²)/(48EI), a = distance of the force from the nearer support.
    static_peak = FORCE * SPAN**3 / (48 * BENDING_STIFFNESS)
    assert peak / static_peak > 1.15  # dynamic amplification (1.26 undamped, 1.23 at 2 %)
    a = np.clip(speed * t, 0.0, SPAN)
    a = np.minimum(a, SPAN - a)
    quasi_static = np.where(speed * t <= SPAN, FORCE * a * (3 * SPAN**2 - 4 * a**2) / (48 * BENDING_STIFFNESS), 0.0)
    during = t <= exit_time
    assert np.max(np.abs(quasi_static - analytic)[during]) > 0.15 * peak


# --------------------------------------------------------------------------------------------
# 2. The bridge alone under multi-support ground motion with wave passage
# --------------------------------------------------------------------------------------------

WAVE_VELOCITY = 500.0  # m/s, apparent; lags up to 0.8 s over the 400 m bridge
# Ground displacement at the left abutment, per component (lateral, vertical): a Gaussian-
# modulated sine D·exp(−s²/2τ²)·sin(ω0·s), s = t − t_c. Its velocity and acceleration are the
# exact derivatives, so the displacement is the exact double integral of the acceleration from
# rest; the spectrum is a Gaussian around ω0 of width 1/τ, here near the first vertical (11.4
# rad/s) and lateral (15.4 rad/s) modes and negligible (< e⁻¹⁸) above 25 rad/s — far below the
# 60th mode (171 rad/s), so modal truncation is not what is measured.
GROUND_AMPLITUDE = np.array([0.010, 0.006])  # m
GROUND_OMEGA = np.array([15.5, 12.0])  # rad/s
GROUND_WIDTH = np.array([0.6, 0.6])  # τ, s
GROUND_CENTRE = 6.0 * GROUND_WIDTH  # t_c, s: the motion is at rest (< 2e-8 D) at t = 0
DURATION = 11.0  # s: the pulse has passed every foundation and the bridge has rung for ~4 s
OUTPUT_NAMES = [f"bridge_midpoint.{d}_{q}" for d in ("lateral", "vertical") for q in ("displacement", "acceleration")]


def ground_motion(t):
    """Left-abutment ground (displacement m, velocity m/s, acceleration m/s²) at times t (s):
    (3, 2, *t.shape), components lateral y and vertical z (+down)."""
    t = np.asarray(t, float)[..., None]
    s = t - GROUND_CENTRE
    envelope = np.exp(-0.5 * (s / GROUND_WIDTH) ** 2)
    slope = -s / GROUND_WIDTH**2 * envelope
    curvature = (s**2 / GROUND_WIDTH**4 - 1.0 / GROUND_WIDTH**2) * envelope
    sin, cos = np.sin(GROUND_OMEGA * s), np.cos(GROUND_OMEGA * s)
    w, d = GROUND_OMEGA, GROUND_AMPLITUDE
    displacement = d * envelope * sin
    velocity = d * (slope * sin + w * envelope * cos)
    acceleration = d * (curvature * sin + 2 * w * slope * cos - w**2 * envelope * sin)
    return np.moveaxis(np.stack([displacement, velocity, acceleration]), -1, 1)


PAPER_ALPHA = BridgeSpec.paper().rayleigh_alpha  # 0.0108 1/s


@lru_cache(maxsize=None)
def paper_bridge(alpha=PAPER_ALPHA):
    """The paper's bridge (default 60 modes, C = α·M + 0.1583e-2·K) with Rayleigh α (1/s)."""
    return build_bridge(BridgeSpec(rayleigh_alpha=alpha))


@lru_cache(maxsize=None)
def split_response(dt, alpha=PAPER_ALPHA):
    """Midspan outputs (OUTPUT_NAMES, nt) from the production quasi-static + modal split, and
    their quasi-static part alone (the same outputs with a zero modal state)."""
    bridge = paper_bridge(alpha)
    L = bridge.length
    record_dt = dt / 2  # GroundHistory interpolates (cubic) at t − x_k/ve
    record = ground_motion(np.arange(0.0, DURATION + 2.0, record_dt))[..., None]  # (3, 2, nt, 1)
    system = TrainBridgeSystem(bridge, Train((), 50.0))  # an empty train: the bridge alone
    problem = TrainBridgeProblem(system, [GroundHistory(record_dt, *record, bridge.foundation_x, WAVE_VELOCITY)])
    points = {"bridge_midpoint": {"x": L / 2}}
    outputs = [parse_output(name, points, 0, L) for name in OUTPUT_NAMES]
    total, quasi = [], []

    def observe(step, time, u, v, a):
        total.append(problem.evaluate(outputs, time, u, v, a)[:, 0].copy())
        zero = np.zeros_like(u)
        quasi.append(problem.evaluate(outputs, time, zero, zero, zero)[:, 0].copy())

    newmark(problem, time_grid(dt), observe=observe)
    return np.array(total).T, np.array(quasi).T


@lru_cache(maxsize=None)
def direct_response(dt, alpha=PAPER_ALPHA):
    """Midspan outputs (OUTPUT_NAMES, nt) of the full FE model in absolute coordinates,
    ``Mbb·ẍb + Cbb·ẋb + Kbb·xb = −Mbs·ẍs − Cbs·ẋs − Kbs·xs`` with C = αM + βK on the full model
    and the support DOFs xs prescribed (uy, uz of foundation k: the ground at t − x_k/ve; every
    other support DOF fixed), integrated by an independent sparse Newmark (γ = ½, β = ¼)."""
    bridge = paper_bridge(alpha)
    spec = bridge.spec
    free, support = bridge.free_dofs, bridge.support_dofs
    damping = (spec.rayleigh_alpha * bridge.M + spec.rayleigh_beta * bridge.K).tocsc()
    # Free/free and free/support blocks, rows free_dofs, columns free_dofs or support_dofs.
    Cbb, Cbs = damping[free][:, free], damping[free][:, support]
    Mbb, Mbs, Kbb, Kbs = bridge.Mbb, bridge.Mbs, bridge.Kbb, bridge.Kbs
    lags = bridge.foundation_x / WAVE_VELOCITY
    index = bridge.foundation_support_index  # (N, 2): uy, uz positions in xs

    def support_motion(time):  # (3, n_support): xs, ẋs, ẍs
        local = time - lags
        ground = ground_motion(local) * (local >= 0.0)  # (3, 2, N)
        xs = np.zeros((3, bridge.n_support))
        xs[:, index[:, 0]] = ground[:, 0]
        xs[:, index[:, 1]] = ground[:, 1]
        return xs

    def load(xs):
        return -(Mbs @ xs[2] + Cbs @ xs[1] + Kbs @ xs[0])

    deck = bridge.deck_dof_interpolation([bridge.length / 2])  # rows (Yb, θb, Zb)

    def midspan(xb, ab, xs):
        displacement = deck @ bridge.full_vector(xb, xs[0])
        acceleration = deck @ bridge.full_vector(ab, xs[2])
        return [displacement[0], acceleration[0], displacement[2], acceleration[2]]

    t = time_grid(dt)
    effective = spla.splu((Mbb + (dt / 2) * Cbb + (dt * dt / 4) * Kbb).tocsc())
    xs = support_motion(t[0])
    xb = np.zeros(bridge.n_free)
    vb = np.zeros(bridge.n_free)
    ab = spla.splu(Mbb.tocsc()).solve(load(xs))
    rows = [midspan(xb, ab, xs)]
    for time in t[1:]:
        xs = support_motion(time)
        x_pred = xb + dt * vb + (dt * dt / 4) * ab
        v_pred = vb + (dt / 2) * ab
        ab = effective.solve(load(xs) - Cbb @ v_pred - Kbb @ x_pred)
        xb = x_pred + (dt * dt / 4) * ab
        vb = v_pred + (dt / 2) * ab
        rows.append(midspan(xb, ab, xs))
    return np.array(rows).T


def time_grid(dt):
    return np.arange(0.0, DURATION + dt / 2, dt)


def relative_errors(split, direct):
    """(peak, RMS, max pointwise / peak) relative differences per output row."""
    peak = np.max(np.abs(direct), axis=1)
    rms = np.sqrt(np.mean(direct**2, axis=1))
    return (
        np.abs(np.max(np.abs(split), axis=1) / peak - 1),
        np.abs(np.sqrt(np.mean(split**2, axis=1)) / rms - 1),
        np.max(np.abs(split - direct), axis=1) / peak,
    )


def test_bridge_alone_split_matches_direct_absolute_integration_under_wave_passage():
    """Peak and RMS of the midspan lateral/vertical displacement and acceleration within 1 %.

    Damping: the paper's Rayleigh damping on both sides. With R = −Kbb⁻¹·Kbs the β-part of the
    Eq. (17) damping term vanishes identically; the split drops only α·Φᵀ(Mbb·R + Mbs)·ẋs, which
    relative to the kept inertia load Φᵀ(Mbb·R + Mbs)·ẍs is about α/ω0 ≈ 1e-3 in this band, so
    the comparison measures the method, not that approximation (measured: it adds about 0.05 %
    of the peak; the α = 0 case is the next test).
    """
    split, quasi = split_response(0.005)
    direct = direct_response(0.005)
    peak_error, rms_error, pointwise = relative_errors(split, direct)
    for name, p, r, m in zip(OUTPUT_NAMES, peak_error, rms_error, pointwise):
        assert p < 0.01 and r < 0.01 and m < 0.01, (name, p, r, m)
    # The modal (dynamic) part is a real share of every output, so the 1 % does test it.
    dynamic_share = np.max(np.abs(split - quasi), axis=1) / np.max(np.abs(split), axis=1)
    assert np.all(dynamic_share > 0.3), dict(zip(OUTPUT_NAMES, dynamic_share))
    # Wave passage is at work: the midspan's vertical quasi-static motion (pier tops lagging
    # ~0.4 s, ~5 rad at 12 rad/s) is far from the left abutment's.
    abutment = ground_motion(time_grid(0.005))[0, 1]  # (nt,) vertical displacement
    assert np.max(np.abs(quasi[2] - abutment)) > 0.8 * np.max(np.abs(abutment))


@pytest.mark.slow  # 17–53 s: four runs at Δt = 5 and 2.5 ms
def test_without_the_dropped_damping_term_the_difference_is_the_second_order_time_step_error():
    """With α = 0 the split drops nothing (the β-part of Eq. 17's damping term is identically
    zero), so what remains is the direct run's Newmark period error on the quasi-static motion,
    which the split carries exactly (and a modal-truncation floor ~1e-4): halving Δt cuts the
    difference by about four. With the paper's α the dropped α-term adds ~5e-4 of the peak."""
    coarse = relative_errors(split_response(0.005, 0.0)[0], direct_response(0.005, 0.0))[2]
    fine = relative_errors(split_response(0.0025, 0.0)[0], direct_response(0.0025, 0.0))[2]
    assert np.all(coarse / fine > 2.8), coarse / fine
    assert np.all(fine < 4e-4), fine
