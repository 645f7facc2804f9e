"""Running safety and ride comfort of a random-vibration result (issue 9): the assessment report.

What is assessed
----------------
*Wheel–rail contact forces* of the vehicles in :attr:`~tbsym.solve.model.assessment_spec.Assessment.vehicles`:
the contact outputs P, Q and D = Q − c·P (N) the solver appends for them
(:mod:`tbsym.solve.model.assessment_spec`, which also gives the default limits and where they come from).

From them, per wheel and over the whole run [t_0, T]:

- ``P(Q/P > c)``: for P > 0, Q/P > c ⇔ D > 0, so this is the first-passage probability of D above
  the level 0 (upper barrier, with D's own mean). D is a linear output, hence Gaussian when Q and
  P are: no linearisation of the ratio is involved. Where P ≤ 0 (the wheel lifts) D > 0 still
  counts whenever Q > c·P, i.e. a lifted wheel pushed outward counts as exceeding, which is the
  safe side; the unloading probability below covers lift-off itself (u → 1).
- the wheel-unloading rate ``ΔP/P0`` with ``ΔP = P0 − P`` (the load *reduction*, positive when the
  wheel unloads): ``P(ΔP/P0 > u)`` is the first-passage probability of P below ``(1 − u)·P0``
  (lower barrier, with P's mean), u = :attr:`~tbsym.solve.model.assessment_spec.Assessment.unloading_limit`;
- the maxima over time of ``SD(Q)/P0``, ``SD(ΔP)/P0 = SD(P)/P0`` and of the mean unloading
  ``(P0 − E[P])/P0``.

Per vehicle and over the train the wheel probabilities are combined in two ways, both reported:
``max_over_wheels`` (a lower bound of the probability that *some* assessed wheel exceeds) and
``independent_wheels`` = 1 − Π(1 − p) (exact for independent wheels; an upper bound when the
events are positively associated, not when they are negatively associated, e.g. the two wheels of
one axle whose lateral forces oppose — then Boole's ``union_bound`` = min(1, Σp), also reported,
is the rigorous upper bound).

*Threshold outputs* (:attr:`~tbsym.solve.model.assessment_spec.Assessment.thresholds`, level b in the output's unit): the
probability that ``|y|`` exceeds b during the run (double barrier, with y's mean) and the
expected maximum ``E[max |y|]`` (:func:`tbsym.solve.post.extremes.expected_maximum`).

*Ride comfort* of every car body (body ``"c"`` of a vehicle point) with a
``lateral_acceleration`` or ``vertical_acceleration`` output, from the kept PSDs of the combined
source (:mod:`tbsym.solve.post.comfort`): Sperling's index Wz (GB 5599-85) per kept PSD time and its
maximum over time (record length :data:`SPERLING_RECORD_LENGTH`), the ISO 2631-1 weighted RMS
(Wd lateral, Wk vertical) per kept PSD time, its maximum and its exposure value
``sqrt((1/T)∫a_w² dt)`` over the kept times, and the total value ``a_v = sqrt(a_wy² + a_wz²)``
of the exposure values (k = 1; there is no longitudinal output) with ISO 2631-1 Annex C's likely
reaction. Only the random part counts: the deterministic (gravity) mean of an acceleration is
not included.

Monte Carlo results
-------------------
A Monte Carlo result (:func:`tbsym.solve.methods.montecarlo.run_mc_case`) keeps, for every sample, the
maximum and minimum over the time steps of every output with its mean (``sample_max``,
``sample_min``). It has no PSDs, so it is assessed **empirically instead** of by Vanmarcke: the
same events are counted over the N samples, combined source —

- ``p_derailment`` of a wheel: the fraction of samples with ``max_t D > 0``;
- ``p_unloading``: the fraction with ``min_t P < (1 − u)·P0`` (P0 as above);
- per vehicle and train-wide ``any_wheel``: the fraction of samples in which at least one
  assessed wheel exceeded — exact, with no assumption on how the wheels depend on each other
  (``max_over_wheels``: the worst wheel's fraction, as for PEM);
- thresholds: ``p_exceed`` the fraction with ``max_t |y| > b`` and ``expected_maximum`` the
  sample mean of ``max_t |y|``, with its standard error ``expected_maximum_se`` and the normal
  interval ``expected_maximum_ci``.

Every fraction k/N comes with its two-sided 95 % Wilson score interval (``*_ci``; it stays
inside [0, 1] and is not degenerate at k = 0 or N) and its count ``n_*``; ``n_samples`` is
in the report. The SD quantities (``max_sd_Q_over_P0`` …) come from the ensemble variance. Ride
comfort needs PSDs and is left out (a note says so). The events are those of PEM's
probabilities, so the two reports set side by side check Vanmarcke's approximation
(:mod:`tbsym.solve.post.assessment_compare`). The maximum over the time steps can only fall short of
the maximum between them, by a fraction of order (ωΔt)²/8 of the amplitude at ω (measured on a
2 s record at Δt = 3.5 ms: keeping every second step lowers the mean maxima of wheel forces and
car-body accelerations by 0.1–0.6 %, so the full record's own shortfall is about a quarter of that).

Spectral moments
----------------
The first-passage rates need λ0, λ1, λ2 of every output at every time step
(:class:`tbsym.solve.post.extremes.SpectralMoments`). λ0(t) is the output's variance at every step
(exact). The PSD is kept only at the ``psd_time`` snapshots (every ``psd_decimation``-th step),
so its *shape* is taken from them: at every snapshot the central frequency
``ω2 = sqrt(λ2/λ0)`` (rad/s) and Vanmarcke's bandwidth ``q = sqrt(1 − λ1²/(λ0·λ2))`` are computed
from the kept PSD, both are interpolated linearly in time (held constant before the first and
after the last snapshot; snapshots with λ0 = 0, e.g. a start from rest, are skipped), and

    λ2(t) = λ0(t)·ω2(t)²,   λ1(t) = λ0(t)·ω2(t)·sqrt(1 − q(t)²).

The moments of a snapshot are integrated over the stored ω nodes with the trapezoidal rule: the
stored PSD is piecewise linear between them (the runner interpolates every source onto the union
of the grids), and only the ratios λ2/λ0 and λ1²/(λ0λ2) are used. An output with no non-zero
kept PSD gets ν0 = 0 (no crossings). λ2 of the evolutionary PSD is not exactly the variance of
the derivative of a non-stationary process (see :mod:`tbsym.solve.post.extremes`).

Output: :func:`assess` returns a JSON-ready dict (``method`` "pem" or "monte_carlo"),
:func:`tbsym.solve.post.assessment_files.write_assessed_results` writes it as ``DIR/assessment.json``
with the result, in one step, :func:`tbsym.solve.post.assessment_text.assessment_lines` gives the lines
`tbsym run` and `tbsym mc` print.

Units: forces N, times s, ω rad/s, accelerations m/s², PSDs unit² per rad/s (two-sided),
probabilities and ratios dimensionless.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.model.assessment_spec import CONTACT_KINDS, Assessment, contact_output_name
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.post.comfort import (
    comfort_reaction,
    exposure_rms,
    sperling_grade,
    sperling_index,
    vibration_total_value,
    weighted_rms,
)
from tbsym.solve.post.extremes import SpectralMoments, exceedance_probability, expected_maximum, spectral_moment
from tbsym.solve.engine.frequency import FrequencyGrid
from tbsym.vehicle_schema import WHEELS

if TYPE_CHECKING:
    import xarray

__all__ = [
    "SPERLING_RECORD_LENGTH",
    "trapezoid_grid",
    "output_moments",
    "assess",
    "has_sample_extremes",
    "sample_extremes",
    "wilson_interval",
    "CONFIDENCE_LEVEL",
]

ASSESSMENT_FORMAT = 1
#: Record length T (s) of Sperling's line spectrum: comfort.sperling_index's default, our choice.
SPERLING_RECORD_LENGTH = 5.0
#: Two-sided level of the Wilson intervals of Monte Carlo probabilities and of E[max] ± z·SE.
CONFIDENCE_LEVEL = 0.95
COMBINED = "combined"  # the combined source of a result (tbsym.solve.io.results.COMBINED)
_CAR_BODY_DIRECTIONS = {"lateral": ("Wd", "a_wy"), "vertical": ("Wk", "a_wz")}
_MARGIN_TOLERANCE = 1e-3  # relative mismatch of E[D] and E[Q] − c·E[P] reported as a warning


# ---------------------------------------------------------------------------------------
# Spectral moments of stored outputs
# ---------------------------------------------------------------------------------------


def trapezoid_grid(omega) -> FrequencyGrid:
    """Trapezoidal weights (rad/s) on the nodes ``omega`` (rad/s): exact for a PSD piecewise linear
    between them, as the stored PSDs are."""
    omega = np.asarray(omega, dtype=float)
    if omega.ndim != 1 or omega.size < 2:
        raise InputError(f"omega has shape {omega.shape}: expected at least two frequencies (rad/s)")
    steps = np.diff(omega)
    weights = np.zeros(omega.size)
    weights[:-1] += steps / 2
    weights[1:] += steps / 2
    return FrequencyGrid(omega, weights)


def _interpolate_rows(t: np.ndarray, times: np.ndarray, values: np.ndarray, defined: np.ndarray, empty: float):
    """Each row of ``values`` (n, ntp) linearly interpolated onto ``t`` from its defined entries."""
    out = np.full((values.shape[0], t.size), empty)
    for row in range(values.shape[0]):
        keep = defined[row]
        if np.any(keep):
            out[row] = np.interp(t, times[keep], values[row, keep])
    return out


def output_moments(dataset: "xarray.Dataset", names, source: str = COMBINED):
    """``(t, moments, mean)`` of the outputs ``names`` of a result Dataset (module notes).

    ``t`` (nt,) s; ``moments`` a :class:`SpectralMoments` with rows in the order of ``names``:
    λ0 from the variance at every step, λ1 and λ2 from the kept PSD snapshots' central frequency
    and bandwidth interpolated in time; ``mean`` (n, nt) in the outputs' units.
    """
    names = list(names)
    missing = [name for name in names if name not in set(map(str, dataset["output"].values))]
    if missing:
        raise InputError(f"outputs {missing}: not outputs of this result")
    if "psd" not in dataset:
        raise InputError("the result keeps no PSDs (a Monte Carlo result?): the first-passage assessment needs them")
    t = np.asarray(dataset["time"].values, dtype=float)
    variance = np.asarray(dataset["variance"].sel(source=source, output=names).values, dtype=float)
    mean = np.asarray(dataset["mean"].sel(output=names).values, dtype=float)
    psd = np.asarray(dataset["psd"].sel(source=source, output=names).values, dtype=float)  # (n, nω, ntp)
    psd_time = np.asarray(dataset["psd_time"].values, dtype=float)
    grid = trapezoid_grid(dataset["omega"].values)
    l0, l1, l2 = (spectral_moment(grid, psd, order, axis=1) for order in (0, 1, 2))  # (n, ntp)
    defined = (l0 > 0.0) & (l2 > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        central = np.where(defined, np.sqrt(l2 / l0), 0.0)
        bandwidth = np.where(defined, np.sqrt(np.clip(1.0 - l1**2 / (l0 * l2), 0.0, 1.0)), 1.0)
    central_t = _interpolate_rows(t, psd_time, central, defined, 0.0)
    bandwidth_t = np.clip(_interpolate_rows(t, psd_time, bandwidth, defined, 1.0), 0.0, 1.0)
    lambda0 = np.clip(variance, 0.0, None)
    moments = SpectralMoments(
        lambda0, lambda0 * central_t**2, lambda0 * central_t * np.sqrt(1.0 - bandwidth_t**2)
    )
    return t, moments, mean


# ---------------------------------------------------------------------------------------
# Running safety
# ---------------------------------------------------------------------------------------


def _combine(probabilities: dict[str, float]) -> dict:
    """Any-of combinations of per-item exceedance probabilities (module notes)."""
    if not probabilities:
        return {}
    items = list(probabilities.items())
    values = np.array([p for _, p in items])
    worst = int(np.argmax(values))
    return {
        "max_over_wheels": float(values[worst]),
        "wheel": items[worst][0],
        "independent_wheels": float(-np.expm1(np.sum(np.log1p(-np.minimum(values, 1.0))))),
        "union_bound": float(min(1.0, values.sum())),
    }


# ---------------------------------------------------------------------------------------
# Monte Carlo: the sampled events
# ---------------------------------------------------------------------------------------


def has_sample_extremes(dataset: "xarray.Dataset") -> bool:
    """Whether the result Dataset keeps every sample's extremes (a Monte Carlo result)."""
    return "sample_max" in dataset and "sample_min" in dataset


