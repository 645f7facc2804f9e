"""An independent estimate of the wave-passage table: the bridge alone under stationary input.

The Sect. 6.2 table compares max_t SD of a deck acceleration at an apparent wave velocity ve
with its value at ve = ∞ (uniform input). The toolkit's number comes from the full
time-dependent PEM (train on the bridge, modulated earthquake, Newmark steps). This module
estimates the same relative change with none of that machinery, from the bridge's FE model
alone, so a table entry that misses the paper can be traced to the bridge's modes and the
wave-passage phases rather than to the train, the modulation or the integrator:

- absolute deck motion = quasi-static field + modal part (Eq. 14). Per unit acceleration
  ``a_k`` (m/s²) of foundation k in the output's direction, at circular frequency ω (rad/s),
  the absolute deck acceleration is ::

      T_k(ω) = ψ_k(x) + Σ_m φ_m(x) · (−ω²) H_m(ω) · L_mk,   H_m = 1 / (ω_m² − ω² + i c_m ω)

  with ψ the quasi-static influence (``BridgeModel.deck_support_values``, m/m), φ the mass-
  normalised modes at x (``deck_modal_values``, m/√kg), L the modal load per unit support
  acceleration (``earthquake_modal_load``, √kg), ω_m (rad/s) and c_m = α + β ω_m² (1/s) the
  modal frequencies and Rayleigh damping — the same ingredients the PEM engine is built on, but
  combined in closed form instead of stepped in time;
- wave passage: foundation k at x_k (m) sees the ground acceleration delayed by x_k / ve, a
  phase ``exp(−iω x_k / ve)``; ve < 0 is a wave travelling towards −x;
- stationary Clough–Penzien input of the output's direction (two-sided PSD S, m²/s³), so
  ``σ² = 2 ∫_band S(ω) |Σ_k T_k(ω) e^{−iω x_k/ve}|² dω`` (m²/s⁴), by the trapezoidal rule on a
  uniform grid fine enough to resolve the lightly damped modal peaks.

Only the input of the output's own direction enters: the deck and piers lie in the x–z plane
with principal axes along y and z, so the lateral (uy, θx, θz) and vertical (ux, uz, θy)
motions decouple and a lateral deck response has exactly zero transfer from vertical
foundation motion (and vice versa). The lateral–vertical coherence of Eq. (9) therefore does
not change a one-direction deck response of the bridge alone, and neither does the off-bridge
ground of the train (docs/model.md §3).

What the estimate leaves out — the train's mass and contact forces on the deck (a few per cent
of the deck's mass), the modulation ge(t) (the full model's SD never quite reaches the
stationary value with ~1 % modal damping) and the max over time — moves the relative change by
a few percentage points, not by a factor: it is a cross-check, not a replacement.

:func:`reading_sensitivity` re-evaluates the estimate over the readings of docs/model.md it depends on
(the Rayleigh β around its reading, the Clough–Penzien filter ωf/ωg over 0.1…0.2, and the
printed β taken literally); :func:`damping_reaching` finds the β at which the estimate would
reach a target value. :func:`case_wave_passage_check` does all of it for a :class:`Case`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.bridge import DECK_COMPONENTS, BridgeModel
from tbsym.solve.excitation.spectra import CloughPenzien
from tbsym.validation import check_band

if TYPE_CHECKING:
    from tbsym.solve.config.case import Case

#: Grid points over the band: Δω ≈ 0.01 rad/s on [1, 80] rad/s, about ten points per
#: half-power half-width c_m/2 ≈ 0.1 rad/s of the least damped lateral mode at β × 0.5.
DEFAULT_POINTS = 8001
#: Foundation DOF column of ``BridgeModel.foundation_support_index`` per direction.
FOUNDATION_COLUMN = {"lateral": 0, "vertical": 1}
#: ω power in |transfer|² turning the acceleration transfer into velocity or displacement.
QUANTITY_POWER = {"acceleration": 0, "velocity": -2, "displacement": -4}
#: docs/model.md §4: the Rayleigh β printed in the paper (s), read as 0.1583e-2 by default.
PRINTED_BETA = 0.1583
#: docs/model.md §5: the range of the Clough–Penzien filter ratio ωf/ωg the paper allows.
FILTER_RATIOS = (0.1, 0.2)
#: Factors on the Rayleigh β (about the reading in effect) spanned by the sensitivity.
DAMPING_SCALES = (0.5, 1.0, 2.0)


def _check_direction(direction: str) -> str:
    if direction not in FOUNDATION_COLUMN:
        raise InputError(f"direction = {direction!r}: expected one of {', '.join(FOUNDATION_COLUMN)}")
    return direction


def _check_velocity(velocity) -> float:
    try:
        value = float(velocity)
    except (TypeError, ValueError):
        raise InputError(f"velocity = {velocity!r}: expected a non-zero number of m/s (inf: uniform input)") from None
    if math.isnan(value) or value == 0.0 or isinstance(velocity, bool):
        raise InputError(f"velocity = {velocity!r}: expected a non-zero number of m/s (inf: uniform input)")
    return value


def frequency_grid(band=(1.0, 80.0), n: int = DEFAULT_POINTS) -> np.ndarray:
    """``n`` equally spaced circular frequencies (rad/s) over ``band`` (rad/s), ends included."""
    low, high = check_band(band, "band")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
        raise InputError(f"n = {n!r}: expected an integer >= 3 (grid points over the band)")
    return np.linspace(low, high, int(n))


def rayleigh_modal_damping(bridge: BridgeModel, beta: float | None = None, alpha: float | None = None) -> np.ndarray:
    """Modal damping c_m = α + β ω_m² (1/s) of the bridge's mass-normalised modes, for α (1/s)
    and β (s) defaulting to the bridge's own; equals ``bridge.modal_damping`` for the defaults
    because Φᵀ·M·Φ = I and Φᵀ·K·Φ = diag(ω_m²)."""
    a = bridge.spec.rayleigh_alpha if alpha is None else float(alpha)
    b = bridge.spec.rayleigh_beta if beta is None else float(beta)
    if not (math.isfinite(a) and math.isfinite(b) and a >= 0.0 and b >= 0.0):
        raise InputError(f"rayleigh alpha = {a!r}, beta = {b!r}: expected finite numbers >= 0")
    return a + b * bridge.omega**2


def modal_transfer(quasi_static, modal_values, modal_load, natural_frequencies, modal_damping, omega) -> np.ndarray:
    """Absolute response acceleration per unit foundation acceleration, ``(nω, N)`` complex (–).

    ``quasi_static`` ψ_k (N,) m/m; ``modal_values`` φ_m (n,) at the response point per unit
    modal coordinate; ``modal_load`` L_mk (n, N) modal force per unit foundation acceleration;
    ``natural_frequencies`` ω_m (n,) rad/s; ``modal_damping`` c_m (n,) 1/s; ``omega`` (nω,)
    rad/s. ``T_k = ψ_k + Σ_m φ_m (−ω²) L_mk / (ω_m² − ω² + i c_m ω)``; with no modes (n = 0)
    it is the quasi-static field alone.
    """
    w = np.asarray(omega, dtype=float)[:, None]
    psi = np.asarray(quasi_static, dtype=float)
    phi = np.asarray(modal_values, dtype=float)
    load = np.asarray(modal_load, dtype=float).reshape(phi.size, psi.size)
    wm = np.asarray(natural_frequencies, dtype=float)[None, :]
    cm = np.asarray(modal_damping, dtype=float)[None, :]
    dynamic = -(w**2) / (wm**2 - w**2 + 1j * cm * w)  # (nω, n)
    return psi[None, :] + dynamic @ (phi[:, None] * load)


def deck_acceleration_transfer(bridge: BridgeModel, x: float, direction: str, omega,
                               modal_damping=None) -> np.ndarray:
    """T_k(ω) of the deck's absolute ``direction`` acceleration at ``x`` (m) per unit acceleration
    of foundation k in the same direction, ``(nω, N)`` complex (–), foundations in
    ``bridge.foundation_x`` order; ``omega`` rad/s; ``modal_damping`` c_m (1/s, default the
    bridge's Rayleigh damping)."""
    column = FOUNDATION_COLUMN[_check_direction(direction)]
    component = DECK_COMPONENTS.index(direction)
    support = bridge.foundation_support_index[:, column]
    psi = bridge.deck_support_values([x])[0, component][support]
    phi = bridge.deck_modal_values([x])[0, component]
    damping = bridge.modal_damping if modal_damping is None else np.asarray(modal_damping, dtype=float)
    return modal_transfer(psi, phi, bridge.earthquake_modal_load[:, support], bridge.omega, damping, omega)


def stationary_sd(transfer, foundation_x, psd, omega, velocity, quantity: str = "acceleration") -> float:
    """Stationary SD of the response (m/s², m/s or m by ``quantity``) under one wave.

    ``transfer`` (nω, N) acceleration transfer per unit foundation acceleration; ``foundation_x``
    (N,) m; ``psd`` (nω,) two-sided ground-acceleration PSD (m²/s³) on the uniform grid
    ``omega`` (nω,) rad/s; ``velocity`` apparent velocity ve (m/s, ±inf uniform, < 0 travelling
    towards −x). ``σ² = 2 ∫ S |Σ_k T_k e^{−iωx_k/ve}|² ω^p dω`` (trapezoidal rule).
    """
    if quantity not in QUANTITY_POWER:
        raise InputError(f"quantity = {quantity!r}: expected one of {', '.join(QUANTITY_POWER)}")
    ve = _check_velocity(velocity)
    w = np.asarray(omega, dtype=float)
    transfer = np.asarray(transfer)
    if math.isinf(ve):
        combined = transfer.sum(axis=1)
    else:
        lags = np.asarray(foundation_x, dtype=float) / ve  # s
        combined = np.einsum("wk,wk->w", transfer, np.exp(-1j * w[:, None] * lags[None, :]))
    integrand = np.asarray(psd, dtype=float) * np.abs(combined) ** 2 * w ** float(QUANTITY_POWER[quantity])
    return math.sqrt(2.0 * float(np.trapezoid(integrand, w)))


def stationary_wave_passage_change(bridge: BridgeModel, spectrum: CloughPenzien, x: float, direction: str,
                                   velocities, band=(1.0, 80.0), n: int = DEFAULT_POINTS, modal_damping=None,
                                   quantity: str = "acceleration") -> dict[float, float]:
    """σ(ve) / σ(∞) − 1 (a fraction) of the deck's stationary ``direction`` response at ``x`` (m)
    for each apparent velocity in ``velocities`` (m/s; inf gives exactly 0; negative: a wave
    towards −x), the bridge alone under ``spectrum`` (the ground acceleration of that direction,
    two-sided, m²/s³) band-limited to ``band`` (rad/s) on ``n`` grid points; ``modal_damping``
    c_m (1/s) overrides the bridge's Rayleigh damping; ``quantity``: the absolute deck
    acceleration, velocity or displacement."""
    omega = frequency_grid(band, n)
    transfer = deck_acceleration_transfer(bridge, x, direction, omega, modal_damping)
    psd = spectrum.psd(omega)
    reference = stationary_sd(transfer, bridge.foundation_x, psd, omega, math.inf, quantity)
    out = {}
    for velocity in velocities:
        ve = _check_velocity(velocity)
        sd = reference if math.isinf(ve) else stationary_sd(transfer, bridge.foundation_x, psd, omega, ve, quantity)
        out[ve] = sd / reference - 1.0
    return out


def with_filter_ratio(spectrum: CloughPenzien, ratio: float) -> CloughPenzien:
    """``spectrum`` with its high-pass filter at ωf = ratio·ωg (rad/s), ζf kept."""
    return replace(spectrum, omega_f=float(ratio) * spectrum.omega_g)


@dataclass(frozen=True)
class ReadingSensitivity:
    """The estimate under the readings of docs/model.md it depends on.

    ``base``: velocity (m/s) → change (fraction) with the readings in effect; ``variants``:
    label → {velocity → change} for every combination of β × DAMPING_SCALES and ωf/ωg in
    FILTER_RATIOS; ``literal``: {velocity → change} with the printed β = 0.1583 s taken
    literally (docs/model.md §4's rejected reading); ``low``, ``high``: velocity → the smallest and
    largest change over ``variants`` (the literal reading not included).
    """

    base: dict[float, float]
    variants: dict[str, dict[float, float]]
    literal: dict[float, float]
    low: dict[float, float]
    high: dict[float, float]

    def closest(self, velocity: float, target: float) -> tuple[str, float]:
        """The variant label and change (fraction) nearest ``target`` at ``velocity`` (m/s)."""
        label = min(self.variants, key=lambda name: abs(self.variants[name][velocity] - target))
        return label, self.variants[label][velocity]


def reading_sensitivity(bridge: BridgeModel, spectrum: CloughPenzien, x: float, direction: str, velocities,
                        band=(1.0, 80.0), n: int = DEFAULT_POINTS, damping_scales=DAMPING_SCALES,
                        filter_ratios=FILTER_RATIOS, quantity: str = "acceleration") -> ReadingSensitivity:
    """:func:`stationary_wave_passage_change` over the readings: the bridge's Rayleigh β (s)
    scaled by each of ``damping_scales`` (α kept) and the filter ωf/ωg set to each of
    ``filter_ratios``, every combination; plus the literal printed β. Arguments as there."""
    velocities = [_check_velocity(v) for v in velocities]
    beta = bridge.spec.rayleigh_beta

    def change(spec, damping):
        return stationary_wave_passage_change(bridge, spec, x, direction, velocities, band, n, damping, quantity)

    base = change(spectrum, None)
    variants = {}
    for scale in damping_scales:
        damping = rayleigh_modal_damping(bridge, beta * float(scale))
        for ratio in filter_ratios:
            label = f"β ×{float(scale):g}, ωf/ωg {float(ratio):g}"
            variants[label] = change(with_filter_ratio(spectrum, ratio), damping)
    literal = change(spectrum, rayleigh_modal_damping(bridge, PRINTED_BETA))
    low = {v: min(values[v] for values in variants.values()) for v in velocities}
    high = {v: max(values[v] for values in variants.values()) for v in velocities}
    return ReadingSensitivity(base, variants, literal, low, high)


def damping_reaching(bridge: BridgeModel, spectrum: CloughPenzien, x: float, direction: str, velocity: float,
                     target: float, band=(1.0, 80.0), n: int = DEFAULT_POINTS,
                     max_scale: float = 100.0, quantity: str = "acceleration") -> float | None:
    """The smallest Rayleigh β (s) ≥ the bridge's at which the estimate's change at ``velocity``
    (m/s) equals ``target`` (a fraction), α kept; None if none up to ``max_scale`` times the
    bridge's β (the change is not monotonic in β, so the first crossing on a log grid is refined)."""
    from scipy.optimize import brentq

    ve = _check_velocity(velocity)
    beta = bridge.spec.rayleigh_beta
    if beta <= 0.0:
        return None

    def gap(scale):
        damping = rayleigh_modal_damping(bridge, beta * scale)
        change = stationary_wave_passage_change(bridge, spectrum, x, direction, [ve], band, n, damping, quantity)
        return change[ve] - target

    scales = np.geomspace(1.0, max_scale, 25)
    gaps = [gap(s) for s in scales]
    for a, b, ga, gb in zip(scales[:-1], scales[1:], gaps[:-1], gaps[1:]):
        if ga == 0.0:
            return beta * float(a)
        if ga * gb < 0.0:
            return beta * brentq(gap, a, b, xtol=1e-6, rtol=1e-8)
    return None


def first_mode_damping_ratio(bridge: BridgeModel, direction: str, beta: float) -> float:
    """Damping ratio (–) of the first mode labelled ``direction`` under Rayleigh β (s), α kept."""
    labels = np.asarray(bridge.mode_labels)
    index = np.flatnonzero(labels == _check_direction(direction))
    if index.size == 0:
        return math.nan
    w = bridge.omega[index[0]]
    return float((bridge.spec.rayleigh_alpha + beta * w**2) / (2.0 * w))


def case_wave_passage_check(case: "Case", x: float, direction: str, velocities, n: int = DEFAULT_POINTS,
                            bridge: BridgeModel | None = None, quantity: str = "acceleration",
                            ) -> tuple[BridgeModel, CloughPenzien, ReadingSensitivity]:
    """:func:`reading_sensitivity` for ``case``: its bridge (built unless ``bridge`` is given),
    the Clough–Penzien spectrum of ``direction`` of its earthquake and its band (rad/s); ``x`` (m)
    on the deck, ``velocities`` m/s. Pure wave passage, as in the paper: incoherence or site
    effects of ``case.spatial_earthquake`` are not modelled here. Returns the bridge, the
    spectrum and the sensitivity (for :func:`damping_reaching`)."""
    from tbsym.solve.model.bridge import build_bridge

    _check_direction(direction)
    bridge = build_bridge(case.bridge) if bridge is None else bridge
    spectrum = getattr(case.earthquake, direction)
    band = case.earthquake.band
    sensitivity = reading_sensitivity(bridge, spectrum, x, direction, velocities, band, n, quantity=quantity)
    return bridge, spectrum, sensitivity
