"""A third random source, defined in this file alone, through PEM and Monte Carlo.

The source: a stationary band-limited white-noise lateral force on the deck at midspan, two-sided
PSD S0 (N²·s/rad) on low ≤ |ω| ≤ high. It implements the source interface
(:class:`tbsym.solve.excitation.sources.RandomSource`): its band, its pseudo excitations, its
seeded samples, its start rule and its load pattern. Nothing outside this file knows of it.

* With the train on the bridge, PEM's SD lies within Monte Carlo's chi-square band.
* With the train absent (the bridge alone is time invariant), PEM started in the steady state
  gives a variance constant in time and equal to the frequency-domain solution
  ``σ² = 2∫ |φ(x)ᵀ·H(ω)·φ(x)|²·S0 dω``, H = (K − ω²M + iωC)⁻¹, integrated here independently
  by adaptive quadrature.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import quad

from tbsym.solve.config.case import case_from_dict
from tbsym.solve.excitation.inputs import InputSet
from tbsym.solve.excitation.sources import RandomSource, SourceSampler
from tbsym.solve.methods.montecarlo import run_mc_case
from tbsym.solve.methods.montecarlo_statistics import chi_square_band
from tbsym.solve.methods.runner import build_model, run_pem_case

LEVEL = 4.0e8  # N²·s/rad, two-sided: σ_f = sqrt(2·S0·(high − low)) ≈ 0.17 MN
BAND = (2.0, 40.0)  # rad/s


def deck_pattern(system, x: float) -> np.ndarray:
    """(n_modes,) modal force of a unit lateral force (N) on the deck at x (m)."""
    return system.bridge.deck_modal_values(np.array([x]))[0, 0]


class PseudoDeckForce(InputSet):
    """PEM columns: column k is the force ``sqrt(S0)·e^{iω_k t}`` (N·√(s/rad)) at x."""

    dtype = np.dtype(complex)

    def __init__(self, pattern: np.ndarray, omega: np.ndarray, amplitude: float):
        self.pattern, self.omega, self.amplitude = pattern, omega, amplitude
        self.n_columns = omega.size

    def loads(self, step):
        system = step.system
        F = np.zeros((system.n_dof, self.n_columns), dtype=complex)
        F[system.bridge_slice] = self.pattern[:, None] * (self.amplitude * np.exp(1j * self.omega * step.t))
        return F


class SampledDeckForce(InputSet):
    """Monte Carlo columns: sample s is ``Σ_n a·cos(ω_n t + φ_ns)`` (N), padded to ``width``."""

    def __init__(self, pattern, omega, amplitude, phases, width, offset):
        self.pattern, self.omega, self.amplitude, self.phases = pattern, omega, amplitude, phases
        self.n_columns, self.offset = width, offset

    def loads(self, step):
        system = step.system
        force = np.zeros(self.n_columns)
        count = self.phases.shape[0]
        force[self.offset:self.offset + count] = self.amplitude * np.cos(self.omega * step.t + self.phases).sum(axis=1)
        F = np.zeros((system.n_dof, self.n_columns))
        F[system.bridge_slice] = self.pattern[:, None] * force
        return F


class DeckForceSampler(SourceSampler):
    def __init__(self, source: "DeckWhiteNoise", system, n_lines: int = 600):
        low, high = source.band()
        step = (high - low) / n_lines
        self.omega = low + step * (np.arange(n_lines) + 0.5)  # rad/s, period 2π/step ≫ the run
        self.amplitude = np.sqrt(4.0 * source.level * step)  # each line carries 2·S0·Δω of variance
        self.pattern = deck_pattern(system, source.x(system))

    def inputs(self, seed, first, count, width, offset):
        phases = np.array([np.random.default_rng([seed, 99, first + j]).uniform(0, 2 * np.pi, self.omega.size)
                           for j in range(count)])
        return SampledDeckForce(self.pattern, self.omega, self.amplitude, phases, width, offset)

    def bytes_per_sample(self):
        return 8 * self.omega.size


class DeckWhiteNoise(RandomSource):
    """Band-limited white-noise lateral force (N) at the deck's midspan, two-sided PSD ``level``."""

    name = "deck_force"

    def __init__(self, level: float = LEVEL, band=BAND, steady_start: bool = False):
        self.level, self._band, self.steady_start = level, band, steady_start

    def x(self, system) -> float:
        return system.bridge.length / 2

    def band(self):
        return self._band

    def pseudo_inputs(self, system, omega):
        return PseudoDeckForce(deck_pattern(system, self.x(system)), omega, np.sqrt(self.level)), np.arange(omega.size)

    def sampler(self, system, time):
        return DeckForceSampler(self, system)


def case(vehicles, outputs, duration, dt=0.01, precision="single"):
    data = {
        "case": {"name": "deck force"},
        "bridge": {"n_modes": 10},
        "train": {"vehicles": vehicles, "speed_kmh": 180.0, "lead_in": 10.0},
        "analysis": {"duration": duration, "dt": dt, "precision": precision},
        "grid": {"n_base": 60, "points_per_halfwidth": 2.0},
        "outputs": {"names": outputs},
        "assessment": {"enabled": False},
    }
    return case_from_dict(data, "deck_force.toml")


