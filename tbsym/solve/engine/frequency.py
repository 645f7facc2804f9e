"""Frequency grids and quadrature for spectral integrals, and a grid-convergence helper.

Convention (docs/model.md §7): PSDs are two-sided in ω (rad/s) and even, so a
variance is ``σ² = ∫_{−∞}^{∞} S dω = 2∫_0^∞ S dω``. A :class:`FrequencyGrid`
holds nodes ``ω_k`` (rad/s) in ``[ω_lo, ω_hi]`` and weights ``w_k`` (rad/s) with

    σ² ≈ 2·Σ_k w_k·S(ω_k).

Quadrature
----------
Every grid is the image of a *uniform* grid in an auxiliary coordinate ``s``
under a smooth increasing map ``ω(s)``; the weights are those of a rule on the
unit-spaced nodes in ``s`` times ``dω/ds``. For :func:`uniform_grid` the map is
linear and the rule composite Simpson (a 3/8 panel closes an odd number of
intervals): exact for cubics. For :func:`refined_grid` the node density
``ρ = ds/dω`` is a constant plus, per resonance ω_j with half-power
half-width ``b_j = ζ_jω_j``,

    ρ_j(ω) = p / sqrt((ω − ω_j)² + b_j²),

i.e. node spacing ``b_j/p`` on the peak growing linearly (geometrically
graded nodes) with the distance from it. A resonance peak
``|H|² ∝ 1/((ω − ω_j)² + b_j²)`` is then smooth in ``s`` both on the peak and
in its algebraic tails (a single peak becomes ``sech`` of ``s/p``), and the
rule is the trapezoidal one with Gregory's end corrections
(:func:`gregory_weights`: 3/8, 7/6, 23/24 at each end, 1 inside). The
trapezoidal rule converges geometrically for such integrands, about as
``exp(−π²p)`` in the interior, where Simpson's alternating 2/3, 4/3 weights
carry the error of the trapezoid on every second node (``exp(−π²p/2)``); the
end corrections remove the trapezoid's h² error where the band cuts an
integrand that has not decayed. Measured on the Sect. 6.1 case against a grid
2.6 times as dense (docs/model.md §11): at p = 0.5 every max SD within
0.05 %, where Simpson at p = 0.75, with 43 % more nodes, was 0.6 % off.
(An SDOF |H|² with ζ = 0.002 … 0.05 is integrated to 2e-5 with p = 2 and
n_base = 40, 60–75 nodes over (0, 200) rad/s; a Cauchy-shaped density, which
thins out as 1/(ω − ω_j)², leaves the tails under-resolved and is ~100 times
less accurate.) Densities of refinements that overlap add, so close or
repeated modes merge into one smooth refinement.

Transients need more nodes than stationary responses. After a sudden start
the pseudo response of a mode keeps a free-vibration part for a few decay
times ``1/(ζω)``, and the time-dependent PSD oscillates in ω like
``cos((ω − ω_j)t)`` under the peak's envelope: the spacing must stay below
about ``1/t`` wherever that envelope matters. Measured on an SDOF with ζ =
0.02 under white noise switched on from rest (the Caughey–Stumpf test): the
generic defaults (n_base = 120, p = 3) give σ²(t) within ~2 %, p = 6 within 0.7 %,
p = 10 with n_base = 600 within 0.3 %; a stationary (steady-state) response
is integrated to better than 1e-6 at the defaults (band truncation aside). Smooth modulations (an earthquake envelope)
are much milder than a sudden start. :func:`grid_convergence` checks a case.

Defaults: those of :func:`refined_grid` (:data:`GENERIC_N_BASE`, :data:`GENERIC_POINTS_PER_HALFWIDTH`)
are generic, for a system of a few well separated resonances such as the tests' SDOF. A case
file's ``[grid]`` has its own, coarser defaults (n_base = 30, points_per_halfwidth = 0.5:
``tbsym.solve.model.defaults.CASE["grid"]``, the one home of the case defaults): with the 60 close
modes of the paper's bridge the refinements overlap and add, and the Sect. 6.1 case converges
with them (docs/model.md §11). The runner always passes the case's values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from tbsym.validation import InputError, check_band, check_integer, check_number

__all__ = [
    "FrequencyGrid",
    "uniform_grid",
    "refined_grid",
    "gregory_weights",
    "grid_convergence",
    "GridConvergence",
    "GENERIC_N_BASE",
    "GENERIC_POINTS_PER_HALFWIDTH",
]

#: Generic base node count over the band of :func:`refined_grid` (a case's: its ``grid.n_base``).
GENERIC_N_BASE = 120
#: Generic node density at a resonance, nodes per half-power half-width ζω (a case's: its
#: ``grid.points_per_halfwidth``).
GENERIC_POINTS_PER_HALFWIDTH = 3.0


@dataclass(frozen=True)
class FrequencyGrid:
    """Nodes ``omega`` (rad/s, increasing, ≥ 0) and weights (rad/s): σ² ≈ 2·Σ w_k S(ω_k)."""

    omega: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        omega = np.asarray(self.omega, dtype=float)
        weights = np.asarray(self.weights, dtype=float)
        if omega.ndim != 1 or omega.size < 1 or weights.shape != omega.shape:
            raise InputError(
                f"FrequencyGrid: omega shape {omega.shape}, weights shape {weights.shape}: "
                "expected two 1-D arrays of the same non-zero length"
            )
        if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(weights))):
            raise InputError("FrequencyGrid: omega or weights contain NaN or inf; expected finite rad/s")
        if omega[0] < 0.0 or np.any(np.diff(omega) <= 0.0):
            raise InputError("FrequencyGrid: omega must be strictly increasing and ≥ 0 rad/s")
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "weights", weights)

    @property
    def size(self) -> int:
        """Number of nodes."""
        return self.omega.size

    @property
    def band(self) -> tuple[float, float]:
        """``(ω_lo, ω_hi)`` in rad/s."""
        return float(self.omega[0]), float(self.omega[-1])

    def variance(self, psd, axis: int = -1) -> np.ndarray:
        """``2·Σ_k w_k·S[..., k]`` along ``axis`` (unit²) from two-sided PSD values (unit²·s/rad)."""
        psd = np.moveaxis(np.asarray(psd), axis, -1)
        if psd.shape[-1] != self.size:
            raise InputError(f"FrequencyGrid.variance: PSD has {psd.shape[-1]} values, grid has {self.size}")
        return 2.0 * psd @ self.weights


def _unit_weights(n_nodes: int) -> np.ndarray:
    """Composite Simpson weights for unit spacing; a 3/8 panel closes an odd interval count."""
    n_intervals = n_nodes - 1
    weights = np.zeros(n_nodes)
    if n_intervals == 1:
        weights[:] = 0.5
        return weights
    n_simpson = n_intervals if n_intervals % 2 == 0 else n_intervals - 3
    if n_simpson:
        weights[0 : n_simpson + 1 : 2] += 2.0 / 3.0
        weights[1 : n_simpson : 2] += 4.0 / 3.0
        weights[0] -= 1.0 / 3.0
        weights[n_simpson] -= 1.0 / 3.0
    if n_intervals % 2:
        weights[n_simpson : n_simpson + 4] += np.array([3.0, 9.0, 9.0, 3.0]) / 8.0
    return weights


def uniform_grid(band, n: int) -> FrequencyGrid:
    """``n`` equally spaced nodes over ``band = (ω_lo, ω_hi)`` (rad/s), composite Simpson weights."""
    lo, hi = check_band(band, "band", "uniform_grid")
    n = check_integer("n", n, 2, "uniform_grid", accept_float=True)
    omega = np.linspace(lo, hi, n)
    return FrequencyGrid(omega, _unit_weights(n) * (hi - lo) / (n - 1))


#: Gregory's end weights of the trapezoidal rule on unit spacing (with the rule's symmetry: exact for cubics).
_GREGORY_END = (3.0 / 8.0, 7.0 / 6.0, 23.0 / 24.0)


def gregory_weights(n_nodes: int) -> np.ndarray:
    """Trapezoidal weights for unit spacing with Gregory's end corrections (3/8, 7/6, 23/24 at
    each end, 1 inside); composite Simpson below 6 nodes, where the ends would overlap."""
    if n_nodes < 2 * len(_GREGORY_END):
        return _unit_weights(n_nodes)
    weights = np.ones(n_nodes)
    weights[: len(_GREGORY_END)] = _GREGORY_END
    weights[-len(_GREGORY_END):] = _GREGORY_END[::-1]
    return weights


def refined_grid(
    band,
    natural_frequencies: Sequence[float],
    damping_ratios: Sequence[float] | float,
    n_base: int = GENERIC_N_BASE,
    points_per_halfwidth: float = GENERIC_POINTS_PER_HALFWIDTH,
) -> FrequencyGrid:
    """A grid over ``band`` (rad/s) refined around lightly damped resonances.

    natural_frequencies: ω_j (rad/s) of the modes to resolve (those outside
        the band still add nodes near its edge). damping_ratios: ζ_j (> 0),
        one per mode or one for all.
    n_base: nodes spread uniformly over the band, in addition to the peaks.
    points_per_halfwidth: node density at each resonance, in nodes per
        half-power half-width ζ_jω_j (the half-power bandwidth is 2ζ_jω_j).
        Away from the peak the spacing grows as ``distance/points_per_halfwidth``,
        so each resonance adds about ``2·p·asinh(band/(2ζω))`` nodes.

    Node density ``ρ(ω) = n_base/(ω_hi − ω_lo) + Σ_j p/sqrt((ω − ω_j)² + (ζ_jω_j)²)``;
    nodes at equal steps of its integral, end-corrected trapezoidal weights in that coordinate
    (:func:`gregory_weights`, module docstring).
    """
    lo, hi = check_band(band, "band", "refined_grid")
    centres = np.atleast_1d(np.asarray(natural_frequencies, dtype=float))
    if centres.ndim != 1:
        raise InputError(f"refined_grid: natural_frequencies shape {centres.shape}: expected a 1-D list (rad/s)")
    ratios = np.broadcast_to(np.asarray(damping_ratios, dtype=float), centres.shape) if centres.size else centres
    if centres.size and ratios.shape != centres.shape:
        raise InputError("refined_grid: damping_ratios must be one value or one per natural frequency")
    if not (np.all(np.isfinite(centres)) and np.all(centres > 0.0)):
        raise InputError(f"refined_grid: natural_frequencies = {centres.tolist()}: expected finite values > 0 rad/s")
    if not (np.all(np.isfinite(ratios)) and np.all(ratios > 0.0)):
        raise InputError(f"refined_grid: damping_ratios = {np.asarray(ratios).tolist()}: expected finite values > 0")
    n_base = check_integer("n_base", n_base, 2, "refined_grid", accept_float=True)
    points = check_number("points_per_halfwidth", points_per_halfwidth, "refined_grid", minimum=0.0,
                          include_minimum=False)

    base_rate = n_base / (hi - lo)
    halfwidths = ratios * centres

    def density(w):
        x = (np.asarray(w)[..., None] - centres) / halfwidths
        return base_rate + np.sum(points / halfwidths / np.sqrt(1.0 + x * x), axis=-1)

    def cumulative(w):
        w = np.asarray(w)
        peaks = np.arcsinh((w[..., None] - centres) / halfwidths) - np.arcsinh((lo - centres) / halfwidths)
        return base_rate * (w - lo) + points * np.sum(peaks, axis=-1)

    total = float(cumulative(hi))
    n_intervals = max(2, int(np.ceil(total)))
    targets = np.linspace(0.0, total, n_intervals + 1)
    # Vectorised bisection of the increasing cumulative count: exact to rounding.
    left = np.full(targets.shape, lo)
    right = np.full(targets.shape, hi)
    for _ in range(64):
        middle = 0.5 * (left + right)
        below = cumulative(middle) < targets
        left = np.where(below, middle, left)
        right = np.where(below, right, middle)
    omega = 0.5 * (left + right)
    omega[0], omega[-1] = lo, hi
    step = total / n_intervals
    weights = gregory_weights(omega.size) * step / density(omega)
    return FrequencyGrid(omega, weights)


@dataclass(frozen=True)
class GridConvergence:
    """Standard deviations per refinement level and the change between levels.

    relative_change[i]: ``max |sd_i − sd_{i−1}| / max |sd_i|`` (NaN for i = 0);
    for SD histories the maximum runs over the last (time) axis per output and
    then over outputs, so tiny SDs do not dominate.
    """

    levels: tuple
    n_nodes: tuple
    sd: tuple
    relative_change: np.ndarray

    def converged(self, tolerance: float = 0.01) -> bool:
        """True when the last refinement changed the SD by at most ``tolerance`` (relative)."""
        return bool(self.relative_change[-1] <= tolerance)


def grid_convergence(
    evaluate_sd: Callable[[FrequencyGrid], np.ndarray],
    grid_factory: Callable[[object], FrequencyGrid],
    levels: Sequence,
) -> GridConvergence:
    """Evaluate ``evaluate_sd(grid_factory(level))`` for each level, coarse to fine.

    ``evaluate_sd`` returns a standard deviation (any unit), or an array of
    them (e.g. SD(t) per output, time last).
    """
    levels = tuple(levels)
    if len(levels) < 2:
        raise InputError(f"grid_convergence: levels = {levels!r}: expected at least two refinement levels")
    sds, sizes = [], []
    for level in levels:
        grid = grid_factory(level)
        sizes.append(grid.size)
        sds.append(np.asarray(evaluate_sd(grid), dtype=float))
    changes = [np.nan]
    for previous, current in zip(sds[:-1], sds[1:]):
        if previous.shape != current.shape:
            raise InputError("grid_convergence: evaluate_sd returned arrays of different shapes")
        if current.ndim == 0:
            scale = abs(float(current))
            changes.append(abs(float(current - previous)) / scale if scale > 0 else 0.0)
            continue
        difference = np.max(np.abs(current - previous), axis=-1)
        scale = np.max(np.abs(current), axis=-1)
        ratio = np.where(scale > 0, difference / np.where(scale > 0, scale, 1.0), 0.0)
        changes.append(float(np.max(ratio)))
    return GridConvergence(levels, tuple(sizes), tuple(sds), np.array(changes))
