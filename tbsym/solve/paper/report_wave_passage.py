"""The report's Sect. 6.2 checks: the model's frequencies, the wave-passage table and the trends of Figs. 7–12.

A table entry of a deck acceleration that differs carries, beside the readings it depends on, the
stationary bridge-alone estimate of :mod:`tbsym.solve.paper.wave_passage_check` for the sweep's base case
(bridge and earthquake; about a second), its range over the readings of docs/model.md (Rayleigh β ×0.5…×2,
ωf/ωg 0.1…0.2, the printed β taken literally) and whether any of them reaches the paper's value.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from tbsym.solve.paper import wave_passage_check as check
from tbsym.solve.paper.paper_targets import (
    BRIDGE_LATERAL,
    BRIDGE_VERTICAL,
    ENTRY_READINGS,
    GROWTH_TOLERANCE,
    LOCOMOTIVE_LATERAL,
    LOCOMOTIVE_PEAK_WINDOW,
    LOCOMOTIVE_VERTICAL,
    PAPER_BRIDGE_LATERAL_FREQUENCIES,
    PAPER_BRIDGE_VERTICAL_FREQUENCY,
    PAPER_CASE,
    PAPER_FIG10_MODES,
    PAPER_FIG12_PEAKS,
    PAPER_LOCOMOTIVE_LATERAL_FREQUENCY,
    PAPER_WAVE_PASSAGE,
    PASSENGER_LATERAL,
    PASSENGER_VERTICAL,
    PEAK_FLOOR,
    PEAK_RELATIVE_WINDOW,
    TABLE_TOLERANCE,
    curve_difference,
    grows,
    relative_change,
    spectral_peaks,
)
from tbsym.solve.paper.report_base_case import base_case, bridge_frequencies, bridge_model, readings_in_effect
from tbsym.solve.paper.report_rows import DIFFERS, FAILS, HOLDS, MATCHES, MISSING, Row, Section, label_ve
from tbsym.solve.paper.report_studies import Study, axis_values, finite_series, has_output, max_sd_of, psd_of
from tbsym.solve.study.sweep_dataset import COMBINED
from tbsym.solve.model.vehicle import load_vehicle, natural_frequencies

def wave_table(study: Study | None) -> Section:
    """The Sect. 6.2 table: toolkit beside paper, ±10 pp."""
    rows = []
    rule = ("max_t SD(ve) / max_t SD(∞) − 1 of the combined SD (the reading of docs/paper.md §4); "
            f"matches within ±{TABLE_TOLERANCE * 100:g} percentage points. Also shown: the curve reading "
            "max_t |SD(ve) − SD(∞)| / max_t SD(∞) and the earthquake-only change.")
    for (output, ve), printed in PAPER_WAVE_PASSAGE.items():
        quantity = f"{output}, ve = {ve:g} m/s vs ∞"
        paper = f"{printed * 100:+.1f} %"
        if study is None or not has_output(study, output):
            rows.append(Row(quantity, paper, "—", MISSING, "no sweep" if study is None else "output not in the sweep"))
            continue
        ds, dim = study.dataset, study.ve
        value = relative_change(max_sd_of(study, output, **{dim: ve}), max_sd_of(study, output, **{dim: math.inf}))
        sd = ds["sd"].sel(source=COMBINED, output=output)
        times = ds["time"]
        same_time = np.array_equal(times.sel({dim: ve}).values, times.sel({dim: math.inf}).values, equal_nan=True)
        curve = curve_difference(sd.sel({dim: ve}).values, sd.sel({dim: math.inf}).values) if same_time else math.nan
        quake = math.nan
        if has_output(study, output, "earthquake"):
            quake = relative_change(max_sd_of(study, output, "earthquake", **{dim: ve}),
                                    max_sd_of(study, output, "earthquake", **{dim: math.inf}))
        gap = value - printed
        verdict = MATCHES if abs(gap) <= TABLE_TOLERANCE + 1e-12 else DIFFERS
        note = f"{gap * 100:+.1f} pp; curve reading {curve * 100:.1f} %; earthquake only {quake * 100:+.1f} %"
        values = {"paper": printed, "toolkit": value, "curve_reading": curve, "earthquake_only": quake}
        if verdict == DIFFERS:
            effect = readings_in_effect(ds.attrs["base_toml"])
            note += "; readings it depends on (values here): " + ", ".join(
                f"{r} = {effect[r]}" for r in ENTRY_READINGS[output.partition('.')[0]])
            check = stationary_check(ds.attrs["base_toml"], output, float(ve), printed)
            if check is not None:
                estimate = check["estimate"]
                note += (f"; {check['note']}. This sweep's value lies {abs(value - estimate) * 100:.1f} pp from "
                         f"the estimate (train, modulation, max over time), the paper's "
                         f"{abs(printed - estimate) * 100:.1f} pp")
                values["stationary"] = {k: v for k, v in check.items() if k != "note"}
        rows.append(Row(quantity, paper, f"{value * 100:+.1f} %", verdict, note, values))
    return Section("Sect. 6.2 — wave-passage table", "wave_table", study, rows, rule=rule)



def _percent(fraction: float) -> str:
    return f"{fraction * 100:+.1f} %"


@functools.lru_cache(maxsize=16)
def stationary_check(base_toml: str, output: str, velocity: float, printed: float) -> dict | None:
    """The stationary bridge-alone estimate of a deck-acceleration table entry (module
    :mod:`tbsym.solve.paper.wave_passage_check`) under the base case's bridge and earthquake, its range
    over the readings of docs/model.md, and whether any reading reaches ``printed`` (a fraction) within
    the table's tolerance; None for a vehicle output. Keys: estimate, low, high, literal
    (fractions), closest (label), readings_reaching (labels within tolerance of ``printed``),
    beta_reaching (s or None: the β at which the estimate equals ``printed``), zeta_reaching (–,
    the first mode's damping ratio there), note (the sentences for the report)."""
    case = base_case(base_toml)
    point, _, measure = output.partition(".")
    direction, _, quantity = measure.partition("_")
    where = case.points.get(point, {})
    if "x" not in where or direction not in check.FOUNDATION_COLUMN or quantity not in check.QUANTITY_POWER:
        return None
    bridge = bridge_model(base_toml)
    x = float(where["x"])
    _, spectrum, sensitivity = check.case_wave_passage_check(case, x, direction, [velocity], bridge=bridge,
                                                             quantity=quantity)
    estimate, low, high = sensitivity.base[velocity], sensitivity.low[velocity], sensitivity.high[velocity]
    literal = sensitivity.literal[velocity]
    label, closest = sensitivity.closest(velocity, printed)
    reached = [name for name, change in sensitivity.variants.items()
               if abs(change[velocity] - printed) <= TABLE_TOLERANCE + 1e-12]
    literal_reaches = abs(literal - printed) <= TABLE_TOLERANCE + 1e-12
    beta = check.damping_reaching(bridge, spectrum, x, direction, velocity, printed, case.earthquake.band,
                                  quantity=quantity)
    zeta = check.first_mode_damping_ratio(bridge, direction, beta) if beta is not None else math.nan
    scales = check.DAMPING_SCALES
    ratios = check.FILTER_RATIOS
    note = (f"stationary bridge-alone estimate (tbsym.solve.paper.wave_passage_check: the bridge's modes and "
            f"quasi-static field under stationary Clough–Penzien wave passage; no train, no modulation, no "
            f"time stepping): {_percent(estimate)}; over the readings β ×{min(scales):g}…×{max(scales):g} and "
            f"ωf/ωg {min(ratios):g}…{max(ratios):g}: {_percent(low)} … {_percent(high)}; the printed "
            f"β = {check.PRINTED_BETA:g} s taken literally: {_percent(literal)}. ")
    if abs(estimate - printed) <= TABLE_TOLERANCE + 1e-12:
        note += (f"With the readings in effect the estimate is within ±{TABLE_TOLERANCE * 100:g} pp of the "
                 f"paper's {_percent(printed)}: the difference lies in what the estimate leaves out (the train, "
                 "the modulation, the max over time), not in the bridge or a reading")
    elif reached or literal_reaches:
        names = reached + ([f"β = {check.PRINTED_BETA:g} s"] if literal_reaches else [])
        note += (f"The docs/model.md reading(s) {', '.join(names)} bring the estimate within "
                 f"±{TABLE_TOLERANCE * 100:g} pp of the paper's {_percent(printed)}: re-run the sweep with them")
    else:
        note += (f"No docs/model.md reading brings the estimate within ±{TABLE_TOLERANCE * 100:g} pp of the paper's "
                 f"{_percent(printed)} (closest {_percent(closest)}, {label}); the lateral–vertical coherence "
                 "and the off-bridge ground do not enter a one-direction deck response of the bridge alone, so "
                 "the value is set by the bridge's modes and the wave-passage phases")
        if beta is not None:
            note += (f"; the estimate reaches {_percent(printed)} only at β ≈ {beta:.3g} s (first {direction} "
                     f"mode damped {zeta * 100:.1f} %), outside the readings")
    values = {"estimate": estimate, "low": low, "high": high, "literal": literal, "closest": label,
              "readings_reaching": reached + (["literal β"] if literal_reaches else []),
              "beta_reaching": beta, "zeta_reaching": zeta}
    return values | {"note": note}


def model_facts(study: Study | None) -> Section:
    """The frequencies the trends refer to, from the base case's bridge and locomotive."""
    base_toml = study.dataset.attrs["base_toml"] if study is not None else PAPER_CASE.read_text(encoding="utf-8")
    case = base_case(base_toml)
    lateral = bridge_frequencies(base_toml, "lateral")
    vertical = bridge_frequencies(base_toml, "vertical")
    rows = []
    for order, printed in PAPER_BRIDGE_LATERAL_FREQUENCIES.items():
        mine = float(lateral[order - 1]) if len(lateral) >= order else math.nan
        rows.append(_frequency_row(f"bridge, lateral mode {order} (rad/s)", printed, mine))
    rows.append(_frequency_row("bridge, vertical mode 1 (rad/s)", PAPER_BRIDGE_VERTICAL_FREQUENCY,
                               float(vertical[0]) if vertical.size else math.nan))
    locomotive = next((v for v in case.vehicles if Path(v).stem == "locomotive" or v == "locomotive"), None)
    if locomotive is not None:
        lowest = float(natural_frequencies(load_vehicle(locomotive))[0])
        rows.append(_frequency_row("locomotive, lowest natural frequency, wheelsets held (rad/s)",
                                   PAPER_LOCOMOTIVE_LATERAL_FREQUENCY, lowest, tolerance=0.05))
    return Section("Model facts (from the base case the trends use)", "facts", study, rows,
                   rule="matches within 0.5 % (the locomotive: 0.05 rad/s, the paper prints two digits)")


def _frequency_row(quantity: str, printed: float, mine: float, tolerance: float | None = None) -> Row:
    if not math.isfinite(mine):
        return Row(quantity, f"{printed:g}", "—", MISSING, "the model has fewer modes")
    close = abs(mine - printed) <= (tolerance if tolerance is not None else 0.005 * printed)
    return Row(quantity, f"{printed:g}", f"{mine:.2f}", MATCHES if close else DIFFERS, values={"paper": printed,
               "toolkit": mine})


def wave_trends(table: Study | None, trend: Study | None) -> Section:
    """The trends of Sect. 6.2 (Figs. 7–12)."""
    rows: list[Row] = []
    rows.append(_bridge_more_than_locomotive(table))
    rows += _fig9(table)
    rows += _fig10(table)
    rows += _fig11(trend)
    rows += _fig12(trend)
    rule = (f"PSD peak: local maximum ≥ {PEAK_FLOOR:.0%} of the curve's largest value, 'at' a frequency within "
            f"{PEAK_RELATIVE_WINDOW:.0%} (the locomotive: {LOCOMOTIVE_PEAK_WINDOW} rad/s); PSDs at each case's "
            f"psd_at_time; 'grows': no drop larger than {GROWTH_TOLERANCE:.0%} of the maximum between neighbours")
    return Section("Sect. 6.2 — trends (Figs. 7–12)", "wave_trends", table or trend, rows, rule=rule)


def _bridge_more_than_locomotive(study: Study | None) -> Row:
    quantity = "wave passage changes the bridge's SDs more than the locomotive's"
    paper = "bridge −32 … −39 % vs locomotive −5 … −19 % (ve = 600)"
    needed = (LOCOMOTIVE_LATERAL, LOCOMOTIVE_VERTICAL, BRIDGE_LATERAL, BRIDGE_VERTICAL)
    if study is None or not all(has_output(study, o) for o in needed):
        return Row(quantity, paper, "—", MISSING)
    changes = {}
    for ve in (600.0, 1800.0):
        changes[ve] = {o: abs(relative_change(max_sd_of(study, o, **{study.ve: ve}),
                                              max_sd_of(study, o, **{study.ve: math.inf}))) for o in needed}
    holds = all(min(c[BRIDGE_LATERAL], c[BRIDGE_VERTICAL]) > max(c[LOCOMOTIVE_LATERAL], c[LOCOMOTIVE_VERTICAL])
                for c in changes.values())
    text = "; ".join(
        f"ve = {ve:g}: bridge {c[BRIDGE_LATERAL]:.1%}, {c[BRIDGE_VERTICAL]:.1%} vs locomotive "
        f"{c[LOCOMOTIVE_LATERAL]:.1%}, {c[LOCOMOTIVE_VERTICAL]:.1%}" for ve, c in changes.items())
    return Row(quantity, paper, text, HOLDS if holds else FAILS, "|max SD change| against ∞, lateral and vertical "
               "acceleration; holds when both bridge changes exceed both locomotive changes at 600 and 1800 m/s",
               {str(k): v for k, v in changes.items()})


def _fig9(study: Study | None) -> list[Row]:
    first_q = "Fig. 9: first peak of the locomotive's lateral-acceleration PSD at 3.6 rad/s for every ve"
    second_q = "Fig. 9: its second peak moves with ve and sits at a peak of the bridge midpoint's PSD"
    if study is None or not has_output(study, LOCOMOTIVE_LATERAL):
        return [Row(first_q, "3.6 rad/s", "—", MISSING), Row(second_q, "moves; coincides", "—", MISSING)]
    firsts, seconds, coincide, texts = {}, {}, {}, []
    for ve in axis_values(study, study.ve):
        omega, psd, at = psd_of(study, LOCOMOTIVE_LATERAL, ve)
        peaks = spectral_peaks(omega, psd)
        firsts[ve] = float(peaks[0]) if peaks.size else math.nan
        seconds[ve] = float(peaks[1]) if peaks.size > 1 else math.nan
        if has_output(study, BRIDGE_LATERAL) and math.isfinite(seconds[ve]):
            bridge_peaks = spectral_peaks(*psd_of(study, BRIDGE_LATERAL, ve)[:2])
            coincide[ve] = bool(bridge_peaks.size) and bool(
                np.min(np.abs(bridge_peaks - seconds[ve])) <= PEAK_RELATIVE_WINDOW * seconds[ve])
        texts.append(f"ve = {label_ve(ve)}: {firsts[ve]:.2f}, {seconds[ve]:.2f} rad/s (t = {at:.3g} s)")
    first_ok = all(abs(f - PAPER_LOCOMOTIVE_LATERAL_FREQUENCY) <= LOCOMOTIVE_PEAK_WINDOW for f in firsts.values())
    finite = [s for s in seconds.values() if math.isfinite(s)]
    moves = len(finite) >= 2 and (max(finite) - min(finite)) > PEAK_RELATIVE_WINDOW * min(finite)
    second_ok = moves and len(coincide) == len(seconds) and all(coincide.values())
    return [
        Row(first_q, "3.6 rad/s", "; ".join(t.split(",")[0] + " rad/s" for t in texts),
            HOLDS if first_ok else FAILS, values={"first_peaks": {str(k): v for k, v in firsts.items()}}),
        Row(second_q, "moves with ve; coincides", "; ".join(texts), HOLDS if second_ok else FAILS,
            f"moves: {'yes' if moves else 'no'}; at a bridge midpoint PSD peak: "
            + ", ".join(f"{label_ve(k)} {'yes' if v else 'no'}" for k, v in coincide.items()),
            {"second_peaks": {str(k): v for k, v in seconds.items()}}),
    ]


def _fig10(study: Study | None) -> list[Row]:
    quantity = "Fig. 10: bridge midpoint lateral-acceleration PSD peaks at the lateral bridge modes"
    paper = "ve = 600: 1st, 3rd, 5th; 1200 and 1800: 1st, 3rd; ∞: 1st alone"
    lowered_q = "Fig. 10: wave passage lowers the PSD peak"
    if study is None or not has_output(study, BRIDGE_LATERAL):
        return [Row(quantity, paper, "—", MISSING), Row(lowered_q, "peak(∞) above peak(600)", "—", MISSING)]
    modes = bridge_frequencies(study.dataset.attrs["base_toml"], "lateral")
    found, texts, ok = {}, [], True
    for ve in axis_values(study, study.ve):
        omega, psd, _ = psd_of(study, BRIDGE_LATERAL, ve)
        peaks = spectral_peaks(omega, psd)
        orders = {order + 1 for order, w in enumerate(modes)
                  if peaks.size and np.min(np.abs(peaks - w)) <= PEAK_RELATIVE_WINDOW * w}
        found[ve] = sorted(orders)
        texts.append(f"ve = {label_ve(ve)}: modes {', '.join(map(str, sorted(orders))) or 'none'} "
                     f"(peaks {', '.join(f'{p:.1f}' for p in peaks)} rad/s)")
        expected = PAPER_FIG10_MODES.get(ve)
        if expected is not None:
            ok &= orders == expected if math.isinf(ve) else expected <= orders
    peak = {ve: float(np.nanmax(psd_of(study, BRIDGE_LATERAL, ve)[1])) for ve in (600.0, math.inf)}
    return [
        Row(quantity, paper, "; ".join(texts), HOLDS if ok else FAILS,
            f"lateral modes of this bridge: {', '.join(f'{w:.2f}' for w in modes)} rad/s; holds when each printed "
            "set is among the peaks (∞: exactly the 1st)", {"modes": {str(k): v for k, v in found.items()}}),
        Row(lowered_q, "peak(∞) above peak(600)", f"peak(600) = {peak[600.0]:.3g}, peak(∞) = {peak[math.inf]:.3g}",
            HOLDS if peak[math.inf] > peak[600.0] else FAILS, values={str(k): v for k, v in peak.items()}),
    ]


def _fig11(study: Study | None) -> list[Row]:
    rows = []
    for output in (LOCOMOTIVE_LATERAL, LOCOMOTIVE_VERTICAL, PASSENGER_LATERAL, PASSENGER_VERTICAL):
        quantity = f"Fig. 11: max SD of {output} grows gradually with ve"
        if study is None or not has_output(study, output):
            rows.append(Row(quantity, "grows", "—", MISSING, "" if study is None else "output not in the sweep"))
            continue
        x, y = finite_series(study, study.ve, output)
        rows.append(Row(quantity, "grows", _series_text(x, y, "ve (m/s)"), HOLDS if grows(x, y) else FAILS,
                        values={"ve": x.tolist(), "max_sd": y.tolist()}))
    return rows


def _fig12(study: Study | None) -> list[Row]:
    rows = []
    for output, printed in PAPER_FIG12_PEAKS.items():
        quantity = f"Fig. 12: max SD of {output} peaks at ve = {printed:g} m/s"
        if study is None or not has_output(study, output):
            rows.append(Row(quantity, f"peak at {printed:g} m/s", "—", MISSING))
            continue
        x, y = finite_series(study, study.ve, output)
        at = float(x[int(np.argmax(y))])
        note = "" if np.any(x == printed) else f"the sweep has no case at {printed:g} m/s"
        rows.append(Row(quantity, f"peak at {printed:g} m/s", f"peak at {at:g} m/s; " + _series_text(x, y, "ve (m/s)"),
                        HOLDS if at == printed else FAILS, note, {"ve": x.tolist(), "max_sd": y.tolist()}))
    return rows


def _series_text(x, y, label: str) -> str:
    return f"{label} → max SD: " + ", ".join(f"{a:g}: {b:.3g}" for a, b in sorted(zip(x, y)))
