"""The lines `tbsym run` and `tbsym mc` print for an assessment report, beside the SD table.

The report is :func:`tbsym.solve.post.assessment.assess`'s dict (or one read back from
``assessment.json``); the quantities and their units are described there. Probabilities print
with two significant digits (in exponent form below 1e-3), forces as ratios to the static load.
"""

from __future__ import annotations

__all__ = ["assessment_lines"]


def _p(value: float) -> str:
    return f"{value:.2g}" if value >= 1e-3 or value == 0.0 else f"{value:.1e}"


def _ci(interval) -> str:
    return f"[{_p(interval[0])}, {_p(interval[1])}]"


def assessment_lines(report: dict) -> list[str]:
    """The lines `tbsym run` prints beside the SD table for an
    :func:`~tbsym.solve.post.assessment.assess` report."""
    if not report.get("enabled", True):
        return []
    c, u = report["derailment_limit"], report["unloading_limit"]
    span = report["time_span_s"]
    empirical = report.get("method") == "monte_carlo"
    how = (f"Monte Carlo, {report['n_samples']} samples, {100 * report['confidence_level']:g} % Wilson intervals"
           if empirical else "Vanmarcke first passage")
    lines = [f"running safety over t = {span[0]:g}–{span[1]:g} s ({how}, combined source):"]
    labels = {"p_derailment": f"P(Q/P > {c:g} during the run)", "p_unloading": f"P(ΔP/P0 > {u:g} during the run)"}

    def combined(row, where=""):
        if empirical:
            return (f"any wheel {_p(row['any_wheel'])} {_ci(row['any_wheel_ci'])} ({row['n_any_wheel']} of "
                    f"{report['n_samples']} samples); max over wheels {_p(row['max_over_wheels'])} "
                    f"{_ci(row['max_over_wheels_ci'])} ({where}{row['wheel']})")
        # the two wheels of an axle oppose (their Q are ±the axle's), so "independent" is no bound
        return (f"{_p(row['max_over_wheels'])} (max over wheels, {where}{row['wheel']}); "
                f"any wheel between that and {_p(row['union_bound'])} (union bound)")

    for vehicle, entry in report.get("vehicles", {}).items():
        if not entry["wheels"]:
            lines.append(f"  vehicle {vehicle}: no wheel–rail contact outputs in the result")
            continue
        for kind, label in labels.items():
            lines.append(f"  {label}, vehicle {vehicle}: {combined(entry[kind], 'wheel ')}")
        lines.append(
            f"  vehicle {vehicle}: max SD(Q)/P0 {entry['max_sd_Q_over_P0']['value']:.3g} "
            f"({entry['max_sd_Q_over_P0']['wheel']}), max SD(ΔP)/P0 {entry['max_sd_dP_over_P0']['value']:.3g} "
            f"({entry['max_sd_dP_over_P0']['wheel']}), max mean ΔP/P0 {entry['max_mean_dP_over_P0']['value']:.3g} "
            f"({entry['max_mean_dP_over_P0']['wheel']})"
        )
    assessed = [v for v, e in report.get("vehicles", {}).items() if e["wheels"]]
    if len(assessed) > 1:
        for kind, label in labels.items():
            lines.append(f"  {label}, train (vehicles {', '.join(assessed)}): {combined(report['train'][kind])}")
    if not report.get("vehicles"):
        lines.append("  no vehicle assessed")
    for name, row in report.get("thresholds", {}).items():
        if empirical:
            lines.append(f"  {name}: P(|y| > {row['level']:g} {row['unit']}) = {_p(row['p_exceed'])} "
                         f"{_ci(row['p_exceed_ci'])}, E[max |y|] = {row['expected_maximum']:.4g} "
                         f"± {row['expected_maximum_se']:.2g} (SE) {row['unit']}")
            continue
        lines.append(f"  {name}: P(|y| > {row['level']:g} {row['unit']}) = {_p(row['p_exceed'])}, "
                     f"E[max |y|] = {row['expected_maximum']:.4g} {row['unit']}")
    comfort = report.get("comfort", {})
    if comfort:
        lines.append("ride comfort (random part, combined source; Sperling per GB 5599-85, "
                     "grade for passenger coaches; ISO 2631-1 exposure values):")
    for point, rating in comfort.items():
        parts = []
        for direction in ("lateral", "vertical"):
            row = rating.get(direction)
            if row is None:
                continue
            text = f"{direction}: "
            if "sperling_max" in row:
                text += f"Sperling {row['sperling_max']:.2f} ({row['sperling_grade_gb5599_passenger']}), "
            text += f"a_w {row['a_w_exposure_m_s2']:.3g} m/s²"
            parts.append(text)
        if "a_v_m_s2" in rating:
            parts.append(f"a_v {rating['a_v_m_s2']:.3g} m/s² ({rating['iso2631_reaction']})")
        lines.append(f"  {point} (vehicle {rating['vehicle']}): " + "; ".join(parts))
    lines.extend(f"  note: {note}" for note in report.get("notes", []))
    return lines
