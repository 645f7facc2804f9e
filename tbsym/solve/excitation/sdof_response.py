"""Response spectra of acceleration records, and their strong-motion duration.

:func:`response_spectrum` gives the pseudo-spectral acceleration ``Sa(T) = ω²·max_t |u(t)|``
(m/s² for records in m/s²) of linear oscillators ``ü + 2ζωu̇ + ω²u = −a(t)`` (ω = 2π/T rad/s,
u the displacement relative to the ground, starting from rest) over the whole record, by the
piecewise-exact recurrence of Nigam & Jennings (1969), "Calculation of response spectra from
strong-motion earthquake records", Bull. Seismol. Soc. Am. 59, 909-922: between two samples the
acceleration is taken as linear, and the state [u, u̇] advances by the exact solution for that
linear load. The coefficients are those of Nigam & Jennings' closed forms; they are computed
here as the exponential of the 4 × 4 system [u, u̇, a, ȧ] (ȧ constant over the step) rather than
typed in, which is exact to round-off and leaves nothing to mistype. The peak is taken at the
samples of a step refined to at least ``points_per_period`` points per oscillator period
(the load linearly interpolated, as the recurrence assumes), so that a peak between two
samples is missed by at most ``1 − cos(π/points_per_period)`` (0.3 % for the default 40).

Not pyRotd: pyRotd 0.6.1 installs and computes the same quantity in the frequency domain, but
one record at a time, with the record made periodic by its FFT (padding decides how much
free vibration is seen), and its development version requires Python ≥ 3.13 while tbsym
supports 3.11. This routine runs many records (Monte Carlo samples) at once, in the time
domain; tests/test_spectrum_compatible.py compares it with pyRotd 0.6.1's numbers and with
closed forms.

:func:`strong_motion_duration`: the significant duration of Trifunac & Brady (1975), "A study
on the duration of strong earthquake ground motion", Bull. Seismol. Soc. Am. 65, 581-626: the
time between 5 % and 95 % of the Arias intensity ``∫ a² dt`` (the constant π/(2g) cancels).

Units: SI (s, m/s²); damping ratios are fractions (0.05 = 5 %).
"""

from __future__ import annotations

import math

import numpy as np

from tbsym.errors import InputError
from tbsym.validation import check_number

DEFAULT_POINTS_PER_PERIOD = 40


def _records(acceleration) -> np.ndarray:
    a = np.asarray(acceleration, dtype=float)
    if a.ndim not in (1, 2) or a.shape[-1] < 2:
        raise InputError(f"acceleration: shape {a.shape}: expected (n_times,) or (n_records, n_times), "
                         "at least 2 samples")
    if not np.all(np.isfinite(a)):
        raise InputError("acceleration: expected finite values (m/s²)")
    return a


def _check_periods(periods) -> np.ndarray:
    T = np.atleast_1d(np.asarray(periods, dtype=float))
    bad = ~np.isfinite(T) | (T <= 0.0)
    if T.ndim != 1 or T.size == 0 or np.any(bad):
        value = T[bad][0] if np.any(bad) else T.tolist()
        raise InputError(f"periods = {value!r}: expected periods > 0 s (1-D)")
    return T


def transition_coefficients(period: float, damping: float, step: float):
    """``A (2, 2), B (2,), C (2,)`` of ``[u, u̇]_{k+1} = A·[u, u̇]_k + B·a_k + C·a_{k+1}`` for
    ``ü + 2ζωu̇ + ω²u = −a`` with ``a`` linear over the step (s): Nigam & Jennings' coefficients."""
    from scipy.linalg import expm

    omega = 2.0 * math.pi / period
    system = np.zeros((4, 4))
    system[0, 1] = 1.0
    system[1, :3] = (-omega * omega, -2.0 * damping * omega, -1.0)
    system[2, 3] = 1.0  # ȧ = slope, constant over the step
    transition = expm(system * step)
    # a(t) = a_k + s·t with s = (a_{k+1} − a_k)/step: the response to (a_k, s) is columns 2 and 3
    from_level, from_slope = transition[:2, 2], transition[:2, 3]
    return transition[:2, :2], from_level - from_slope / step, from_slope / step


