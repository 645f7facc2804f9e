"""PEM's running-safety assessment set beside a Monte Carlo assessment of the same case (issue 9).

Both reports come from :func:`tbsym.solve.post.assessment.assess`: the PEM one (``method`` "pem")
gives Vanmarcke's first-passage probabilities and expected maxima, the Monte Carlo one
(``method`` "monte_carlo") the fractions of its N samples in which the same events happened,
with 95 % Wilson intervals, and the sample mean of the maxima with its standard error.
:func:`compare_assessments` lines them up event by event; it is a pure function of the two
dicts (as read back from ``assessment.json`` too), and :func:`comparison_lines` prints it.

Events compared (all over the whole run, combined source):

- per wheel: ``p_derailment`` (Q/P > c at least once) and ``p_unloading`` (ΔP/P0 > u at least
  once): PEM's probability, the MC fraction and interval, and whether PEM lies in it;
- per vehicle and train-wide, "any wheel": the MC fraction is exact (some wheel exceeded in the
  sample); PEM has only bounds from its wheel probabilities, ``max_over_wheels`` (lower) and
  ``union_bound`` (upper), and the independence approximation ``independent_wheels``. The row
  reports all three; ``pem_in_ci`` is that of the independence approximation, ``bounds_meet_ci``
  whether PEM's bracket meets the interval (it must if PEM's wheel probabilities are right);
- per threshold output: ``p_exceed`` (|y| > b) like a wheel event, and ``expected_maximum``
  (E[max |y|], the output's unit): PEM's value, the MC mean, its standard error and normal
  interval, and ``z`` = (PEM − MC)/SE.

With a 95 % interval about one event in twenty has PEM outside it by chance alone, even if
Vanmarcke's approximation were exact; the events of one vehicle are correlated (the left and
right wheel of an axle share the axle's lateral force), so the misses are not independent
either. Probabilities dimensionless.
"""

from __future__ import annotations

import math

from tbsym.validation import InputError, check_choice

__all__ = ["compare_assessments", "comparison_lines"]

_KINDS = ("p_derailment", "p_unloading")
_TIME_TOLERANCE = 1e-9  # s


def _require_method(report: dict, expected: str, role: str) -> None:
    method = report.get("method", "pem")  # an assessment.json of a tbsym before Monte Carlo assessments
    check_choice("method", method, (expected,), f"{role} assessment")
    if not report.get("enabled", True):
        raise InputError(f"{role} assessment: enabled = false: nothing to compare")


def _inside(value: float, interval) -> bool:
    return interval[0] <= value <= interval[1]


def _probability_row(kind: str, scope: str, pem_value: float, mc_value: float, interval, count: int) -> dict:
    return {"kind": kind, "scope": scope, "pem": float(pem_value), "mc": float(mc_value),
            "mc_ci": [float(interval[0]), float(interval[1])], "n_exceeded": int(count),
            "pem_in_ci": _inside(pem_value, interval)}


def _any_wheel_row(kind: str, scope: str, pem_row: dict, mc_row: dict) -> dict:
    interval = mc_row["any_wheel_ci"]
    lower, upper = pem_row["max_over_wheels"], pem_row["union_bound"]
    row = _probability_row(kind, scope, pem_row["independent_wheels"], mc_row["any_wheel"], interval,
                           mc_row["n_any_wheel"])
    row["pem_bounds"] = [float(lower), float(upper)]
    row["bounds_meet_ci"] = lower <= interval[1] and upper >= interval[0]
    return row


