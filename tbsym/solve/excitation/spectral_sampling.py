"""Seeded samples of band-limited random processes by spectral representation, shared by the random inputs.

Used by :mod:`tbsym.solve.excitation.ground_motion` (the earthquake), :mod:`tbsym.solve.excitation.track_irregularity`
and :mod:`tbsym.solve.excitation.coherency` (the spatially varying earthquake).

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

import numpy as np

from tbsym.validation import Errors, InputError, check_integer

#: Seed streams of the sources (distinct, so that the sources are independent under one seed).
EARTHQUAKE_STREAM = 1
IRREGULARITY_STREAM = 2

BYTES_PER_BLOCK = 16 * 2**20  # working-array budget: small enough for malloc to reuse (no page faults)


def sample_generator(seed: int, index: int, stream: int) -> np.random.Generator:
    """The random generator of sample ``index`` of source ``stream`` under ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, stream, index])))


def standard_normals(seed: int, first: int, count: int, stream: int, shape: tuple) -> np.ndarray:
    """``(count, *shape)`` standard normals; row i is a function of (seed, stream, first + i) only."""
    out = np.empty((count,) + shape)
    for i in range(count):
        out[i] = sample_generator(seed, first + i, stream).standard_normal(shape)
    return out


def check_sampling(n_samples, seed, first_sample, n_frequencies) -> tuple[int, int, int, int]:
    """The sampling arguments as ints, else one InputError naming every bad one."""
    errors = Errors()
    checked = tuple(
        errors.delegate(check_integer, name, value, minimum)
        for name, value, minimum in (("n_samples", n_samples, 1), ("seed", seed, 0),
                                     ("first_sample", first_sample, 0), ("n_frequencies", n_frequencies, 2))
    )
    errors.raise_if_any()
    return checked


def band_lines(band, n: int):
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

    ``dtype``: float64 (default) or float32, the tables' and the interpolated values' precision.
    float32 halves the tables and their FFTs cost a third (complex64) for a run in single
    precision, whose loads are float32 anyway: the rounding, about 1e-7 of the RMS, is an order
    under the interpolation bound at the default tolerance.
    """

    _ROW_BLOCK = 96  # rows per table block: keeps the table rows a point reads in cache (tuned)
    _POINT_BLOCK = 1024

    def __init__(self, frequencies, cos_amplitude, sin_amplitude, tolerance: float = 1e-6, dtype=np.float64):
        from scipy.fft import next_fast_len

        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise InputError(f"HarmonicSeries: dtype = {self.dtype}: expected float64 or float32")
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
        flat = np.asarray(x, dtype=float).ravel()
        if out is None:
            out = [np.empty((self.rows, flat.size), self.dtype) for _ in orders]
        for order, points, rows, block in self._interpolated_blocks(flat, orders):
            out[order][rows, points] = block.T
        return out

    def interpolate_by_point(self, x, orders=(0,)) -> list[np.ndarray]:
        """:meth:`interpolate`'s values laid out point by point: one ``(x.size, rows)`` array per
        order (the same values, bit for bit), for a caller that wants the rows of each point
        side by side."""
        flat = np.asarray(x, dtype=float).ravel()
        out = [np.empty((flat.size, self.rows), self.dtype) for _ in orders]
        for order, points, rows, block in self._interpolated_blocks(flat, orders):
            out[order][points, rows] = block
        return out

    def _interpolated_blocks(self, flat: np.ndarray, orders):
        """``(index into orders, points, rows, values)`` for blocks of the points ``flat`` and of
        the rows, ``values`` (points, rows) of the block: small enough for a transposed copy of
        it to stay in cache."""
        from scipy.sparse import csr_array

        orders = list(orders)
        if flat.size == 0:
            return
        self.prepare(flat.min(), flat.max(), orders)
        h, m = self.grid_step, self._n_nodes
        for p0 in range(0, flat.size, self._POINT_BLOCK):
            s = flat[p0 : p0 + self._POINT_BLOCK] / h
            node = np.floor(s)
            w = _quintic_hermite_weights(s - node)
            left = node.astype(np.int64) - self._first_node
            # columns in the stacked table [f; h·f'; h²·f''], two bracketing nodes each
            columns = np.stack([left, left + 1, m + left, m + left + 1, 2 * m + left, 2 * m + left + 1], axis=1)
            data = np.stack([w[0], w[3], h * w[1], h * w[4], h * h * w[2], h * h * w[5]], axis=1).astype(self.dtype, copy=False)
            weights = csr_array((data.ravel(), columns.ravel(), np.arange(0, 6 * s.size + 1, 6)), shape=(s.size, 3 * m))
            points = slice(p0, p0 + s.size)
            for b, stack in enumerate(self._blocks):
                r0 = b * self._ROW_BLOCK
                rows = slice(r0, r0 + stack.shape[2])
                for order, k in enumerate(orders):
                    j = k - self._orders[0]
                    yield order, points, rows, weights @ stack[j : j + 3].reshape(3 * m, rows.stop - r0)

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
        complex_type = np.result_type(self.dtype, np.complex64)
        scaled_carrier = (np.exp(1j * self.frequencies[0] * (nodes * self.grid_step)) * length).astype(complex_type)
        orders = range(self._orders[0], self._orders[1] + 1)
        factors = [(1j * self.frequencies) ** k for k in orders]
        nf = self.frequencies.size
        fft_rows = max(1, min(self._ROW_BLOCK, BYTES_PER_BLOCK // (complex_type.itemsize * length)))
        # the lines written into a zero-padded buffer: ifft(…, n=length) would pad a copy per call
        padded = np.zeros((fft_rows, length), complex_type)
        self._blocks = []
        for r0 in range(0, self.rows, self._ROW_BLOCK):
            r1 = min(r0 + self._ROW_BLOCK, self.rows)
            stack = np.empty((len(factors), self._n_nodes, r1 - r0), self.dtype)
            for f0 in range(r0, r1, fft_rows):
                f1 = min(f0 + fft_rows, r1)
                base = self.cos_amplitude[f0:f1] - 1j * self.sin_amplitude[f0:f1]
                lines = padded[: f1 - f0]
                for j, factor in enumerate(factors):
                    np.multiply(base, factor, out=lines[:, :nf], casting="same_kind")
                    g = ifft(lines, axis=-1, workers=-1)
                    g = g[:, columns[0] : columns[0] + self._n_nodes] if contiguous else g[:, columns]
                    stack[j, :, f0 - r0 : f1 - r0] = (g * scaled_carrier).real.T
            self._blocks.append(stack)
