"""Monte Carlo ensemble statistics: sums of y and y², every sample's extremes, chi-square bands of the SD.

What :func:`tbsym.solve.methods.montecarlo.run_mc_case` makes of the sample responses of
:func:`tbsym.solve.methods.montecarlo_chunks.run_chunk`.

Ensemble statistics
-------------------
Every response is a linear function of zero-mean Gaussian line amplitudes: ``y_i(t)`` is exactly
Gaussian with mean zero and independent over i. The SD is therefore estimated **about the known
zero mean**, ``σ̂²(t) = (1/N)·Σ_i y_i(t)²``: the unbiased estimator of E[y²], the quantity PEM
computes, with ``N·σ̂²/σ² ~ χ²_N`` exactly (N degrees of freedom, not N − 1: no mean is
estimated). Subtracting the ensemble mean would only add that mean's sampling noise; the mean is
kept as a check (``attrs["ensemble_mean_max_z"]``: the largest |ȳ|/(σ̂/√N) over outputs and
times; |ȳ|/(σ/√N) is a standard normal at each time). The band of the SD at every time is the
two-sided 95 % chi-square interval ``σ̂·sqrt(N/χ²_{N,0.975}) ≤ σ ≤ σ̂·sqrt(N/χ²_{N,0.025})``,
pointwise in time (not simultaneous over the record). The gravity response is the mean, as for PEM.

Extremes of the samples
-----------------------
Every sample's maximum and minimum over the time steps of the whole output, gravity mean plus
random response (``mean + y_i(t)``), are kept per source and combined
(``RandomResponse.sample_max``/``sample_min``, (n_source + 1, n_out, N)): the Monte Carlo
distribution of the maxima against which PEM's first-passage probabilities and expected maxima
are checked (:mod:`tbsym.solve.post.assessment`). They cost O(N·n_out) memory.

A record known at the steps only peaks between them: the largest step value falls short of a
harmonic's peak by up to ``1 − cos(ωΔt/2) ≈ (ωΔt)²/8`` of its amplitude, 6 % at ωΔt = 0.7 and 27 %
at the default step's top of the irregularity band (ωΔt = 1.5), and exceedance fractions drawn from
such maxima fall short with it. Every interior local maximum of the step values is therefore
raised to the vertex of the parabola through it and its two neighbours (:func:`peak_between_steps`):
on a harmonic the shortfall falls to 0.54 % at ωΔt = 0.7, 2.2 % at 1.0 and 9.8 % at 1.5 (from 6.1,
12 and 27 %; tests/test_mc_extremes.py), and the parabola never overshoots it. Minima likewise.

Units: SI; times in s, outputs in their own unit (m, m/s², rad, …), variances in unit².
"""

from __future__ import annotations

import math

import numpy as np

from tbsym.errors import InputError

CONFIDENCE_LEVEL = 0.95
CONFIDENCE_METHOD = "chi-square, N dof"
CONFIDENCE_DETAIL = ("two-sided, equal tails, pointwise in time: sd*sqrt(N/chi2_N(0.975)) .. sd*sqrt(N/chi2_N(0.025)), "
                     "N degrees of freedom because the SD is taken about the known zero mean")
ESTIMATOR = "sd(t) = sqrt(sum_i y_i(t)^2 / N), about the known zero mean (every response is zero-mean Gaussian)"