def compare_assessments(pem: dict, mc: dict) -> dict:
    """PEM's assessment ``pem`` beside the Monte Carlo assessment ``mc`` of the same case (module
    notes): ``{"n_samples", "confidence_level", "derailment_limit", "unloading_limit", "rows",
    "summary", "notes"}``, ``rows`` one dict per event. InputError when the reports are not a PEM
    and a Monte Carlo assessment of the same limits and time span."""
    _require_method(pem, "pem", "PEM")
    _require_method(mc, "monte_carlo", "Monte Carlo")
    for key in ("derailment_limit", "unloading_limit"):
        if pem.get(key) != mc.get(key):
            raise InputError(f"assessments: {key} = {pem.get(key)!r} (PEM) and {mc.get(key)!r} (Monte Carlo): "
                             "expected the same limit")
    span_pem, span_mc = pem.get("time_span_s"), mc.get("time_span_s")
    if span_pem is None or span_mc is None or any(abs(a - b) > _TIME_TOLERANCE for a, b in zip(span_pem, span_mc)):
        raise InputError(f"assessments: time_span_s = {span_pem!r} (PEM) and {span_mc!r} (Monte Carlo): "
                         "expected the same run")
    rows, notes = [], []
    pem_vehicles, mc_vehicles = pem.get("vehicles", {}), mc.get("vehicles", {})
    for vehicle in pem_vehicles:
        if vehicle not in mc_vehicles:
            notes.append(f"vehicle {vehicle}: assessed by PEM only")
            continue
        pem_wheels, mc_wheels = pem_vehicles[vehicle]["wheels"], mc_vehicles[vehicle]["wheels"]
        shared = [w for w in pem_wheels if w in mc_wheels]
        if len(shared) < max(len(pem_wheels), len(mc_wheels)):
            notes.append(f"vehicle {vehicle}: wheels {sorted(set(pem_wheels) ^ set(mc_wheels))} in one report only")
        for kind in _KINDS:
            for wheel in shared:
                m = mc_wheels[wheel]
                rows.append(_probability_row(kind, f"vehicle {vehicle} {wheel}", pem_wheels[wheel][kind], m[kind],
                                             m[f"{kind}_ci"], m[f"n_{kind}"]))
            if shared and len(shared) == len(pem_wheels) == len(mc_wheels):
                rows.append(_any_wheel_row(kind, f"vehicle {vehicle} any wheel", pem_vehicles[vehicle][kind],
                                           mc_vehicles[vehicle][kind]))
    notes.extend(f"vehicle {v}: assessed by Monte Carlo only" for v in mc_vehicles if v not in pem_vehicles)
    if len(pem_vehicles) > 1 and set(pem_vehicles) == set(mc_vehicles):
        for kind in _KINDS:
            if pem.get("train", {}).get(kind) and mc.get("train", {}).get(kind):
                rows.append(_any_wheel_row(kind, "train any wheel", pem["train"][kind], mc["train"][kind]))
    for name, p in pem.get("thresholds", {}).items():
        m = mc.get("thresholds", {}).get(name)
        if m is None:
            notes.append(f"threshold {name}: in the PEM report only")
            continue
        if p["level"] != m["level"]:
            notes.append(f"threshold {name}: levels {p['level']:g} (PEM) and {m['level']:g} (Monte Carlo) differ")
            continue
        rows.append(_probability_row("p_exceed", name, p["p_exceed"], m["p_exceed"], m["p_exceed_ci"],
                                     m["n_p_exceed"]) | {"level": float(p["level"]), "unit": p["unit"]})
        se = float(m["expected_maximum_se"])
        rows.append({
            "kind": "expected_maximum", "scope": name, "unit": p["unit"],
            "pem": float(p["expected_maximum"]), "mc": float(m["expected_maximum"]), "mc_se": se,
            "mc_ci": [float(v) for v in m["expected_maximum_ci"]],
            "z": (float(p["expected_maximum"]) - float(m["expected_maximum"])) / se if se > 0 else math.nan,
            "pem_in_ci": _inside(float(p["expected_maximum"]), m["expected_maximum_ci"]),
        })
    probabilities = [r for r in rows if r["kind"] != "expected_maximum"]
    return {
        "n_samples": mc.get("n_samples"),
        "confidence_level": mc.get("confidence_level"),
        "derailment_limit": pem["derailment_limit"],
        "unloading_limit": pem["unloading_limit"],
        "rows": rows,
        "summary": {
            "n_probabilities": len(probabilities),
            "n_pem_in_ci": sum(r["pem_in_ci"] for r in probabilities),
            "n_expected_maxima": len(rows) - len(probabilities),
            "n_expected_maxima_in_ci": sum(r["pem_in_ci"] for r in rows if r["kind"] == "expected_maximum"),
        },
        "notes": notes,
    }


def _number(value: float) -> str:
    return f"{value:.3g}" if value == 0.0 or abs(value) >= 1e-3 else f"{value:.1e}"


def comparison_lines(comparison: dict) -> list[str]:
    """A table of :func:`compare_assessments`: one line per event, PEM beside Monte Carlo."""
    c, u = comparison["derailment_limit"], comparison["unloading_limit"]
    labels = {"p_derailment": f"P(Q/P > {c:g})", "p_unloading": f"P(ΔP/P0 > {u:g})"}
    level = 100 * (comparison["confidence_level"] or 0.95)
    table = []
    for r in comparison["rows"]:
        if r["kind"] == "expected_maximum":
            event = "E[max |y|]"
            pem = _number(r["pem"])
            mc = f"{_number(r['mc'])} ± {_number(r['mc_se'])} (SE)"
            verdict = f"z = {r['z']:+.2f}"
        else:
            event = labels.get(r["kind"], f"P(|y| > {r.get('level', math.nan):.4g} {r.get('unit', '')})")
            pem = _number(r["pem"])
            mc = f"{_number(r['mc'])} [{_number(r['mc_ci'][0])}, {_number(r['mc_ci'][1])}]"
            verdict = "inside" if r["pem_in_ci"] else "OUTSIDE"
            if "pem_bounds" in r:
                pem += (f" (bounds {_number(r['pem_bounds'][0])}..{_number(r['pem_bounds'][1])}"
                        f"{'' if r['bounds_meet_ci'] else ', miss'})")
                verdict += " (independent wheels)"
        table.append((r["scope"], event, f"PEM {pem}", f"MC {mc}", verdict))
    widths = [max((len(row[i]) for row in table), default=0) for i in range(4)]
    lines = [f"PEM (Vanmarcke) against Monte Carlo ({comparison['n_samples']} samples, {level:g} % intervals):"]
    lines += ["  " + "  ".join(f"{cell:<{w}}" for cell, w in zip(row[:4], widths)) + f"  {row[4]}" for row in table]
    s = comparison["summary"]
    lines.append(f"  PEM inside the Monte Carlo interval: {s['n_pem_in_ci']} of {s['n_probabilities']} probabilities, "
                 f"{s['n_expected_maxima_in_ci']} of {s['n_expected_maxima']} expected maxima")
    lines.extend(f"  note: {note}" for note in comparison["notes"])
    return lines
