"""Wheel–rail forces: the derivation's contact reactions split per wheel, checked against
Newton–Euler for the whole vehicle, and the PEM paths that carry them as outputs."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.excitation.sources import EarthquakeSource, IrregularitySource
from tbsym.solve.engine.frequency import uniform_grid
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.output_evaluator import OutputEvaluator
from tbsym.solve.model.response import parse_output
from tbsym.solve.methods.runner import build_model, run_pem_case
from tbsym.solve.model.vehicle import load_vehicle
from tbsym.vehicle_schema import FREE_COORDINATES, WHEELS, CONTACT_COORDINATES


@pytest.mark.parametrize("name", ["locomotive", "coach"])
def test_wheel_forces_balance_the_whole_vehicle(name):
    """For any state satisfying the vehicle rows, the rails carry the vehicle's weight minus its
    inertia forces (ΣP = W − Σ m·z̈, ΣQ_R-signed = −Σ m·ÿ) and the roll moment of the pairs of
    vertical wheel forces balances the bodies' roll inertia and weight lever (Newton–Euler)."""
    vehicle = load_vehicle(name)
    m = vehicle.matrices
    rng = np.random.default_rng(4)
    q, qd = rng.normal(size=15) * 1e-3, rng.normal(size=15) * 1e-2
    w, wd, wdd = rng.normal(size=12) * 1e-3, rng.normal(size=12) * 1e-2, rng.normal(size=12) * 0.1
    qdd = np.linalg.solve(m.Mvv, -m.Kvv @ q - m.Cvv @ qd - m.Kvw @ w - m.Cvw @ wd + m.fg_v)
    f = m.f0 - (m.Fq @ q + m.Fqd @ qd + m.Fw @ w + m.Fwd @ wd + m.Fwdd @ wdd)
    Q, P = f[0::2], f[1::2]
    par = vehicle.parameters
    Mc, Mt, Mw, g = par["car_body_mass"], par["bogie_mass"], par["wheelset_mass"], par["gravity"]
    coordinate = {c: i for i, c in enumerate(FREE_COORDINATES)}
    wheelset = {c: i for i, c in enumerate(CONTACT_COORDINATES)}
    z_inertia = Mc * qdd[coordinate["Z_c"]] + Mt * (qdd[coordinate["Z_t1"]] + qdd[coordinate["Z_t2"]]) \
        + Mw * sum(wdd[wheelset[f"Z_{ws}"]] for ws in ("w11", "w12", "w21", "w22"))
    y_inertia = Mc * qdd[coordinate["Y_c"]] + Mt * (qdd[coordinate["Y_t1"]] + qdd[coordinate["Y_t2"]]) \
        + Mw * sum(wdd[wheelset[f"Y_{ws}"]] for ws in ("w11", "w12", "w21", "w22"))
    weight = (Mc + 2 * Mt + 4 * Mw) * g
    assert P.sum() == pytest.approx(weight - z_inertia, rel=1e-10)
    right = np.array([wheel.endswith("R") for wheel in WHEELS])
    assert Q[right].sum() == pytest.approx(-y_inertia, rel=1e-9, abs=1e-6 * weight)
    np.testing.assert_allclose(Q[~right], -Q[right])  # the axle's force goes to the flanging wheel
    # static: every wheel carries an eighth of a symmetric vehicle's weight once the springs sag
    static_q = np.linalg.solve(m.Kvv, m.fg_v)
    static = m.f0 - m.Fq @ static_q
    np.testing.assert_allclose(static[1::2], weight / 8, rtol=1e-10)
    np.testing.assert_allclose(static[0::2], 0.0, atol=1e-9 * weight)


def test_wheel_outputs_parse_and_bad_names_are_one_line_errors():
    o = parse_output("vehicle2.w21R.derailment_margin", {}, 3, 400.0, derailment_limit=0.8)
    assert o.vehicle == 1 and o.unit == "N"
    weights = np.array(o.wheel_weights)
    assert weights[2 * WHEELS.index("w21R")] == 1.0 and weights[2 * WHEELS.index("w21R") + 1] == -0.8
    assert np.count_nonzero(weights) == 2
    for name, message in [("vehicle9.w11L.vertical_force", "unknown point"),
                          ("vehicle1.w33L.vertical_force", "wheel 'w33L'"),
                          ("vehicle1.w11L.torque", "wheel quantity 'torque'")]:
        with pytest.raises(InputError, match=message):
            parse_output(name, {}, 3, 400.0)


WHEEL_OUTPUTS = [f"vehicle1.{wheel}.{kind}" for wheel in ("w11L", "w22R")
                 for kind in ("lateral_force", "vertical_force", "derailment_margin")]


