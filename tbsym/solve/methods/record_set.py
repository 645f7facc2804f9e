"""A set of recorded motions as the earthquake of a study: one history per record, statistics over the set.

Issue 18 item 4. :func:`run_record_set` runs :func:`~tbsym.solve.methods.history.run_history` for
each record (left-abutment acceleration, applied with the case's wave-passage lag), takes every
output's peak of the **earthquake part** ``max_t |response − gravity|`` (the gravity mean is the
same for every record) and gives the mean and the sample standard deviation (ddof = 1) of each
peak over the set. Beside them: the Clough–Penzien PSD fitted to the records' mean lateral
response spectrum (5 % damping, their mean 5–95 % Arias duration;
:func:`~tbsym.solve.excitation.psd_fit.fit_clough_penzien_to_record`), and optionally (``pem``)
the PEM answer of the case under that fitted PSD (vertical by Eq. 44 with the paper's ratios,
the case's modulation, earthquake only): the largest SD of each output over the run. The ratio of
the mean peak to that SD is the records' empirical peak factor (about 2.5–3.5 for a
stationary-like response); it is a consistency check, not an identity: the records are not
samples of the fitted PSD.

Units: each output's own (``units``); times s; PSD parameters SI (m²/s³, rad/s).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.config.case import Case
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.psd_fit import fit_clough_penzien_to_record
from tbsym.solve.excitation.records import GroundRecord
from tbsym.solve.io.files import staged_directory

RECORD_SET_JSON = "record_set.json"


def _fit(records: list[GroundRecord]):
    """Clough–Penzien fit to the mean lateral response spectrum of the records (one step needed)."""
    steps = {round(r.dt, 12) for r in records}
    if len(steps) != 1:
        return None, f"records of different steps ({', '.join(f'{s:g}' for s in sorted(steps))} s): no common fit"
    length = max(r.acceleration.shape[1] for r in records)
    lateral = np.zeros((len(records), length))
    for i, r in enumerate(records):
        lateral[i, : r.acceleration.shape[1]] = r.acceleration[0]
    if not np.all(np.any(lateral != 0.0, axis=1)):
        return None, "a record without a lateral component: no fit"
    return fit_clough_penzien_to_record(lateral, records[0].dt, label="record"), ""


def run_record_set(case: Case, records: list[GroundRecord], *, baseline: str = "constant", pem: bool = False,
                   progress=None) -> dict:
    """The histories of ``case`` under each of ``records`` and their statistics (module notes), as
    plain values for JSON. ``progress(i, n)`` is called before record i if given."""
    from tbsym.solve.methods.history import run_history

    if len(records) < 2:
        raise InputError(f"record set: {len(records)} record(s): expected at least 2 for statistics over the set")
    peaks, rows = [], []
    result = None
    for i, record in enumerate(records):
        if progress is not None:
            progress(i, len(records))
        result = run_history(case, record, baseline=baseline)
        peak = np.max(np.abs(result.response - result.gravity), axis=1)
        peaks.append(peak)
        rows.append({"source": record.source, "duration_s": record.duration,
                     "peaks": dict(zip(result.outputs, map(float, peak)))})
    peaks = np.asarray(peaks)
    mean, sd = peaks.mean(axis=0), peaks.std(axis=0, ddof=1)
    outputs = {name: {"unit": unit, "mean_peak": float(m), "sd_peak": float(s)}
               for name, unit, m, s in zip(result.outputs, result.units, mean, sd)}
    fit, why = _fit(records)
    summary = {
        "what": "peaks of max_t |response - gravity| per record (the earthquake part), mean and SD (ddof=1) over "
                "the set",
        "n_records": len(records), "baseline": baseline, "case": case.name, "outputs": outputs, "records": rows,
        "clough_penzien_fit": fit.to_dict() if fit is not None else None, "fit_note": why,
        "pem": None,
    }
    if pem and fit is not None:
        from tbsym.solve.methods.runner import run_pem_case

        base = case.earthquake
        motion = replace(GroundMotion.paper(
            base.coherence, base.apparent_velocity, S0h=fit.spectrum.S0, omega_gh=fit.spectrum.omega_g,
            zeta_gh=fit.spectrum.zeta_g, filter_ratio=fit.spectrum.omega_f / fit.spectrum.omega_g,
            modulation=base.modulation, band=base.band), lateral=fit.spectrum)
        response = run_pem_case(replace(case, earthquake=motion, sources=("earthquake",), spatial_earthquake=None,
                                        assessment=replace(case.assessment, vehicles=(), enabled=False)))
        sd_max = np.sqrt(response.all_variances()[-1].max(axis=1))
        for name, value in zip(response.outputs, sd_max):
            if name in outputs:
                outputs[name]["pem_max_sd"] = float(value)
                outputs[name]["mean_peak_over_pem_max_sd"] = (outputs[name]["mean_peak"] / float(value)
                                                              if value > 0 else math.nan)
        summary["pem"] = ("the case under the fitted Clough-Penzien PSD (vertical by Eq. 44, the case's "
                          "modulation), earthquake only: max over time of the SD")
    return summary


def write_record_set(summary: dict, directory, *, overwrite: bool = False) -> Path:
    """``DIR/record_set.json``, staged and published in one step (the rules of ``tbsym history``)."""
    from tbsym import __version__

    directory = Path(directory)
    text = json.dumps({"tbsym_result_format": "record_set/1", "tbsym_version": __version__} | summary,
                      indent=1, ensure_ascii=False, allow_nan=True).replace("NaN", "null")
    with staged_directory(directory, "record set", overwrite=bool(overwrite), field="--out") as staging:
        (staging / RECORD_SET_JSON).write_text(text + "\n", encoding="utf-8")
    return directory