def sample_extremes(dataset: "xarray.Dataset", names, source: str = COMBINED) -> tuple[np.ndarray, np.ndarray]:
    """``(maxima, minima)`` (len(names), N) over time of mean + response of every sample of the
    outputs ``names`` (their units), from a Monte Carlo result Dataset."""
    names = list(names)
    return tuple(np.asarray(dataset[key].sel(source=source, output=names).values, dtype=float)
                 for key in ("sample_max", "sample_min"))


def wilson_interval(exceeded: int, n_samples: int, level: float = CONFIDENCE_LEVEL) -> tuple[float, float]:
    """Two-sided ``level`` Wilson score interval of a probability estimated as ``exceeded`` of
    ``n_samples`` independent trials (dimensionless; the interval of scipy's
    ``binomtest(...).proportion_ci(method="wilson")``, in closed form: importing scipy.stats costs
    0.7 s of a command)."""
    from scipy.special import ndtri

    k, n = int(exceeded), int(n_samples)
    z = float(ndtri(0.5 + 0.5 * level))
    center = (k + 0.5 * z * z) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + 0.25 * z * z)
    return max(0.0, center - half), min(1.0, center + half)


def _empirical(kind: str, exceeded: np.ndarray) -> dict:
    """The fraction of samples with the event (``exceeded``, bool per sample), its interval and count."""
    k, n = int(np.count_nonzero(exceeded)), int(exceeded.size)
    return {kind: k / n, f"{kind}_ci": list(wilson_interval(k, n)), f"n_{kind}": k}


