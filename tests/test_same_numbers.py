"""The restructuring changed no number: a small case's PEM variances, PSDs and gravity mean
against values stored before it (``tests/data/pem_1736d9f_*.npz``, computed by commit 1736d9f,
the last one before the layered package, from the ``CASE`` below on a 2-core AMD EPYC).

Double precision must agree to 1e-9 of each output's peak, the default single-precision engine
product to 5e-5: its rounding depends on the CPU's BLAS kernels and on the order of the sums,
which the product over uncoupled parts (tbsym.solve.engine.decoupled_step) changes; the worst
output is the gravity mean of a lateral wheel force, small against the float32 rounding of the
vertical forces it is computed beside (1.2e-5 from double with the dense product, 3.0e-5 with
the new one). The scheme is that of then: no prewarping (``analysis.prewarp = false``), and the
refined grids' quadrature of then, composite Simpson in the grid's coordinate (the same nodes;
the rule became the end-corrected trapezoid in issue 14, tested in tests/test_pem_generic.py)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from tbsym.solve.config.case import case_from_dict
from tbsym.solve.methods.runner import run_pem_case

DATA = Path(__file__).resolve().parent / "data"
CASE = {
    "case": {"name": "regression"},
    "bridge": {"n_modes": 12},
    "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 200.0, "lead_in": 10.0},
    "excitation": {"earthquake": {"apparent_velocity": 800.0, "band": [1.0, 40.0], "coherence": 0.3},
                   "irregularity": {"band": [0.1, 0.9]}},
    "analysis": {"dt": 0.01, "duration": 1.5, "psd_times": [0.75], "psd_decimation": 50},
    "grid": {"n_base": 8, "points_per_halfwidth": 0.5},
    "outputs": {"names": ["locomotive.lateral_acceleration", "locomotive.vertical_acceleration",
                          "vehicle2.roll_displacement", "bridge_midpoint.lateral_displacement",
                          "bridge_midpoint.vertical_acceleration", "vehicle1.w11L.vertical_force",
                          "vehicle2.w22R.lateral_force"]},
    "assessment": {"enabled": False},
}


def relative_to_peak(actual: np.ndarray, expected: np.ndarray, output_axis: int) -> float:
    """max |actual − expected| over max |expected|, per output, the worst output."""
    moved_actual = np.moveaxis(actual, output_axis, 0).reshape(actual.shape[output_axis], -1)
    moved_expected = np.moveaxis(expected, output_axis, 0).reshape(expected.shape[output_axis], -1)
    peak = np.abs(moved_expected).max(axis=1)
    return float((np.abs(moved_actual - moved_expected).max(axis=1) / peak).max())


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-9), ("single", 5e-5)])
def test_pem_numbers_are_those_before_the_restructuring(precision, tolerance, monkeypatch):
    from tbsym.solve.engine import frequency

    monkeypatch.setattr(frequency, "gregory_weights", frequency._unit_weights)  # the rule of then
    stored = np.load(DATA / f"pem_1736d9f_{precision}.npz")
    data = {**CASE, "analysis": {**CASE["analysis"], "precision": precision, "prewarp": False}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        response = run_pem_case(case_from_dict(data, "regression.toml"))
    assert list(response.outputs) == list(stored["outputs"]) and list(response.sources) == list(stored["sources"])
    # the axes to rounding: the grid's nodes pass through numpy's vectorised transcendentals,
    # whose last bits differ between CPUs (AVX2 against AVX-512 kernels)
    np.testing.assert_allclose(response.time, stored["time"], rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(response.omega, stored["omega"], rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(response.psd_time, stored["psd_time"], rtol=1e-13, atol=0.0)
    assert relative_to_peak(response.variance, stored["variance"], 1) <= tolerance
    assert relative_to_peak(response.psd, stored["psd"], 1) <= tolerance
    assert relative_to_peak(response.mean, stored["mean"], 0) <= tolerance
    # the check can fail: the stored numbers are not trivially equal to a perturbed run
    assert relative_to_peak(1.001 * response.variance, stored["variance"], 1) > tolerance
