"""Writing an assessment report as ``DIR/assessment.json``, with the result or beside an existing one.

The report is :func:`tbsym.solve.post.assessment.assess`'s dict; non-finite numbers are written as
JSON ``null``.
"""

from __future__ import annotations

import json
import math
from contextlib import suppress
from pathlib import Path

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.post.assessment import assess
from tbsym.solve.io.files import staged_directory, staged_file
from tbsym.solve.io.progress import phase
from tbsym.solve.io.results import to_dataset, write_result_files
from tbsym.solve.model.response import output_group

__all__ = ["ASSESSMENT_FILE", "write_assessed_results", "write_assessment"]

ASSESSMENT_FILE = "assessment.json"


def _json_safe(value):
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_assessed_results(response, case, directory, *, overwrite: bool = False,
                           figure_outputs=None, notify=None) -> tuple[Path, dict | None]:
    """Write ``response`` (a :class:`~tbsym.solve.io.results.RandomResponse` of ``case``) as the
    result files of :func:`~tbsym.solve.io.results.write_result_files` and, unless the assessment
    is disabled, ``assessment.json`` beside them: all staged together and published in one step
    (:func:`~tbsym.solve.io.files.staged_directory`), so that ``directory`` holds either its previous
    content or the complete new result. ``directory`` must be new or empty or, with
    ``overwrite``, an earlier tbsym result, which is replaced as a whole. The assessment is made
    before anything is written. Returns (directory, report); InputError naming ``directory`` when
    it is refused or cannot be written.

    Figures: one per group (vehicles, bridge, wheel-rail forces, by the case's points) of
    ``figure_outputs`` (default every output: the case's and the assessment's wheel forces),
    with PSD figures for ``figure_outputs`` when given, else for the case's own outputs.
    ``notify(text)`` is told when the figures are drawn."""
    dataset = to_dataset(response)
    report = None
    if case.assessment.enabled:
        with phase("assessing running safety and ride comfort"):
            report = assess(dataset, case.assessment, case.points)
    n_vehicles = len(case.vehicles)
    groups = {name: output_group(name, case.points, n_vehicles) for name in response.outputs}
    if figure_outputs is None:
        psd_outputs = tuple(name for name in case.outputs if name in response.outputs)
    else:
        figure_outputs = psd_outputs = tuple(dict.fromkeys(figure_outputs))
    with staged_directory(directory, "results", overwrite=bool(overwrite), field="--out") as staging:
        write_result_files(response, staging, dataset=dataset, figure_outputs=figure_outputs,
                           psd_outputs=psd_outputs, figure_groups=groups, notify=notify)
        if report is not None:
            _dump_assessment(report, staging / ASSESSMENT_FILE)
    return Path(directory), report


def _dump_assessment(report: dict, path: Path) -> None:
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(_json_safe(report), handle, indent=1, ensure_ascii=False)
        handle.write("\n")


def write_assessment(report: dict | None, directory) -> Path:
    """Write ``report`` to ``DIR/assessment.json`` of an existing result atomically (the previous
    file stays until the new one is complete); ``None`` removes a stale one. Returns the file's
    path; InputError naming it when it cannot be written (a stale file is then removed too).
    The commands write the assessment with the result instead (:func:`write_assessed_results`)."""
    path = Path(directory) / ASSESSMENT_FILE
    if report is None:
        path.unlink(missing_ok=True)
        return path
    try:
        with staged_file(path) as temporary:
            _dump_assessment(report, temporary)
    except OSError as error:
        with suppress(OSError):
            path.unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write the assessment ({error.strerror or error})") from None
    return path