def _combine_samples(events: dict[str, np.ndarray]) -> dict:
    """Any-of combination of per-item events (bool per sample): exact, as the fraction of samples
    in which some item exceeded, beside the worst single item."""
    if not events:
        return {}
    items = list(events.items())
    counts = np.array([np.count_nonzero(e) for _, e in items])
    worst = int(np.argmax(counts))
    n = int(items[0][1].size)
    k_any = int(np.count_nonzero(np.logical_or.reduce([e for _, e in items])))
    return {
        "any_wheel": k_any / n,
        "any_wheel_ci": list(wilson_interval(k_any, n)),
        "n_any_wheel": k_any,
        "max_over_wheels": float(counts[worst] / n),
        "max_over_wheels_ci": list(wilson_interval(int(counts[worst]), n)),
        "wheel": items[worst][0],
    }


def _running_safety(dataset, assessment: Assessment, notes: list[str]) -> dict:
    outputs = set(map(str, dataset["output"].values))
    c, u = assessment.derailment_limit, assessment.unloading_limit
    empirical = has_sample_extremes(dataset)
    events: dict[str, dict[str, np.ndarray]] = {"p_derailment": {}, "p_unloading": {}}  # Monte Carlo
    t = np.asarray(dataset["time"].values, dtype=float)
    vehicles = {}
    for vehicle in assessment.vehicles:
        label = str(vehicle + 1)
        wheels = [w for w in WHEELS if all(contact_output_name(vehicle, w, k) in outputs for k in CONTACT_KINDS)]
        absent = [w for w in WHEELS if w not in wheels]
        entry: dict = {"wheels": {}}
        if absent:
            entry["wheels_without_contact_outputs"] = absent
        if absent and wheels:
            notes.append(f"vehicle {label}: no contact-force outputs for wheel(s) {', '.join(absent)} in the result")
        if not wheels:
            vehicles[label] = entry
            continue
        names = {k: [contact_output_name(vehicle, w, k) for w in wheels] for k in CONTACT_KINDS}
        every = names["vertical_force"] + names["lateral_force"] + names["derailment_margin"]
        mean = np.asarray(dataset["mean"].sel(output=every).values, dtype=float)
        sigma = np.sqrt(np.clip(np.asarray(dataset["variance"].sel(source=COMBINED, output=every).values,
                                           dtype=float), 0.0, None))
        n = len(wheels)
        rows = {k: slice(i * n, (i + 1) * n) for i, k in enumerate(CONTACT_KINDS)}
        p_mean, q_mean, d_mean = (mean[rows[k]] for k in CONTACT_KINDS)
        static = p_mean[:, 0]
        if np.any(static <= 0.0):
            bad = [w for w, s in zip(wheels, static) if s <= 0.0]
            raise InputError(f"vehicle {label}: wheel(s) {', '.join(bad)} carry no static load (mean P at "
                             f"t = {t[0]:g} s ≤ 0 N): cannot form ΔP/P0")
        expected_margin = q_mean - c * p_mean
        scale = np.maximum(np.abs(q_mean) + c * np.abs(p_mean), 1e-300)
        mismatch = float(np.max(np.abs(d_mean - expected_margin) / scale))
        if mismatch > _MARGIN_TOLERANCE:
            notes.append(f"warning: vehicle {label}: the mean of derailment_margin differs from "
                         f"E[Q] − {c:g}·E[P] by up to {mismatch:.2g} (relative): was it formed with another limit?")
        if empirical:
            maxima, minima = sample_extremes(dataset, every)  # (3n, N) each
            derailed = maxima[rows["derailment_margin"]] > 0.0
            unloaded = minima[rows["vertical_force"]] < (1.0 - u) * static[:, None]
            probabilities = {}
        else:
            _, moments, _ = output_moments(dataset, every)
            d_moments = SpectralMoments(*(m[rows["derailment_margin"]] for m in
                                          (moments.lambda0, moments.lambda2, moments.lambda1)))
            p_moments = SpectralMoments(*(m[rows["vertical_force"]] for m in
                                          (moments.lambda0, moments.lambda2, moments.lambda1)))
            probabilities = {
                "p_derailment": exceedance_probability(t, d_moments, 0.0, "upper", mean=d_mean),
                "p_unloading": exceedance_probability(t, p_moments, (1.0 - u) * static, "lower", mean=p_mean),
            }
        sd_q = sigma[rows["lateral_force"]] / static[:, None]
        sd_p = sigma[rows["vertical_force"]] / static[:, None]
        unloading = (static[:, None] - p_mean) / static[:, None]
        for i, wheel in enumerate(wheels):
            row = {"static_load_N": float(static[i])}
            if empirical:
                for kind, exceeded in (("p_derailment", derailed[i]), ("p_unloading", unloaded[i])):
                    row.update(_empirical(kind, exceeded))
                    events[kind][f"vehicle {label} {wheel}"] = exceeded
            else:
                row.update({kind: float(values[i]) for kind, values in probabilities.items()})
            row.update({
                "max_sd_Q_over_P0": float(sd_q[i].max()),
                "t_max_sd_Q_over_P0": float(t[np.argmax(sd_q[i])]),
                "max_sd_dP_over_P0": float(sd_p[i].max()),
                "t_max_sd_dP_over_P0": float(t[np.argmax(sd_p[i])]),
                "max_mean_dP_over_P0": float(unloading[i].max()),
            })
            entry["wheels"][wheel] = row
        for kind in ("p_derailment", "p_unloading"):
            if empirical:
                entry[kind] = _combine_samples({w: events[kind][f"vehicle {label} {w}"] for w in wheels})
            else:
                entry[kind] = _combine({w: v[kind] for w, v in entry["wheels"].items()})
        for key in ("max_sd_Q_over_P0", "max_sd_dP_over_P0", "max_mean_dP_over_P0"):
            worst = max(entry["wheels"], key=lambda w: entry["wheels"][w][key])
            entry[key] = {"value": entry["wheels"][worst][key], "wheel": worst}
        vehicles[label] = entry

    train = {}
    for kind in ("p_derailment", "p_unloading"):
        if empirical:
            train[kind] = _combine_samples(events[kind])
            continue
        per_wheel = {f"vehicle {v} {w}": row[kind] for v, e in vehicles.items() for w, row in e["wheels"].items()}
        train[kind] = _combine(per_wheel)
    return {"vehicles": vehicles, "train": train}


