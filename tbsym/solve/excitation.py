"""The two random inputs of the paper, as PSD matrices (for PEM) and as seeded samples (for Monte Carlo).

Earthquake (Sect. 2.3, Eqs. 7–9, 19, 43–44; docs/model.md §5): :class:`GroundMotion`, uniformly
modulated (:class:`Modulation`, Eq. 8) lateral and vertical Clough–Penzien accelerations
with the lateral–vertical cross-PSD of Eq. (9) and wave passage (foundation k lags by
``t_k = x_k / ve``; ``ve = inf`` is uniform input).

Track irregularities (Sect. 2.4, Eq. 10; docs/model.md §6): :class:`TrackIrregularity`, three
mutually uncorrelated profiles along the track, component order
(alignment ry [m], cross level rθ [rad], vertical profile rz [m]).

PSD convention: two-sided in ω (rad/s) or Ω (rad/m), see :mod:`tbsym.solve.spectra`.

Samples — spectral representation
---------------------------------
The band is cut into ``n`` equal cells; each cell becomes one harmonic line at its midpoint
ω_n carrying the PSD **integrated over the cell** (Gauss–Legendre), so the variance of
the sampled process equals the band variance of the PSD exactly, whatever ``n``. A line of
two-sided weight W contributes ``sqrt(2W)·(A cos ωt + B sin ωt)`` with A, B independent
standard normals, so every sample value is exactly Gaussian and

    E[x(t) x(s)] = Σ_n 2 W_n cos(ω_n (t − s)).

Correlated components (the earthquake's lateral and vertical) share each line through the
eigen-factor of the cell-integrated 2×2 PSD matrix (the same factorisation as Eq. 20).
The correlation of the samples is almost periodic with period ``2π/Δω`` (Δω the cell
width): keep records (plus the largest lag) shorter than that; the earthquake sampler warns
when they are not. Midpoint lines resolve a resonance of half-power half-width γ = ζω to a
relative error of about ``2·exp(−2πγ/Δω)`` in a stationary response variance.

Each sample is one fixed function (of time, or of position along the track) that every
foundation or wheelset reads at its own lagged argument, so the lag relations hold exactly.
It is evaluated by :class:`HarmonicSeries`: FFT tables on a fine grid and quintic Hermite
interpolation, within a stated relative error bound (default 1e-6) of the direct sum.

Reproducibility: sample ``i`` is drawn from
``Generator(PCG64(SeedSequence([seed, stream, i])))`` with stream 1 for earthquakes and 2
for irregularities, so sample i depends only on (seed, i, n_frequencies, the model), not on
how many samples are drawn together or where a batch starts, and the two sources are
independent even under the same seed.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.spectra import (
    DEFAULT_TRACK_BAND,
    TRACK_COMPONENTS,
    TRACK_SPECTRA,
    CloughPenzien,
    Problems,
    cell_integrals,
    check_band,
    check_keys,
    check_number,
    key_path,
    track_spectrum,
    two_sided_band_integral,
)
from tbsym.solve.defaults import CASE as _CASE
from tbsym.solve.defaults import EARTHQUAKE as _EARTHQUAKE
from tbsym.solve.defaults import EQ9_COHERENCE

EARTHQUAKE_STREAM = 1
IRREGULARITY_STREAM = 2

#: Harmonic lines of earthquake samples: Δω = 79/1024 ≈ 0.077 rad/s over [1, 80] rad/s,
#: period 2π/Δω ≈ 81 s.
DEFAULT_EARTHQUAKE_LINES = 1024
#: Harmonic lines of irregularity samples: ΔΩ ≈ 1.17e-3 rad/m over the paper's band,
#: period 2π/ΔΩ ≈ 5.4 km of track.
DEFAULT_IRREGULARITY_LINES = 2048

QUANTITIES = ("acceleration", "velocity", "displacement")
GROUND_COMPONENTS = ("lateral", "vertical")

_BYTES_PER_BLOCK = 16 * 2**20  # working-array budget: small enough for malloc to reuse (no page faults)


def _prefix(where: str) -> str:
    return f"{where}: " if where else ""


def _check_integer(name: str, value, minimum: int, where: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{_prefix(where)}{name} = {value!r}: expected an integer >= {minimum}")
    return int(value)


def sample_generator(seed: int, index: int, stream: int) -> np.random.Generator:
    """The random generator of sample ``index`` of source ``stream`` under ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, stream, index])))


def _standard_normals(seed: int, first: int, count: int, stream: int, shape: tuple) -> np.ndarray:
    """``(count, *shape)`` standard normals; row i is a function of (seed, stream, first + i) only."""
    out = np.empty((count,) + shape)
    for i in range(count):
        out[i] = sample_generator(seed, first + i, stream).standard_normal(shape)
    return out


def _check_sampling(n_samples, seed, first_sample, n_frequencies):
    return (
        _check_integer("n_samples", n_samples, 1),
        _check_integer("seed", seed, 0),
        _check_integer("first_sample", first_sample, 0),
        _check_integer("n_frequencies", n_frequencies, 2),
    )


def _lines(band, n: int):
    """Cell edges and midpoints of ``n`` equal cells over ``band``."""
    edges = np.linspace(band[0], band[1], n + 1)
    return edges, 0.5 * (edges[1:] + edges[:-1])


# ---------------------------------------------------------------------------------------
# Band-limited harmonic series on a fine grid (shared by both sample generators)
# ---------------------------------------------------------------------------------------

# Quintic Hermite interpolation on [x_j, x_j + h] from f, f', f'' at both ends;
# error ≤ h⁶/46080 · max|f⁽⁶⁾| (two-point Taylor remainder).
_HERMITE_ERROR_CONSTANT = 46080.0


def _quintic_hermite_weights(u):
    u2 = u * u
    u3 = u2 * u
    u4 = u3 * u
    u5 = u4 * u
    return (
        1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,  # f(x_j)
        u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,  # h·f'(x_j)
        0.5 * (u2 - 3.0 * u3 + 3.0 * u4 - u5),  # h²·f''(x_j)
        10.0 * u3 - 15.0 * u4 + 6.0 * u5,  # f(x_j+1)
        -4.0 * u3 + 7.0 * u4 - 3.0 * u5,  # h·f'(x_j+1)
        0.5 * (u3 - 2.0 * u4 + u5),  # h²·f''(x_j+1)
    )