def peak_between_steps(values: np.ndarray, scratch: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The largest value of every row of ``values`` (rows × steps; a record sampled at equal
    steps), each interior local maximum raised to the vertex of the parabola through it and its
    two neighbours (module notes), the end values as they are; the unit of the values.

    A vertex rises above its middle value by at most an eighth of the curvature, so only the
    steps whose value plus that bound passes the refined largest step are refined (few).
    ``scratch``: two float arrays of (rows, steps − 1) and (rows, steps − 2) to work in (a call
    per sample then allocates no memory of the record's size)."""
    n, nt = values.shape
    best = values.max(axis=1)
    if nt < 3:
        return best
    if scratch is None:
        scratch = _peak_scratch(n, nt)
    rows = np.arange(n)
    k = np.clip(values.argmax(axis=1), 1, nt - 2)
    np.maximum(best, _vertex(values[rows, k - 1], values[rows, k], values[rows, k + 1]), out=best)
    steps = np.subtract(values[:, 1:], values[:, :-1], out=scratch[0])
    bound = np.subtract(steps[:, :-1], steps[:, 1:], out=scratch[1])  # the curvature
    bound *= 0.125
    bound += values[:, 1:-1]  # middle + curvature/8
    r, c = np.divmod(np.flatnonzero(bound > best[:, None]), nt - 2)
    if r.size:
        c += 1
        np.maximum.at(best, r, _vertex(values[r, c - 1], values[r, c], values[r, c + 1]))
    return best


def _vertex(left: np.ndarray, middle: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The vertex value of the parabola through (−1, left), (0, middle), (1, right) where middle
    is a local maximum of positive curvature, else middle (it rises by at most curvature/8, as
    |right − left| ≤ curvature there)."""
    curvature = (middle - left) + (middle - right)
    local = (middle >= left) & (middle >= right) & (curvature > 0.0)
    return middle + np.divide((right - left) ** 2, 8.0 * curvature, out=np.zeros_like(middle), where=local)


def chi_square_band(sd, n_samples: int, level: float = CONFIDENCE_LEVEL):
    """``level`` two-sided confidence bounds ``(lower, upper)`` of an SD estimated about a known zero
    mean from ``n_samples`` Gaussian samples (any unit, any shape): χ² with N degrees of freedom."""
    from scipy.special import gammaincinv  # χ²_N quantile q = 2·P⁻¹(N/2, q): no scipy.stats import (0.7 s)

    alpha = 1.0 - level
    sd = np.asarray(sd, dtype=float)
    return (sd * math.sqrt(n_samples / (2.0 * gammaincinv(0.5 * n_samples, 1.0 - alpha / 2.0))),
            sd * math.sqrt(n_samples / (2.0 * gammaincinv(0.5 * n_samples, alpha / 2.0))))


def relative_half_width(n_samples: int, level: float = CONFIDENCE_LEVEL) -> float:
    """Half-width of the chi-square band of the SD relative to the SD (≈ 1.96/sqrt(2N) at 95 %)."""
    lower, upper = chi_square_band(1.0, n_samples, level)
    return float(0.5 * (upper - lower))


def samples_for_half_width(target: float, level: float = CONFIDENCE_LEVEL) -> int:
    """The smallest N whose SD band half-width is at most ``target`` (a fraction of the SD)."""
    if not (0.0 < target < 1.0):
        raise InputError(f"target = {target!r}: expected a fraction in (0, 1)")
    low, high = 2, 4
    while relative_half_width(high, level) > target:
        low, high = high, 2 * high
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if relative_half_width(middle, level) > target else (low, middle)
    return high


class EnsembleSums:
    """Sums over samples of y and y² (n_out, nt) per source and for the combined response, and
    (while ``capacity`` lasts) every sample's extremes over time of the whole output ``mean + y``,
    accumulated one sample at a time in sample order (:meth:`add_sample`), or a step at a time
    over a segment of samples as the engine marches (:class:`StepwiseSums`).

    ``maximum``/``minimum`` (len(names), n_out, capacity): row k of ``names`` (the sources, then
    "combined" when there are several), column i sample i; the unit of each output.

    A run's sums are the sums of its segments (consecutive samples, each accumulated from zero
    where it was integrated, perhaps on another machine) added in sample order
    (:meth:`merge`): the same segments give the same bits, other segment cuts the same numbers
    to rounding (a relative 1e-16 per segment). What a segment's sums are on disk:
    :meth:`arrays` and :meth:`from_arrays`.
    """

    def __init__(self, sources: tuple[str, ...], n_out: int, nt: int, capacity: int = 0):
        self.sources = sources
        self.names = sources + (("combined",) if len(sources) > 1 else ())
        self.square = {name: np.zeros((n_out, nt)) for name in self.names}
        self.linear = {name: np.zeros((n_out, nt)) for name in self.names}
        self.maximum = np.zeros((len(self.names), n_out, int(capacity)))
        self.minimum = np.zeros_like(self.maximum)
        self.count = 0
        self._square = np.empty((n_out, nt))
        self._total = np.empty((n_out, nt))
        self._whole = np.empty((n_out, nt))
        self._peak_scratch = _peak_scratch(n_out, nt)

    def add_sample(self, parts: list[np.ndarray], mean: np.ndarray | None = None) -> None:
        """One sample's response to each source, in the order of ``sources``; with the gravity
        ``mean`` (n_out, nt) its extremes too (mean + response of each source and combined)."""
        for row, (name, y) in enumerate(zip(self.sources, parts)):
            self._accumulate(name, y)
            self._extremes(row, y, mean)
        if len(parts) > 1:
            np.copyto(self._total, parts[0])
            for y in parts[1:]:
                self._total += y
            self._accumulate("combined", self._total)
            self._extremes(len(self.sources), self._total, mean)
        self.count += 1

    def _accumulate(self, name: str, y: np.ndarray) -> None:
        self.linear[name] += y
        np.multiply(y, y, out=self._square)
        self.square[name] += self._square

    def _extremes(self, row: int, y: np.ndarray, mean: np.ndarray | None) -> None:
        if mean is None or self.count >= self.maximum.shape[2]:
            return
        np.add(mean, y, out=self._whole)  # element-wise, and so are the peaks: chunking cannot matter
        self.maximum[row, :, self.count] = peak_between_steps(self._whole, self._peak_scratch)
        np.negative(self._whole, out=self._whole)
        self.minimum[row, :, self.count] = -peak_between_steps(self._whole, self._peak_scratch)

    def merge(self, other: "EnsembleSums") -> None:
        """Add the sums of ``other``, the segment of samples that follows this one's (same
        sources, outputs and times); its extremes become the next columns while capacity lasts."""
        if other.names != self.names or other.square[self.names[0]].shape != self.square[self.names[0]].shape:
            raise ValueError("EnsembleSums.merge: the sums of another run's sources, outputs or times")
        for name in self.names:
            self.square[name] += other.square[name]
            self.linear[name] += other.linear[name]
        kept = max(0, min(other.count, other.maximum.shape[2], self.maximum.shape[2] - self.count))
        self.maximum[:, :, self.count : self.count + kept] = other.maximum[:, :, :kept]
        self.minimum[:, :, self.count : self.count + kept] = other.minimum[:, :, :kept]
        self.count += other.count

    def arrays(self) -> dict[str, np.ndarray]:
        """The sums as named arrays (for :func:`numpy.savez`): ``square``/``linear`` (len(names),
        n_out, nt; unit² and unit), ``maximum``/``minimum`` (unit), ``count`` and ``names``."""
        return {"names": np.array(self.names), "count": np.array(self.count),
                "square": np.stack([self.square[name] for name in self.names]),
                "linear": np.stack([self.linear[name] for name in self.names]),
                "maximum": self.maximum[:, :, : self.count], "minimum": self.minimum[:, :, : self.count]}

    @classmethod
    def from_arrays(cls, sources: tuple[str, ...], arrays) -> "EnsembleSums":
        """The sums that :meth:`arrays` gave, for ``sources``; ValueError if they are another's."""
        square, linear = np.asarray(arrays["square"], float), np.asarray(arrays["linear"], float)
        count = int(arrays["count"])
        sums = cls(tuple(sources), square.shape[1], square.shape[2], capacity=count)
        if tuple(str(name) for name in arrays["names"]) != sums.names or square.shape[0] != len(sums.names) \
                or linear.shape != square.shape or np.shape(arrays["maximum"]) != sums.maximum.shape:
            raise ValueError("the sums of other sources, outputs or samples")
        for row, name in enumerate(sums.names):
            sums.square[name][...] = square[row]
            sums.linear[name][...] = linear[row]
        sums.maximum[...] = arrays["maximum"]
        sums.minimum[...] = arrays["minimum"]
        sums.count = count
        return sums

    def __getstate__(self):
        # the scratch arrays of add_sample are not shipped (a chunk's sums cross to the client)
        state = self.__dict__.copy()
        for scratch in ("_square", "_total", "_whole", "_peak_scratch"):
            state[scratch] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        shape = self.square[self.names[0]].shape
        self._square, self._total, self._whole = np.empty(shape), np.empty(shape), np.empty(shape)
        self._peak_scratch = _peak_scratch(*shape)


class StepwiseSums:
    """The :class:`EnsembleSums` of ``count`` consecutive samples accumulated a step at a time
    as the engine marches (:meth:`add_step`), without their histories: at each step the sums
    over the samples of y and y², and every sample's running extremes of ``mean + y``, each
    interior local maximum raised to its parabola's vertex as :func:`peak_between_steps` raises
    it (the same extremes bit for bit; the sums the same to rounding, summed over the samples
    at each step instead of sample after sample). :meth:`finish` returns the sums.

    Memory: five (len(names), n_out, count) arrays instead of the count × n_out × nt histories.
    """

    def __init__(self, sources: tuple[str, ...], n_out: int, nt: int, count: int):
        self.sums = EnsembleSums(sources, n_out, nt, capacity=count)
        self.count = int(count)
        shape = (len(self.sums.names), n_out, self.count)
        self._whole = [np.empty(shape) for _ in range(3)]  # mean + y at the last three steps
        self._largest = np.full(shape, -np.inf)
        self._smallest = np.full(shape, np.inf)
        self._total = np.empty((n_out, self.count))
        self._step = 0

    def add_step(self, step: int, parts: list[np.ndarray], mean: np.ndarray) -> None:
        """Step ``step`` (0, 1, 2, … in turn): ``parts`` the samples' responses to each source,
        (n_out, count) each in the order of ``sources``; ``mean`` the gravity mean (n_out,); the
        outputs' units."""
        if step != self._step:
            raise ValueError(f"StepwiseSums.add_step: step {step} after {self._step - 1}; expected {self._step}")
        sums, whole = self.sums, self._whole[step % 3]
        responses = list(parts)
        if len(parts) > 1:
            np.copyto(self._total, parts[0])
            for y in parts[1:]:
                self._total += y
            responses.append(self._total)
        for row, (name, y) in enumerate(zip(sums.names, responses)):
            sums.linear[name][:, step] = y.sum(axis=1)
            sums.square[name][:, step] = np.einsum("ij,ij->i", y, y)
            np.add(mean[:, None], y, out=whole[row])  # element-wise, as EnsembleSums forms it
        np.maximum(self._largest, whole, out=self._largest)
        np.minimum(self._smallest, whole, out=self._smallest)
        if step >= 2:
            self._raise_to_vertices(self._whole[(step - 2) % 3], self._whole[(step - 1) % 3], whole)
        self._step += 1

    def _raise_to_vertices(self, left: np.ndarray, middle: np.ndarray, right: np.ndarray) -> None:
        # a vertex rises above its middle by at most curvature/8 (see peak_between_steps): only
        # where that bound passes the extreme so far can it change it
        bound = np.subtract(middle, left)
        bound -= right - middle  # the curvature, formed as peak_between_steps forms it
        bound *= 0.125
        bound += middle
        for candidates, extreme, sign in ((bound > self._largest, self._largest, 1.0),
                                          (bound < self._smallest, self._smallest, -1.0)):
            index = np.nonzero(candidates)
            if index[0].size:
                vertex = sign * _vertex(sign * left[index], sign * middle[index], sign * right[index])
                extreme[index] = np.maximum(extreme[index], vertex) if sign > 0 else np.minimum(extreme[index], vertex)

    def finish(self) -> EnsembleSums:
        """The sums of the steps added (every step of the record: their count is nt)."""
        sums = self.sums
        if self._step != sums.square[sums.names[0]].shape[1]:
            raise ValueError(f"StepwiseSums.finish: {self._step} steps added of {sums.square[sums.names[0]].shape[1]}")
        sums.maximum[...] = self._largest
        sums.minimum[...] = self._smallest
        sums.count = self.count
        return sums


def _peak_scratch(n_out: int, nt: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The work arrays of :func:`peak_between_steps` for records of (n_out, nt)."""
    return (np.empty((n_out, nt - 1)), np.empty((n_out, nt - 2))) if nt >= 3 else None