# ---------------------------------------------------------------------------------------
# Thresholds and comfort
# ---------------------------------------------------------------------------------------


def _thresholds(dataset, assessment: Assessment, notes: list[str]) -> dict:
    outputs = list(map(str, dataset["output"].values))
    names = [name for name in assessment.thresholds if name in outputs]
    for name in assessment.thresholds:
        if name not in outputs:
            notes.append(f"threshold output {name!r} is not in the result")
    if not names:
        return {}
    levels = np.array([assessment.thresholds[name] for name in names])
    units = dict(zip(outputs, map(str, dataset["unit"].values)))
    if has_sample_extremes(dataset):
        from scipy.special import ndtri  # the normal quantile, without scipy.stats

        maxima, minima = sample_extremes(dataset, names)
        peaks = np.maximum(maxima, -minima)  # max |y| of every sample, (n, N)
        n = peaks.shape[1]
        z = float(ndtri(0.5 + CONFIDENCE_LEVEL / 2))
        out = {}
        for i, name in enumerate(names):
            se = float(np.std(peaks[i], ddof=1) / math.sqrt(n)) if n > 1 else math.inf
            mean_peak = float(np.mean(peaks[i]))
            out[name] = {"level": float(levels[i]), "unit": units[name],
                         **_empirical("p_exceed", peaks[i] > levels[i]),
                         "expected_maximum": mean_peak, "expected_maximum_se": se,
                         "expected_maximum_ci": [mean_peak - z * se, mean_peak + z * se],
                         "barrier": "|y| > level"}
        return out
    t, moments, mean = output_moments(dataset, names)
    probability = exceedance_probability(t, moments, levels, "double", mean=mean)
    maximum = expected_maximum(t, moments, "double", mean=mean)
    return {
        name: {"level": float(levels[i]), "unit": units[name], "p_exceed": float(probability[i]),
               "expected_maximum": float(maximum[i]), "barrier": "|y| > level"}
        for i, name in enumerate(names)
    }