class HarmonicSeries:
    """Rows of real band-limited series ``f_r(x) = Σ_n A_rn cos ω_n x + B_rn sin ω_n x``.

    ``frequencies``: equally spaced lines ω_n = ω_0 + n·Δω (rad per unit of x, > 0);
    ``cos_amplitude``, ``sin_amplitude``: ``(rows, n)``. "Order" k is the harmonic-wise
    k-th derivative ``Re Σ_n (iω_n)^k (A_rn − iB_rn) e^{iω_n x}``; negative k divides by
    (iω_n)^|k| (velocity −1 and displacement −2 from an acceleration).

    :meth:`interpolate` evaluates from tables at the nodes x_j = j·h of one global grid,
    built by FFT over the range asked (and kept), by quintic Hermite interpolation — a
    sparse matrix of 6 weights per point. Node values do not depend on the range
    tabulated, so the interpolant is one fixed function per row. Error bound (Bernstein's
    inequality for a series band-limited to ω_max): ``|error| ≤ error_bound · sup_x |f^(k)|``
    with ``error_bound = (ω_max·h)⁶/46080 ≤ tolerance``. :meth:`exact` sums the lines
    directly. The series repeats with period ``2π/Δω`` up to a phase.
    """

    _ROW_BLOCK = 96  # rows per table block: keeps the table rows a point reads in cache (tuned)
    _POINT_BLOCK = 1024

    def __init__(self, frequencies, cos_amplitude, sin_amplitude, tolerance: float = 1e-6):
        from scipy.fft import next_fast_len

        self.frequencies = np.asarray(frequencies, dtype=float)
        self.cos_amplitude = np.asarray(cos_amplitude, dtype=float)
        self.sin_amplitude = np.asarray(sin_amplitude, dtype=float)
        nf = self.frequencies.size
        if nf < 2 or self.frequencies[0] <= 0.0:
            raise InputError("HarmonicSeries: expected at least 2 equally spaced positive frequencies")
        self.line_spacing = (self.frequencies[-1] - self.frequencies[0]) / (nf - 1)
        self.period = 2.0 * math.pi / self.line_spacing
        omega_max = float(self.frequencies[-1] + 0.5 * self.line_spacing)
        wanted_step = (_HERMITE_ERROR_CONSTANT * tolerance) ** (1.0 / 6.0) / omega_max
        self._fft_length = next_fast_len(max(nf + 1, math.ceil(self.period / wanted_step)))
        self.grid_step = self.period / self._fft_length
        self.error_bound = (omega_max * self.grid_step) ** 6 / _HERMITE_ERROR_CONSTANT
        self._orders = (0, -1)  # tabulated orders lowest … highest (empty)
        self._first_node = 0
        self._n_nodes = 0
        self._blocks: list[np.ndarray] = []  # per row block: (n_orders, n_nodes, block rows)

    @property
    def rows(self) -> int:
        return self.cos_amplitude.shape[0]

    def exact(self, x, order: int = 0) -> np.ndarray:
        """Order-k series at ``x`` by direct summation, ``(rows, *x.shape)``."""
        x = np.asarray(x, dtype=float)
        phase = self.frequencies[:, None] * x.ravel()[None, :] + 0.5 * math.pi * order
        scale = self.frequencies ** float(order)
        values = (self.cos_amplitude * scale) @ np.cos(phase) + (self.sin_amplitude * scale) @ np.sin(phase)
        return values.reshape((self.rows,) + x.shape)

    def prepare(self, x_min: float, x_max: float, orders) -> None:
        """Tabulate what :meth:`interpolate` needs for these orders and x in [x_min, x_max]."""
        orders = list(orders)
        low, high = min(orders), max(orders) + 2
        if not (math.isfinite(x_min) and math.isfinite(x_max)):
            raise InputError("positions must be finite")
        h = self.grid_step
        first = math.floor(x_min / h) - 1
        last = math.floor(x_max / h) + 2
        have = self._n_nodes > 0
        covered = have and first >= self._first_node and last < self._first_node + self._n_nodes
        if covered and self._orders[0] <= low and high <= self._orders[1]:
            return
        if have:
            low, high = min(low, self._orders[0]), max(high, self._orders[1])
            first = min(first, self._first_node)
            last = max(last, self._first_node + self._n_nodes - 1)
            if not covered:  # grow geometrically so that marching along the track rebuilds rarely
                margin = max(64, (last - first) // 4)
                first, last = first - margin, last + margin
        self._orders = (low, high)
        self._first_node, self._n_nodes = first, last - first + 1
        self._build()

    def interpolate(self, x, orders=(0,), out=None) -> list[np.ndarray]:
        """Interpolated order-k series at the flattened ``x``: one ``(rows, x.size)`` array per order.

        ``out``: optional list of such arrays (C-contiguous) to write into.
        """
        from scipy.sparse import csr_array

        orders = list(orders)
        flat = np.asarray(x, dtype=float).ravel()
        if flat.size == 0:
            return [np.zeros((self.rows, 0)) for _ in orders]
        self.prepare(flat.min(), flat.max(), orders)
        h, m = self.grid_step, self._n_nodes
        if out is None:
            out = [np.empty((self.rows, flat.size)) for _ in orders]
        # points in chunks so that each (points × block rows) product is transposed in cache
        for p0 in range(0, flat.size, self._POINT_BLOCK):
            s = flat[p0 : p0 + self._POINT_BLOCK] / h
            node = np.floor(s)
            w = _quintic_hermite_weights(s - node)
            left = node.astype(np.int64) - self._first_node
            # columns in the stacked table [f; h·f'; h²·f''], two bracketing nodes each
            columns = np.stack([left, left + 1, m + left, m + left + 1, 2 * m + left, 2 * m + left + 1], axis=1)
            data = np.stack([w[0], w[3], h * w[1], h * w[4], h * h * w[2], h * h * w[5]], axis=1)
            weights = csr_array((data.ravel(), columns.ravel(), np.arange(0, 6 * s.size + 1, 6)), shape=(s.size, 3 * m))
            p1 = p0 + s.size
            for b, stack in enumerate(self._blocks):
                r0 = b * self._ROW_BLOCK
                r1 = r0 + stack.shape[2]
                for values, k in zip(out, orders):
                    j = k - self._orders[0]
                    values[r0:r1, p0:p1] = (weights @ stack[j : j + 3].reshape(3 * m, r1 - r0)).T
        return out

    def _build(self) -> None:
        """Order-k values at the nodes x_j = j·h, j = first … first + n_nodes − 1, every tabulated k.

        With ω_n = ω_0 + n·Δω and Δω·h = 2π/K, ``Σ_n c_n e^{iω_n x_j} = e^{iω_0 x_j}·G[j mod K]``
        where G is the length-K inverse DFT (times K) of c_n = (A_n − iB_n)(iω_n)^k.
        """
        from scipy.fft import ifft

        length = self._fft_length
        nodes = self._first_node + np.arange(self._n_nodes)
        columns = np.mod(nodes, length)
        contiguous = columns[-1] - columns[0] == self._n_nodes - 1
        carrier = np.exp(1j * self.frequencies[0] * (nodes * self.grid_step))
        orders = range(self._orders[0], self._orders[1] + 1)
        factors = [(1j * self.frequencies) ** k for k in orders]
        fft_rows = max(1, min(self._ROW_BLOCK, _BYTES_PER_BLOCK // (16 * length)))
        self._blocks = []
        for r0 in range(0, self.rows, self._ROW_BLOCK):
            r1 = min(r0 + self._ROW_BLOCK, self.rows)
            stack = np.empty((len(factors), self._n_nodes, r1 - r0))
            for f0 in range(r0, r1, fft_rows):
                f1 = min(f0 + fft_rows, r1)
                base = self.cos_amplitude[f0:f1] - 1j * self.sin_amplitude[f0:f1]
                for j, factor in enumerate(factors):
                    g = ifft(base * factor, n=length, axis=-1, workers=-1)
                    g = g[:, columns[0] : columns[0] + self._n_nodes] if contiguous else g[:, columns]
                    stack[j, :, f0 - r0 : f1 - r0] = (g * (carrier * length)).real.T
            self._blocks.append(stack)


# ---------------------------------------------------------------------------------------
# Modulation (Eq. 8)
# ---------------------------------------------------------------------------------------


#: Ranges of the modulation parameters (tb also below tc): s, s, 1/s.
MODULATION_LIMITS = {
    "tb": dict(minimum=0.0),
    "tc": dict(minimum=0.0, allow_infinite=True),
    "c": dict(minimum=0.0),
}


@dataclass(frozen=True)
class Modulation:
    """Uniform modulation function of Eq. (8), dimensionless, of time t (s).

    ``ge = 0`` for t < 0, ``(t/tb)²`` for 0 ≤ t < tb, 1 for tb ≤ t < tc,
    ``exp(−c (t − tc))`` for t ≥ tc. Allowed: 0 ≤ tb < tc (s, tc may be inf), c ≥ 0 (1/s).
    """

    tb: float = _EARTHQUAKE["modulation"]["tb"]  # defaults: tbsym.solve.defaults
    tc: float = _EARTHQUAKE["modulation"]["tc"]
    c: float = _EARTHQUAKE["modulation"]["c"]

    def __post_init__(self):
        tb, tc, c = (check_number(key, getattr(self, key), **MODULATION_LIMITS[key]) for key in MODULATION_LIMITS)
        if not tb < tc:
            raise InputError(f"tb = {self.tb!r}: expected 0 <= tb < tc = {self.tc!r}")
        object.__setattr__(self, "tb", tb)
        object.__setattr__(self, "tc", tc)
        object.__setattr__(self, "c", c)

    @classmethod
    def from_dict(cls, d, where: str = "modulation") -> "Modulation":
        """From a table with optional keys tb, tc (s) and c (1/s); errors name ``where.key``."""
        check_keys(d, tuple(MODULATION_LIMITS), where)
        problems = Problems()
        values = {key: problems.check(check_number, key_path(where, key), d[key], **limits)
                  for key, limits in MODULATION_LIMITS.items() if key in d}
        problems.raise_if_any()
        tb, tc = values.get("tb", cls.tb), values.get("tc", cls.tc)
        if not tb < tc:
            name, value = ("tb", d["tb"]) if "tb" in d else ("tc", d["tc"])
            raise InputError(f"{key_path(where, name)} = {value!r}: expected 0 <= tb < tc (tb = {tb:g} s, "
                             f"tc = {tc:g} s)")
        return cls(**values)

    def _rise_decay(self, t):
        t = np.asarray(t, dtype=float)
        if self.tb > 0.0:
            rise = (np.clip(t, 0.0, self.tb) / self.tb) ** 2
        else:
            rise = (t >= 0.0).astype(float)
        # max(t − tc, 0) keeps tc = inf and c = 0 free of inf·0
        decay = np.exp(-self.c * np.maximum(t - self.tc, 0.0))
        return t, rise, decay

    def __call__(self, t) -> np.ndarray:
        """ge(t), dimensionless, same shape as ``t`` (s)."""
        _, rise, decay = self._rise_decay(t)
        return rise * decay

    def derivative(self, t) -> np.ndarray:
        """dge/dt (1/s) at ``t`` (s); the PEM convention (Eq. 29) and the samples neglect it."""
        t, rise, decay = self._rise_decay(t)
        if self.tb > 0.0:
            d_rise = np.where((t > 0.0) & (t < self.tb), 2.0 * t / self.tb**2, 0.0)
        else:
            d_rise = np.zeros_like(t)
        d_decay = np.where(t > self.tc, -self.c * decay, 0.0)
        return d_rise * decay + rise * d_decay


@dataclass(frozen=True)
class Unmodulated:
    """ge ≡ 1 at every time, negative ones included: the stationary process (for checks)."""

    def __call__(self, t) -> np.ndarray:
        return np.ones_like(np.asarray(t, dtype=float))

    def derivative(self, t) -> np.ndarray:
        return np.zeros_like(np.asarray(t, dtype=float))


# ---------------------------------------------------------------------------------------
# Earthquake
# ---------------------------------------------------------------------------------------


@dataclass
class GroundMotionSamples:
    """Seeded ground-motion samples at the foundations, SI units.

    ``acceleration`` (m/s²), ``velocity`` (m/s), ``displacement`` (m): each
    ``(n_samples, N_foundations, 2, nt)`` with component 0 lateral (+y) and 1 vertical
    (+z, down), or None when not requested. Sample s is global sample ``first_sample + s``.
    ``lags`` (s): ``(N,)``, or ``(N, nt)`` for moving positions.
    """

    t: np.ndarray
    x_foundations: np.ndarray
    lags: np.ndarray
    seed: int
    first_sample: int
    n_frequencies: int
    acceleration: np.ndarray | None = None
    velocity: np.ndarray | None = None
    displacement: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray | None:
        if name not in QUANTITIES:
            raise KeyError(name)
        return getattr(self, name)

    @property
    def n_samples(self) -> int:
        for q in QUANTITIES:
            if getattr(self, q) is not None:
                return getattr(self, q).shape[0]
        return 0


_PAPER_KEYS = ("S0h", "omega_gh", "zeta_gh", "filter_ratio")
_VERTICAL_RATIO_KEYS = ("vertical_intensity_ratio", "vertical_frequency_ratio")
#: Ranges of the numeric keys of an earthquake table (GroundMotion.from_dict).
EARTHQUAKE_LIMITS = {
    "coherence": dict(minimum=-1.0, maximum=1.0),
    "apparent_velocity": dict(minimum=0.0, include_minimum=False, allow_infinite=True),
    "S0h": dict(minimum=0.0, include_minimum=False),
    "omega_gh": dict(minimum=0.0, include_minimum=False),
    "zeta_gh": dict(minimum=0.0, maximum=1.0, include_minimum=False),
    "filter_ratio": dict(minimum=0.0, maximum=1.0, include_maximum=False),
    "vertical_intensity_ratio": dict(minimum=0.0, include_minimum=False),
    "vertical_frequency_ratio": dict(minimum=0.0, include_minimum=False),
    "target_pga": dict(minimum=0.0, include_minimum=False),
    "peak_factor": dict(minimum=0.0, include_minimum=False),
}
#: Every key of an earthquake table read by GroundMotion.from_dict.
EARTHQUAKE_KEYS = ("coherence", "apparent_velocity", "band", "modulation", "lateral", "vertical") \
    + _PAPER_KEYS + _VERTICAL_RATIO_KEYS + ("target_pga", "peak_factor")


def _eq44_vertical(lateral: CloughPenzien, intensity_ratio: float, frequency_ratio: float) -> CloughPenzien:
    """Vertical spectrum by Eq. (44): S0v = r_S·S0h, ωgv = r_ω·ωgh, ζgv = ζgh, ζfv = ζgv, ωfv/ωgv = ωfh/ωgh."""
    omega_gv = frequency_ratio * lateral.omega_g
    return CloughPenzien(
        intensity_ratio * lateral.S0,
        omega_gv,
        lateral.zeta_g,
        lateral.omega_f / lateral.omega_g * omega_gv,
        lateral.zeta_g,
    )


@dataclass(frozen=True)
class GroundMotion:
    """Multi-support earthquake: lateral and vertical Clough–Penzien, Eq. (9) coupling, wave passage.

    ``lateral``, ``vertical``: :class:`CloughPenzien` spectra (two-sided, m²/s³);
    ``coherence``: the factor ρ of Eq. (9), ``S_hv = S_vh = ρ·sqrt(S_hh·S_vv)``, in [−1, 1]
    (default 0.6, Sects. 6.2–6.3; 0 in Sect. 6.1, which is a case file's default: the case reader
    sets it; positive ρ couples +y with +z down);
    ``modulation``: ge(t) of Eq. (8); ``apparent_velocity``: ve (m/s, > 0, inf = uniform);
    ``band``: (low, high) in rad/s, outside which the process has no power.
    """

    lateral: CloughPenzien
    vertical: CloughPenzien
    coherence: float = EQ9_COHERENCE  # defaults: tbsym.solve.defaults (a case file's is 0)
    modulation: Modulation | Unmodulated = Modulation()
    apparent_velocity: float = _EARTHQUAKE["apparent_velocity"]
    band: tuple[float, float] = _EARTHQUAKE["band"]

    def __post_init__(self):
        for name in ("lateral", "vertical"):
            if not isinstance(getattr(self, name), CloughPenzien):
                raise InputError(f"{name} = {getattr(self, name)!r}: expected a CloughPenzien spectrum")
        if not callable(self.modulation):
            raise InputError(f"modulation = {self.modulation!r}: expected a Modulation")
        object.__setattr__(self, "coherence", check_number("coherence", self.coherence, minimum=-1.0, maximum=1.0))
        object.__setattr__(
            self,
            "apparent_velocity",
            check_number(
                "apparent_velocity", self.apparent_velocity, minimum=0.0, include_minimum=False, allow_infinite=True
            ),
        )
        object.__setattr__(self, "band", check_band(self.band, "band"))

    # -- construction ---------------------------------------------------------------

    @classmethod
    def paper(
        cls,
        coherence: float = EQ9_COHERENCE,
        apparent_velocity: float = _EARTHQUAKE["apparent_velocity"],
        *,
        S0h: float = _EARTHQUAKE["S0h"],
        omega_gh: float = _EARTHQUAKE["omega_gh"],
        zeta_gh: float = _EARTHQUAKE["zeta_gh"],
        filter_ratio: float = _EARTHQUAKE["filter_ratio"],
        vertical_intensity_ratio: float = _EARTHQUAKE["vertical_intensity_ratio"],
        vertical_frequency_ratio: float = _EARTHQUAKE["vertical_frequency_ratio"],
        modulation: Modulation | Unmodulated | None = None,
        band: tuple[float, float] = _EARTHQUAKE["band"],
    ) -> "GroundMotion":
        """The paper's earthquake (Eqs. 8, 43, 44; Sect. 6); the values are those of
        :data:`tbsym.solve.defaults.EARTHQUAKE`, the coherence :data:`~tbsym.solve.defaults.EQ9_COHERENCE`.

        S0h = 3.64e-4 m²/s³ taken as two-sided (**reading**), ωgh = 17.95 rad/s,
        ζgh = 0.72; filter ωfh = filter_ratio·ωgh with filter_ratio = 0.1 (**reading**; the
        paper allows 0.1…0.2; 0 gives Kanai–Tajimi), ζfh = ζgh; vertical by Eq. (44):
        S0v = 0.218·S0h, ωgv = 1.58·ωgh, ζgv = ζgh, ωfv = filter_ratio·ωgv, ζfv = ζgv.
        Modulation tb = 0.8 s, tc = 7 s, c = 0.35 1/s; band [1, 80] rad/s.
        """
        check_number("filter_ratio", filter_ratio, minimum=0.0, maximum=1.0, include_maximum=False)
        check_number("vertical_intensity_ratio", vertical_intensity_ratio, minimum=0.0, include_minimum=False)
        check_number("vertical_frequency_ratio", vertical_frequency_ratio, minimum=0.0, include_minimum=False)
        lateral = CloughPenzien(S0h, omega_gh, zeta_gh, filter_ratio * omega_gh, zeta_gh)
        vertical = _eq44_vertical(lateral, vertical_intensity_ratio, vertical_frequency_ratio)
        return cls(
            lateral,
            vertical,
            coherence,
            Modulation() if modulation is None else modulation,
            apparent_velocity,
            band,
        )

    @classmethod
    def from_dict(cls, d, where: str = "earthquake") -> "GroundMotion":
        """From a case-file table; every key optional, defaults are those of :meth:`paper`
        (a case file's coherence default, 0, is filled in by the case reader).

        Keys: ``coherence``; ``apparent_velocity`` (m/s, a number, inf or "inf");
        ``band`` ([low, high] rad/s); ``modulation`` (table tb, tc, c, or "none" for ge ≡ 1);
        the lateral spectrum either by the paper's parameters ``S0h`` (m²/s³), ``omega_gh``
        (rad/s), ``zeta_gh``, ``filter_ratio``, or as an explicit table ``lateral`` = {S0,
        omega_g, zeta_g, omega_f, zeta_f}; the vertical one by Eq. (44) with
        ``vertical_intensity_ratio`` and ``vertical_frequency_ratio``, or as an explicit
        table ``vertical``; ``target_pga`` (m/s²) and ``peak_factor`` to rescale both
        intensities (see :meth:`with_target_pga`).

        Every bad key is named by its path, ``where.key`` (``where.modulation.tb``,
        ``where.lateral.omega_g``), as written in the table; the InputError lists them all.
        """
        check_keys(d, EARTHQUAKE_KEYS, where)
        problems = Problems()
        for table, keys in (("lateral", _PAPER_KEYS), ("vertical", _VERTICAL_RATIO_KEYS)):
            clash = [k for k in keys if k in d]
            if table in d and clash:
                problems.add(f"{key_path(where, table)} and {', '.join(key_path(where, k) for k in clash)}: "
                             f"give either {table!r} or {', '.join(clash)}, not both")
        values = {key: problems.check(check_number, key_path(where, key), d[key], **limits)
                  for key, limits in EARTHQUAKE_LIMITS.items() if key in d}
        if "band" in d:
            problems.check(check_band, d["band"], key_path(where, "band"))
        spectra = {table: problems.check(CloughPenzien.from_dict, d[table], key_path(where, table))
                   for table in ("lateral", "vertical") if table in d}
        modulation = d.get("modulation")
        if modulation is None:
            modulation = Modulation()
        elif isinstance(modulation, str) and modulation.lower() == "none":
            modulation = Unmodulated()
        elif isinstance(modulation, dict):
            modulation = problems.check(Modulation.from_dict, modulation, key_path(where, "modulation"))
        else:
            problems.add(f"{key_path(where, 'modulation')} = {modulation!r}: expected a table {{tb, tc, c}} "
                         'or "none"')
            modulation = None
        if "peak_factor" in d and "target_pga" not in d:
            problems.add(f"{key_path(where, 'peak_factor')} = {d['peak_factor']!r}: needs target_pga "
                         f"({key_path(where, 'target_pga')}, m/s²)")
        strong_phase = isinstance(modulation, Modulation) and math.isfinite(modulation.tc)
        if "target_pga" in d and "peak_factor" not in d and modulation is not None and not strong_phase:
            problems.add(f"{key_path(where, 'target_pga')} = {d['target_pga']!r}: the modulation has no finite "
                         f"strong phase to take the peak factor from; give {key_path(where, 'peak_factor')}")
        problems.raise_if_any()
        try:
            paper_args = {k: values[k] for k in _PAPER_KEYS + _VERTICAL_RATIO_KEYS if k in values}
            motion = cls.paper(
                values.get("coherence", EQ9_COHERENCE),
                values.get("apparent_velocity", _EARTHQUAKE["apparent_velocity"]),
                modulation=modulation,
                band=d.get("band", _EARTHQUAKE["band"]),
                **paper_args,
            )
            lateral = spectra.get("lateral", motion.lateral)
            if "vertical" in spectra:
                vertical = spectra["vertical"]
            else:
                vertical = _eq44_vertical(
                    lateral,
                    values.get("vertical_intensity_ratio", _EARTHQUAKE["vertical_intensity_ratio"]),
                    values.get("vertical_frequency_ratio", _EARTHQUAKE["vertical_frequency_ratio"]),
                )
            motion = replace(motion, lateral=lateral, vertical=vertical)
            if "target_pga" in values:
                motion = motion.with_target_pga(values["target_pga"], values.get("peak_factor"))
        except InputError as error:  # a combination the key checks above do not foresee
            raise InputError(f"{where}: {error}") from None
        return motion

    def peak_factor(self) -> float:
        """Expected peak of |a_lateral| over its standard deviation during the strong phase (reading).

        Davenport's ``L + 0.5772/L`` with ``L = sqrt(2 ln(2 ν0 T))``, ν0 = sqrt(λ2/λ0)/(2π)
        the mean zero up-crossing rate (Hz) of the band-limited lateral process and
        T = tc − tb (s) the stationary phase of the modulation; dimensionless.
        """
        if not isinstance(self.modulation, Modulation) or not math.isfinite(self.modulation.tc):
            raise InputError("peak_factor: the modulation has no finite strong phase; give peak_factor")
        l0 = self.lateral.variance(self.band)
        l2 = two_sided_band_integral(self.lateral.psd, self.band, power=2)
        nu0 = math.sqrt(l2 / l0) / (2.0 * math.pi)
        duration = self.modulation.tc - self.modulation.tb
        big_l = math.sqrt(2.0 * math.log(max(2.0 * nu0 * duration, math.e)))
        return big_l + 0.5772 / big_l

    def with_target_pga(self, pga: float, peak_factor: float | None = None) -> "GroundMotion":
        """Both intensities scaled by one factor so that peak_factor·σ_lateral = pga (m/s²).

        σ_lateral is the standard deviation of the band-limited stationary lateral
        acceleration (ge = 1); ``peak_factor`` defaults to :meth:`peak_factor`. This is
        a **reading** of the paper's "basic design acceleration 0.15 g", which the paper
        does not link to S0h; the default model uses S0h as printed.
        """
        pga = check_number("target_pga", pga, minimum=0.0, include_minimum=False)
        factor = self.peak_factor() if peak_factor is None else check_number(
            "peak_factor", peak_factor, minimum=0.0, include_minimum=False
        )
        sigma = math.sqrt(self.lateral.variance(self.band))
        scale = (pga / (factor * sigma)) ** 2
        return replace(self, lateral=self.lateral.scaled(scale), vertical=self.vertical.scaled(scale))

    # -- PSD form (PEM) -----------------------------------------------------------------

    def psd_matrix(self, omega) -> np.ndarray:
        """``(nω, 2, 2)`` real symmetric two-sided PSD matrix [[Shh, Shv], [Svh, Svv]] (m²/s³).

        ``omega`` (rad/s) is flattened; the matrix is zero where |ω| is outside ``band``.
        """
        w = np.asarray(omega, dtype=float).ravel()
        inside = (np.abs(w) >= self.band[0]) & (np.abs(w) <= self.band[1])
        shh = np.where(inside, self.lateral.psd(w), 0.0)
        svv = np.where(inside, self.vertical.psd(w), 0.0)
        shv = self.coherence * np.sqrt(shh * svv)
        out = np.empty((w.size, 2, 2))
        out[:, 0, 0] = shh
        out[:, 1, 1] = svv
        out[:, 0, 1] = out[:, 1, 0] = shv
        return out

    def pseudo_factors(self, omega):
        """Eigen-decomposition of :meth:`psd_matrix` (Eq. 20): ``lam (nω, 2)``, ``vec (nω, 2, 2)``.

        ``vec[n, :, m]`` is the unit eigenvector m (components lateral, vertical) and
        ``lam[n, m] ≥ 0`` its eigenvalue (m²/s³; round-off negatives set to 0), so that
        ``Σ_m lam[n, m] vec[n, :, m] vec[n, :, m]ᵀ = psd_matrix(omega)[n]``.
        """
        lam, vec = np.linalg.eigh(self.psd_matrix(omega))
        return np.maximum(lam, 0.0), vec

    def lags(self, x_foundations) -> np.ndarray:
        """Wave-passage lags ``t_k = x_k / ve`` (s) of foundations at ``x_k`` (m); zeros if ve = inf."""
        x = np.asarray(x_foundations, dtype=float)
        if math.isinf(self.apparent_velocity):
            return np.zeros_like(x)
        return x / self.apparent_velocity

    # -- samples (Monte Carlo) ------------------------------------------------------

    def spectral_lines(self, n_frequencies: int = DEFAULT_EARTHQUAKE_LINES):
        """Lines of the sampled process: midpoints ``omega (n,)`` (rad/s) and the PSD matrix
        integrated over each cell ``(n, 2, 2)`` ((m/s²)², one side of the line): the samples'
        covariance is ``Σ_n 2·W_n cos(ω_n τ)``."""
        n = _check_integer("n_frequencies", n_frequencies, 1)
        edges, omega = _lines(self.band, n)
        cells = cell_integrals(lambda w: self.psd_matrix(w), edges)
        return omega, cells

    def stationary_series(
        self,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_EARTHQUAKE_LINES,
        tolerance: float = 1e-6,
    ) -> HarmonicSeries:
        """The unmodulated accelerations x(τ) (m/s², τ in s) of the samples, before lags and ge.

        Rows ``2·s + c`` = sample ``first_sample + s``, component c (0 lateral, 1 vertical);
        orders −1 and −2 are the harmonic-wise velocity (m/s) and displacement (m).
        """
        n_samples, seed, first_sample, n_frequencies = _check_sampling(n_samples, seed, first_sample, n_frequencies)
        tolerance = check_number("tolerance", tolerance, minimum=1e-14, maximum=1e-1)
        omega, cells = self.spectral_lines(n_frequencies)
        mu, u = np.linalg.eigh(cells)
        factor = u * np.sqrt(2.0 * np.maximum(mu, 0.0))[:, None, :]  # (nf, component, mode)
        normals = _standard_normals(seed, first_sample, n_samples, EARTHQUAKE_STREAM, (2, 2, n_frequencies))
        cos_amplitude = np.einsum("ncm,smn->scn", factor, normals[:, 0]).reshape(2 * n_samples, n_frequencies)
        sin_amplitude = np.einsum("ncm,smn->scn", factor, normals[:, 1]).reshape(2 * n_samples, n_frequencies)
        return HarmonicSeries(omega, cos_amplitude, sin_amplitude, tolerance)

    def sample(
        self,
        t,
        x_foundations,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_EARTHQUAKE_LINES,
        quantities=QUANTITIES,
        tolerance: float = 1e-6,
        out: dict | None = None,
    ) -> GroundMotionSamples:
        """Ground acceleration, velocity and displacement samples at every foundation.

        ``t`` (s, 1-D), ``x_foundations`` (m, 1-D). Foundation k receives exactly foundation 1's
        record delayed by t_k, modulation included (Eq. 19): ``a_k(t) = ge(t − t_k)·x(t − t_k)``,
        every foundation reading the same function x. ``x_foundations`` may also be
        ``(N, len(t))`` positions that move in time (ground under a moving wheelset, docs/model.md §3):
        then ``t_k = x_k(t)/ve`` per instant, and the quantities are the same functions read at
        the moving lag (the ẋ/ve terms of their time derivatives are not included).

        Velocity and displacement come from the same harmonic lines divided by iω and −ω²,
        with the same lagged modulation:
        ``v_k(t) = ge(t − t_k)·Σ x_n/(iω_n)``, ``d_k(t) = ge(t − t_k)·Σ x_n/(−ω_n²)`` — the
        PEM convention of Eq. (29), which neglects the derivatives of ge, so that Monte Carlo
        and PEM describe the same process (v is not exactly ∫a dt while ge varies).

        x is interpolated from an FFT table (:class:`HarmonicSeries`); relative to the sup of
        each stationary quantity the error is at most ``tolerance`` (default 1e-6).
        ``quantities`` selects the arrays computed (the others are None); ``out`` optionally
        maps them to preallocated C-contiguous ``(n_samples, N, 2, nt)`` float64 arrays (for
        repeated calls). Sample s of the result is global sample ``first_sample + s`` (see the
        module notes on seeds).
        """
        n_samples, seed, first_sample, n_frequencies = _check_sampling(n_samples, seed, first_sample, n_frequencies)
        t = np.asarray(t, dtype=float)
        x = np.asarray(x_foundations, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise InputError("t: expected a 1-D array of finite times (s)")
        if x.ndim not in (1, 2) or (x.ndim == 2 and x.shape[1] != t.size) or not np.all(np.isfinite(x)):
            raise InputError("x_foundations: expected finite positions (m), shape (N,) or (N, len(t))")
        quantities = tuple(quantities)
        unknown = [q for q in quantities if q not in QUANTITIES]
        if unknown or not quantities:
            raise InputError(f"quantities = {quantities!r}: expected a non-empty subset of {', '.join(QUANTITIES)}")
        quantities = tuple(q for q in QUANTITIES if q in quantities)
        orders = [{"acceleration": 0, "velocity": -1, "displacement": -2}[q] for q in quantities]

        lags = self.lags(x)
        tau = t[None, :] - (lags[:, None] if lags.ndim == 1 else lags)  # (N, nt) s
        envelope = self.modulation(tau)
        period = 2.0 * math.pi * n_frequencies / (self.band[1] - self.band[0])
        if tau.size and np.ptp(tau) > period:
            warnings.warn(
                f"earthquake samples repeat every {period:.3g} s but the lagged record spans "
                f"{np.ptp(tau):.3g} s: raise n_frequencies",
                RuntimeWarning,
                stacklevel=2,
            )
        n_found, nt = tau.shape
        shape = (n_samples, n_found, 2, nt)
        outputs = {}
        for q in quantities:
            given = None if out is None else out.get(q)
            bad = given is not None and (
                given.shape != shape or not given.flags.c_contiguous or given.dtype != np.float64
            )
            if bad:
                raise InputError(f"out[{q!r}]: expected a C-contiguous float64 array of shape {shape}")
            outputs[q] = np.empty(shape) if given is None else given
        chunk = int(max(1, _BYTES_PER_BLOCK // (8 * 2 * max(tau.size, 1))))
        buffers = [np.empty((2 * min(chunk, n_samples), tau.size)) for _ in quantities]
        for s0 in range(0, n_samples, chunk):
            count = min(chunk, n_samples - s0)
            series = self.stationary_series(count, seed, first_sample + s0, n_frequencies, tolerance)
            if buffers[0].shape[0] != 2 * count:
                buffers = [np.empty((2 * count, tau.size)) for _ in quantities]
            for q, values in zip(quantities, series.interpolate(tau, orders, out=buffers)):
                # values: (2·count, N·nt) -> (count, N, 2, nt), modulated with the lag
                lagged = values.reshape(count, 2, n_found, nt).transpose(0, 2, 1, 3)
                np.multiply(lagged, envelope[None, :, None, :], out=outputs[q][s0 : s0 + count])

        return GroundMotionSamples(
            t=t,
            x_foundations=x,
            lags=lags,
            seed=seed,
            first_sample=first_sample,
            n_frequencies=n_frequencies,
            **outputs,
        )


# ---------------------------------------------------------------------------------------
# Track irregularities
# ---------------------------------------------------------------------------------------


class IrregularitySamples:
    """Seeded track-irregularity profiles, evaluable at any positions along the track.

    Profile s, component c (TRACK_COMPONENTS order: alignment m, cross level rad, vertical
    profile m) is ``r(x) = Σ_n A_n cos Ω_n x + B_n sin Ω_n x`` (x in m), row ``3·s + c`` of
    ``series`` (a :class:`HarmonicSeries`). Every wheelset reads the same profile at its own
    position, so with ``x_q(t) = V·t − offset_q`` the lag relation
    ``r_q(t) = r_1(t − offset_q/V)`` holds exactly. :meth:`evaluate` interpolates, with error
    at most ``error_bound`` (≤ tolerance) times the sup of the quantity; :meth:`exact` sums
    the lines directly (slow; for checks).
    """

    def __init__(self, series: HarmonicSeries, seed: int, first_sample: int):
        self.series = series
        self.seed = seed
        self.first_sample = first_sample

    @property
    def n_samples(self) -> int:
        return self.series.rows // 3

    @property
    def grid_step(self) -> float:
        """Spacing of the interpolation nodes, m."""
        return self.series.grid_step

    @property
    def error_bound(self) -> float:
        return self.series.error_bound

    @property
    def period(self) -> float:
        """2π/ΔΩ (m): the profiles' correlation is almost periodic with this length; keep routes shorter."""
        return self.series.period

    def prepare(self, x_min: float, x_max: float, derivatives=(0, 1, 2)) -> None:
        """Build the interpolation tables for positions in [x_min, x_max] (m) at once."""
        self.series.prepare(x_min, x_max, [_check_integer("derivative", k, 0) for k in derivatives])

    def evaluate(self, x, derivative: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """``d^k r/dx^k`` at ``x`` (m, any shape), interpolated: ``(n_samples, 3, *x.shape)``.

        Units m/m^k (alignment, vertical profile) and rad/m^k (cross level); time derivatives
        along a train at speed V are V^k times these (Eq. 33). ``out``: optional C-contiguous
        float array of the result's shape to write into (saves page faults when called in a loop).
        Each call has a fixed cost per block of 96 rows: ask for many positions at once (for
        example all wheelsets over a few hundred time steps) rather than one step at a time.
        """
        k = _check_integer("derivative", derivative, 0)
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            raise InputError("x: expected finite positions (m)")
        shape = (self.n_samples, 3) + x.shape
        if out is not None and (out.shape != shape or not out.flags.c_contiguous or out.dtype != np.float64):
            raise InputError(f"out: expected a C-contiguous float64 array of shape {shape}")
        buffers = None if out is None else [out.reshape(self.series.rows, x.size)]
        (values,) = self.series.interpolate(x, (k,), out=buffers)
        return values.reshape(shape)

    def exact(self, x, derivative: int = 0) -> np.ndarray:
        """Like :meth:`evaluate` by direct summation of the lines."""
        k = _check_integer("derivative", derivative, 0)
        x = np.asarray(x, dtype=float)
        return self.series.exact(x, k).reshape((self.n_samples, 3) + x.shape)


@dataclass(frozen=True)
class TrackIrregularity:
    """Track irregularities: three uncorrelated stationary profiles (alignment, cross level, vertical profile).

    ``kind``: a name in :data:`tbsym.solve.spectra.TRACK_SPECTRA` ("german_high",
    "german_low"); ``band``: (low, high) spatial frequencies in rad/m, default
    [0.01·2π, 0.4·2π]; no power outside it.
    """

    kind: str = _CASE["excitation"]["irregularity"]["kind"]
    band: tuple[float, float] = DEFAULT_TRACK_BAND

    def __post_init__(self):
        track_spectrum(self.kind)
        object.__setattr__(self, "band", check_band(self.band, "band"))

    @classmethod
    def from_dict(cls, d, where: str = "irregularity") -> "TrackIrregularity":
        """From a table with optional keys ``kind`` and ``band`` ([low, high] rad/m); errors name
        ``where.key``."""
        check_keys(d, ("kind", "band"), where)
        problems = Problems()
        kind = d.get("kind", cls.kind)
        if not isinstance(kind, str) or kind not in TRACK_SPECTRA:
            problems.add(f"{key_path(where, 'kind')} = {kind!r}: expected one of {', '.join(sorted(TRACK_SPECTRA))}")
        band = problems.check(check_band, d["band"], key_path(where, "band")) if "band" in d else cls.band
        problems.raise_if_any()
        return cls(kind, band)

    @property
    def spectrum(self):
        return track_spectrum(self.kind)

    def psd_spatial(self, Omega) -> np.ndarray:
        """``(nΩ, 3)`` two-sided PSDs at spatial frequencies Ω (rad/m, flattened):
        m²/(rad/m), rad²/(rad/m), m²/(rad/m); zero where |Ω| is outside ``band``."""
        o = np.asarray(Omega, dtype=float).ravel()
        inside = (np.abs(o) >= self.band[0]) & (np.abs(o) <= self.band[1])
        return np.where(inside[:, None], self.spectrum.psd(o), 0.0)

    def psd_time(self, omega, V: float) -> np.ndarray:
        """``(nω, 3)`` two-sided PSDs in time for train speed V (m/s, > 0), Eq. (10):
        ``S(ω) = S(Ω = ω/V)/V``, in m²/(rad/s), rad²/(rad/s), m²/(rad/s); zero outside the band."""
        V = check_number("V", V, minimum=0.0, include_minimum=False)
        return self.psd_spatial(np.asarray(omega, dtype=float) / V) / V

    def time_band(self, V: float) -> tuple[float, float]:
        """The band in time frequency for speed V (m/s): (Ω_low·V, Ω_high·V) rad/s."""
        V = check_number("V", V, minimum=0.0, include_minimum=False)
        return self.band[0] * V, self.band[1] * V

    def variance(self, derivative: int = 0) -> np.ndarray:
        """``(3,)`` variances of ``d^k r/dx^k``: ``2∫_band Ω^{2k} S(Ω) dΩ`` (m²/m^{2k}, rad²/m^{2k})."""
        k = _check_integer("derivative", derivative, 0)
        return np.array(
            [
                two_sided_band_integral(lambda o, c=c: self.spectrum.psd(np.array([o]))[0, c], self.band, 2 * k)
                for c in range(len(TRACK_COMPONENTS))
            ]
        )

    def spectral_lines(self, n_frequencies: int = DEFAULT_IRREGULARITY_LINES):
        """Midpoints ``Omega (n,)`` (rad/m) and the PSDs integrated over each cell ``(n, 3)``
        (m², rad², one side of the line): the profiles' covariance is ``Σ_n 2·W_n cos(Ω_n Δx)``."""
        n = _check_integer("n_frequencies", n_frequencies, 1)
        edges, Omega = _lines(self.band, n)
        return Omega, cell_integrals(self.psd_spatial, edges)

    def sample(
        self,
        n_samples: int,
        seed: int,
        first_sample: int = 0,
        n_frequencies: int = DEFAULT_IRREGULARITY_LINES,
        tolerance: float = 1e-6,
    ) -> IrregularitySamples:
        """Seeded profiles of the three components (see :class:`IrregularitySamples`).

        The profiles repeat every 2π·n_frequencies/(Ω_high − Ω_low) metres (≈ 5.4 km by
        default): keep the route shorter. ``tolerance`` bounds the interpolation error of
        :meth:`IrregularitySamples.evaluate` relative to the sup of the quantity.
        """
        n_samples, seed, first_sample, n_frequencies = _check_sampling(n_samples, seed, first_sample, n_frequencies)
        tolerance = check_number("tolerance", tolerance, minimum=1e-14, maximum=1e-1)
        Omega, weights = self.spectral_lines(n_frequencies)
        amplitude = np.sqrt(2.0 * weights.T)  # (3, nf)
        normals = _standard_normals(seed, first_sample, n_samples, IRREGULARITY_STREAM, (2, 3, n_frequencies))
        series = HarmonicSeries(
            Omega,
            (normals[:, 0] * amplitude).reshape(3 * n_samples, n_frequencies),
            (normals[:, 1] * amplitude).reshape(3 * n_samples, n_frequencies),
            tolerance,
        )
        return IrregularitySamples(series, seed, first_sample)