def response_spectrum(acceleration, dt: float, periods, damping: float = 0.05, *,
                      points_per_period: int = DEFAULT_POINTS_PER_PERIOD) -> np.ndarray:
    """Pseudo-spectral acceleration (units of ``acceleration``) of every record at every period.

    ``acceleration``: ``(n_times,)`` or ``(n_records, n_times)``, sampled every ``dt`` s from
    t = 0, the oscillators at rest at t = 0; ``periods`` (s, > 0); ``damping`` ζ in [0, 1).
    Returns ``(n_periods,)`` or ``(n_records, n_periods)``. The peak is over the record; append
    zeros to count the free vibration after it.
    """
    records = _records(acceleration)
    single = records.ndim == 1
    records = np.atleast_2d(records)
    dt = check_number("dt", dt, minimum=0.0, include_minimum=False)
    T = _check_periods(periods)
    damping = check_number("damping", damping, minimum=0.0, maximum=1.0, include_maximum=False)
    if isinstance(points_per_period, bool) or not isinstance(points_per_period, (int, np.integer)) \
            or points_per_period < 4:
        raise InputError(f"points_per_period = {points_per_period!r}: expected an integer >= 4")
    substeps = max(1, math.ceil(dt * points_per_period / T.min()))
    step = dt / substeps
    if substeps > 1:  # the load between samples is linear: refining the step changes nothing else
        n = records.shape[1]
        fine = np.arange((n - 1) * substeps + 1) * step
        coarse = np.arange(n) * dt
        records = np.stack([np.interp(fine, coarse, record) for record in records])
    coefficients = [transition_coefficients(period, damping, step) for period in T]
    A = np.array([c[0] for c in coefficients])  # (P, 2, 2)
    B = np.array([c[1] for c in coefficients])  # (P, 2)
    C = np.array([c[2] for c in coefficients])
    a11, a12, a21, a22 = (A[:, i, j, None] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    b1, b2, c1, c2 = B[:, 0, None], B[:, 1, None], C[:, 0, None], C[:, 1, None]
    shape = (T.size, records.shape[0])  # oscillators × records, advanced together
    u, v, peak = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    loads = np.ascontiguousarray(records.T)  # (n_times, n_records): one row per step
    for k in range(loads.shape[0] - 1):
        now, after = loads[k], loads[k + 1]
        u, v = (a11 * u + a12 * v + b1 * now + c1 * after,
                a21 * u + a22 * v + b2 * now + c2 * after)
        np.maximum(peak, np.abs(u), out=peak)
    omega2 = (2.0 * math.pi / T) ** 2
    spectrum = (omega2[:, None] * peak).T
    return spectrum[0] if single else spectrum


def strong_motion_duration(acceleration, dt: float, fractions=(0.05, 0.95)) -> float:
    """Significant duration (s) of one record: the time between the ``fractions`` of its Arias
    intensity (default 5 % and 95 %, Trifunac & Brady 1975), linearly interpolated."""
    record = _records(acceleration)
    if record.ndim != 1:
        raise InputError(f"acceleration: shape {record.shape}: expected one record (n_times,)")
    dt = check_number("dt", dt, minimum=0.0, include_minimum=False)
    low, high = (float(f) for f in fractions)
    if not 0.0 <= low < high <= 1.0:
        raise InputError(f"fractions = {tuple(fractions)!r}: expected 0 <= low < high <= 1")
    squared = record * record
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (squared[1:] + squared[:-1]) * dt)])
    if cumulative[-1] <= 0.0:
        raise InputError("acceleration: the record is zero everywhere: it has no strong-motion duration")
    time = np.arange(record.size) * dt
    share = cumulative / cumulative[-1]
    return float(np.interp(high, share, time) - np.interp(low, share, time))