_CONTACT_NAME = re.compile(r"^vehicle\d+\.w\d\d[LR]\.")


def _points_from_case(dataset) -> dict:
    text = str(dataset.attrs.get("case_toml", ""))
    if not text.strip():
        return {}
    try:
        return case_from_dict(tomllib.loads(text), "recorded case").points
    except (InputError, tomllib.TOMLDecodeError):
        return {}


def _comfort(dataset, points: dict, notes: list[str]) -> dict:
    bodies: dict[str, dict] = {}
    for name in map(str, dataset["output"].values):
        if _CONTACT_NAME.match(name):
            continue
        point, _, measure = name.partition(".")
        direction, _, quantity = measure.partition("_")
        where = points.get(point, {})
        if quantity != "acceleration" or direction not in _CAR_BODY_DIRECTIONS or "vehicle" not in where \
                or where.get("body", "c") != "c":
            continue
        bodies.setdefault(point, {"vehicle": int(where["vehicle"]) + 1, "outputs": {}})["outputs"][direction] = name
    if not bodies:
        return {}
    if "psd" not in dataset:
        notes.append("ride comfort needs the kept PSDs; this result has none")
        return {}
    grid = trapezoid_grid(dataset["omega"].values)
    psd_time = np.asarray(dataset["psd_time"].values, dtype=float)
    out = {}
    for point, body in bodies.items():
        rating: dict = {"vehicle": body["vehicle"], "psd_times_s": [float(psd_time[0]), float(psd_time[-1])]}
        exposure = {}
        for direction, name in sorted(body["outputs"].items()):
            weighting, key = _CAR_BODY_DIRECTIONS[direction]
            psd = np.asarray(dataset["psd"].sel(source=COMBINED, output=name).values, dtype=float)  # (nω, ntp)
            a_w = weighted_rms(grid, psd, weighting, axis=0)
            exposure[key] = float(exposure_rms(psd_time, a_w**2)) if psd_time.size >= 2 else float(a_w[0])
            try:
                sperling = sperling_index(grid, psd, direction, SPERLING_RECORD_LENGTH, axis=0)
            except InputError as error:
                notes.append(f"{name}: no Sperling index ({error})")
                sperling = None
            row = {
                "output": name,
                "iso_weighting": weighting,
                "a_w_exposure_m_s2": exposure[key],
                "a_w_max_m_s2": float(a_w.max()),
                "t_a_w_max_s": float(psd_time[np.argmax(a_w)]),
            }
            if sperling is not None:
                k = int(np.argmax(sperling))
                row.update(sperling_max=float(sperling[k]), t_sperling_max_s=float(psd_time[k]),
                           sperling_grade_gb5599_passenger=sperling_grade(float(sperling[k])))
            rating[direction] = row
        if len(exposure) == 2:
            a_v = float(vibration_total_value(0.0, exposure["a_wy"], exposure["a_wz"]))
            rating["a_v_m_s2"] = a_v
            rating["iso2631_reaction"] = comfort_reaction(a_v)
        out[point] = rating
    return out