def test_pem_and_monte_carlo_of_a_source_defined_here_agree_within_the_chi_square_band():
    train_case = case(["locomotive", "coach"], ["locomotive.lateral_acceleration", "vehicle2.roll_displacement",
                                                "bridge_midpoint.lateral_displacement",
                                                "bridge_midpoint.lateral_acceleration"], 1.5)
    source = DeckWhiteNoise()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pem = run_pem_case(train_case, sources=[source])
        mc = run_mc_case(train_case, 200, seed=3, sources=[source])
    assert pem.sources == mc.sources == ("deck_force",)
    np.testing.assert_array_equal(pem.time, mc.time)
    sd_pem, sd_mc = np.sqrt(pem.variance[0]), np.sqrt(mc.variance[0])
    assert np.all(sd_pem.max(axis=1) > 0)
    # six times per output where the response has grown; Bonferroni over the family
    checks = []
    for o in range(sd_pem.shape[0]):
        live = np.flatnonzero(sd_pem[o] > 0.3 * sd_pem[o].max())
        checks += [(o, int(k)) for k in set(live[np.linspace(0, live.size - 1, 6).astype(int)])]
    o, k = np.array(checks).T
    lower, upper = chi_square_band(sd_mc[o, k], mc.n_samples, 1.0 - 0.05 / len(checks))
    inside = (lower <= sd_pem[o, k]) & (sd_pem[o, k] <= upper)
    assert inside.all(), [(pem.outputs[a], pem.time[b]) for a, b in np.array(checks)[~inside]]
    # the check can fail: twice the level is far outside the band somewhere
    assert not np.all((lower <= np.sqrt(2) * sd_pem[o, k]) & (np.sqrt(2) * sd_pem[o, k] <= upper))


def frequency_domain_variance(system, x_force: float, x_out: float, power: int, level: float, band) -> float:
    """2∫_band |φ_outᵀ·H(ω)·φ_force|²·ω^{2·power}·S0 dω of the bridge alone (time invariant)."""
    phi_in, phi_out = deck_pattern(system, x_force), deck_pattern(system, x_out)
    omega_n = system.bridge.omega
    damping = system.bridge.modal_damping  # 2ζω per mode (mass-normalised modes)

    def density(w):
        h = phi_out @ (phi_in / (omega_n**2 - w**2 + 1j * w * damping))
        return abs(h) ** 2 * w ** (2 * power) * level

    resonances = [w for w in omega_n if band[0] < w < band[1]]
    value, error = quad(density, *band, points=resonances, limit=500, epsabs=0.0, epsrel=1e-10)
    return 2.0 * value


@pytest.mark.parametrize("quantity, power", [("displacement", 0), ("acceleration", 2)])
def test_on_the_bridge_alone_pem_equals_the_frequency_domain_solution(quantity, power):
    bridge_case = case([], [f"bridge_midpoint.lateral_{quantity}"], 0.5, dt=0.0025, precision="double")
    source = DeckWhiteNoise(steady_start=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pem = run_pem_case(bridge_case, sources=[source])
    system = build_model(bridge_case, sources=[source]).system
    variance = pem.variance[0, 0]
    # stationary from the start: the steady state of the scheme itself, on a time-invariant system
    assert np.ptp(variance) <= 1e-9 * variance.max()
    exact = frequency_domain_variance(system, system.bridge.length / 2, system.bridge.length / 2, power,
                                      LEVEL, BAND)
    # PEM's quadrature on its refined grid and Newmark's period error (ωΔt ≤ 0.1) against exact
    assert variance[0] == pytest.approx(exact, rel=0.01)



def test_a_source_not_sampled_prewarped_gets_the_plain_default_step():
    # its pseudo inputs take no carrier, so the prewarped step (three times longer) would leave its
    # columns with the trapezoidal rule's frequency error at ω_max·Δt = 1.5
    from tbsym.solve.config.case import PREWARPED_STEP_PER_RADIAN, STEP_PER_RADIAN
    from tbsym.solve.methods.runner import time_axis

    no_step = case_from_dict({"case": {"name": "deck force"}, "bridge": {"n_modes": 10},
                              "train": {"vehicles": ["locomotive"], "speed_kmh": 180.0, "lead_in": 10.0},
                              "analysis": {"duration": 1.0}, "outputs": {"names": ["bridge_midpoint.lateral_displacement"]},
                              "assessment": {"enabled": False}}, "deck_force.toml")
    omega_max = BAND[1]
    own = time_axis(build_model(no_step, sources=[DeckWhiteNoise()]), omega_max)
    built_in = time_axis(build_model(no_step), omega_max)
    # the default step is shortened to end at the duration (by under 10 % here)
    assert STEP_PER_RADIAN / omega_max * 0.9 < own[1] <= STEP_PER_RADIAN / omega_max
    assert PREWARPED_STEP_PER_RADIAN / omega_max * 0.9 < built_in[1] <= PREWARPED_STEP_PER_RADIAN / omega_max