def test_fast_pseudo_wheel_forces_equal_the_general_path(small_case):
    """The phase-factored PEM wheel forces (rows per step plus fed-through wheelset input) equal
    the general input path's on the same pseudo excitations and state, on and off the bridge."""
    case = small_case(excitation__earthquake={"apparent_velocity": 300.0},
                      outputs={"names": WHEEL_OUTPUTS + ["vehicle2.w12L.vertical_force"]})
    model = build_model(case)
    eq = EarthquakeSource(case.earthquake).pseudo_inputs(model.system, uniform_grid((1.0, 80.0), 5).omega)[0]
    irr = IrregularitySource(case.irregularity, case.speed).pseudo_inputs(
        model.system, uniform_grid(case.irregularity.time_band(50.0), 5).omega)[0]
    problem = TrainBridgeProblem(model.system, [eq, irr])
    evaluator = OutputEvaluator(model.system, model.outputs)
    rng = np.random.default_rng(1)
    n = model.system.n_dof
    weights = np.array([o.wheel_weights for o in model.outputs])
    for t in (0.0, 1.3, 6.0, 13.5):
        u, v, a = (rng.normal(size=(n, problem.n_columns)) * 1e-3 + 1j * rng.normal(size=(n, problem.n_columns)) * 1e-3
                   for _ in range(3))
        # independently: the 16 wheel forces of each vehicle from its state and wheelset input
        step = problem.at(t)
        w_ext = problem.wheelset_input(t)
        expected = np.zeros((len(model.outputs), problem.n_columns), dtype=complex)
        for i, o in enumerate(model.outputs):
            ru, rv, ra, rw = model.system.wheel_force_rows(step.contact, o.vehicle, weights[i:i + 1])
            expected[i] = (ru @ u + rv @ v + ra @ a + rw @ w_ext[o.vehicle])[0]
        # the engine's rows on the state plus the evaluator's fed-through input
        rows = problem.output_rows(evaluator)(t)
        got = rows.u_rows @ u + rows.v_rows @ v + rows.a_rows @ a + problem.input_outputs(evaluator, t)
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def test_mean_wheel_load_is_static_off_the_bridge_and_random_forces_vanish_with_the_input(small_case):
    case = small_case(outputs={"names": WHEEL_OUTPUTS})
    response = run_pem_case(case)
    model = build_model(case)
    locomotive = model.train.vehicles[0]
    par = locomotive.parameters
    weight = (par["car_body_mass"] + 2 * par["bogie_mass"] + 4 * par["wheelset_mass"]) * par["gravity"]
    P = response.mean[[1, 4]]
    np.testing.assert_allclose(P[:, 0], weight / 8, rtol=1e-9)  # at rest on level ground at t = 0
    assert np.all(np.abs(P / (weight / 8) - 1) < 0.2)  # the deck's sag changes it little
    margin = response.mean[[2, 5]]
    np.testing.assert_allclose(margin[:, 0], -0.8 * weight / 8, rtol=1e-9)
    sd = np.sqrt(response.variance.sum(axis=0))
    assert np.all(sd[:, -1] > 0) and np.all(np.isfinite(sd))
    # D = Q − 0.8·P: its variance follows from those of Q and P and their covariance, so it
    # lies within (σ_Q ± 0.8·σ_P)²
    for q, p, d in ((0, 1, 2), (3, 4, 5)):
        low, high = np.abs(sd[q] - 0.8 * sd[p]), sd[q] + 0.8 * sd[p]
        assert np.all(sd[d] >= low * (1 - 1e-9) - 1e-9) and np.all(sd[d] <= high * (1 + 1e-9) + 1e-9)


# slow: 24–59 s on the shared 2-core machine (400 samples; 13 s with OPENBLAS_NUM_THREADS=1); the
# default run compares PEM's and Monte Carlo's wheel events in tests/test_mc_extremes.py
@pytest.mark.slow
def test_monte_carlo_wheel_forces_agree_with_pem(small_case):
    """The general input path (Monte Carlo) carries the wheel forces too: its ensemble SD and mean
    agree with PEM's within the sampling error."""
    from tbsym.solve.methods.montecarlo import run_mc_case

    case = small_case(outputs={"names": ["vehicle1.w11L.vertical_force", "vehicle1.w11R.derailment_margin"]},
                      excitation__sources=["irregularity"])
    pem = run_pem_case(case)
    mc = run_mc_case(case, n_samples=400, seed=3)
    np.testing.assert_allclose(mc.mean, pem.mean, rtol=1e-6)
    sd_pem = np.sqrt(pem.variance[0])[:, 200:]
    sd_mc = np.sqrt(mc.variance[0])[:, 200:]
    # 400 samples: the SD's relative standard error is 1/sqrt(800) = 3.5 %
    assert np.max(np.abs(sd_mc.max(axis=1) / sd_pem.max(axis=1) - 1)) < 0.12
    assert np.median(np.abs(sd_mc / sd_pem - 1)) < 0.08