# ---------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------


_EMPIRICAL_DEFINITIONS = {
    "p_derailment": "fraction of the N samples in which Q/P > derailment_limit at least once during the run "
                    "(max over the time steps of D = Q - c*P, mean included, above 0), with its Wilson interval",
    "p_unloading": "fraction of the N samples in which (P0 - P)/P0 > unloading_limit at least once (min over "
                   "the time steps of P below (1 - u)*P0), with its Wilson interval; P0 = mean P at the first step",
    "any_wheel": "fraction of the samples in which at least one wheel exceeded (exact, no independence assumed)",
    "max_over_wheels": "largest wheel fraction",
    "intervals": f"two-sided {CONFIDENCE_LEVEL:g} Wilson score intervals of binomial proportions (*_ci); "
                 "expected_maximum: sample mean of max |y| with its standard error and normal interval",
}


def assess(dataset: "xarray.Dataset", assessment: Assessment, points: dict | None = None) -> dict:
    """The assessment of a result Dataset (:func:`tbsym.solve.io.results.to_dataset` layout) as a
    JSON-ready dict (module notes for every quantity; probabilities over the whole run).

    ``points``: the case's named points (``{"locomotive": {"vehicle": 0, "body": "c"}, ...}``)
    that tell car-body outputs apart; default: those of the case recorded in the result.

    A Monte Carlo result (one with sample extremes, :func:`has_sample_extremes`) is assessed
    *empirically instead*: the same events counted over its samples (module notes, "Monte Carlo
    results"); it has no PSDs, so neither Vanmarcke's approximation nor ride comfort apply.
    """
    notes: list[str] = []
    t = np.asarray(dataset["time"].values, dtype=float)
    empirical = has_sample_extremes(dataset)
    report: dict = {
        "tbsym_assessment_format": ASSESSMENT_FORMAT,
        "enabled": assessment.enabled,
        "method": "monte_carlo" if empirical else "pem",
        "source": COMBINED,
        "time_span_s": [float(t[0]), float(t[-1])],
        "derailment_limit": assessment.derailment_limit,
        "unloading_limit": assessment.unloading_limit,
        "definitions": {
            "p_derailment": "P(Q/P > derailment_limit at least once during the run) = first passage of "
                            "D = Q - c*P above 0 (Vanmarcke, with the mean)",
            "p_unloading": "P((P0 - P)/P0 > unloading_limit at least once) = first passage of P below "
                           "(1 - u)*P0 (Vanmarcke, with the mean); P0 = mean P at the first step",
            "max_over_wheels": "largest wheel probability: a lower bound of P(any wheel exceeds)",
            "independent_wheels": "1 - prod(1 - p): P(any wheel exceeds) if the wheels were independent",
            "union_bound": "min(1, sum p): Boole's upper bound of P(any wheel exceeds)",
            "spectral_moments": "lambda0 from the variance at every step; central frequency and "
                                "bandwidth from the kept PSDs, interpolated linearly in time",
            "comfort": "random part only (combined source, kept PSDs); Sperling per GB 5599-85 with "
                       f"{SPERLING_RECORD_LENGTH:g} s records; ISO 2631-1 Wd/Wk, exposure over the kept times",
        },
        "limits_cited": {
            "derailment_limit": "EN 14363:2016 (Y/Q)lim = 0.8; TB 10621-2014 (not verified against the texts)",
            "unloading_limit": "GB 5599-85 / TB 10621-2014 dP/P <= 0.6 (not verified against the texts)",
            "sperling_grades": "GB 5599-85 passenger coaches: < 2.5 excellent, < 2.75 good, < 3.0 acceptable",
            "iso_reactions": "ISO 2631-1:1997 Annex C.2.3",
        },
        "units": {"static_load_N": "N", "a_w": "m/s^2", "times": "s", "threshold levels": "the output's unit"},
    }
    if empirical:
        report["n_samples"] = int(dataset.sizes["sample"])
        report["confidence_level"] = CONFIDENCE_LEVEL
        report["definitions"].update(_EMPIRICAL_DEFINITIONS)
        for key in ("independent_wheels", "union_bound", "spectral_moments"):
            del report["definitions"][key]
        if assessment.comfort:
            notes.append("a Monte Carlo result keeps no PSDs: no ride comfort (run `tbsym run` for it)")
            assessment = replace(assessment, comfort=False)
    if not assessment.enabled:
        report["notes"] = notes
        return report
    if t.size < 2:
        raise InputError("the result has a single time step: the first-passage assessment needs a time history")
    report.update(_running_safety(dataset, assessment, notes))
    report["thresholds"] = _thresholds(dataset, assessment, notes)
    if assessment.comfort:
        report["comfort"] = _comfort(dataset, _points_from_case(dataset) if points is None else points, notes)
    report["notes"] = notes
    return report
