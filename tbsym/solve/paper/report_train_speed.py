"""The report's Sect. 6.3 checks (train speed, Figs. 13–14) and the paper's conclusions 2–3 drawn from the rows.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np

from tbsym.solve.paper.paper_targets import (
    ALIKE_CORRELATION,
    BARELY_RATIO,
    BRIDGE_LATERAL,
    BRIDGE_VERTICAL,
    LOCOMOTIVE_LATERAL,
    LOCOMOTIVE_VERTICAL,
    MONOTONE_RANK,
    PAPER_FIG14_DIP,
    PASSENGER_LATERAL,
    PASSENGER_VERTICAL,
    QUICK_GROWTH,
    grows,
    relative_range,
    spearman,
)
from tbsym.solve.paper.report_rows import FAILS, HOLDS, MISSING, Row, Section, label_ve
from tbsym.solve.paper.report_studies import VE_PATH, Study, axis_values, has_output, speeds_kmh
from tbsym.solve.study.sweep_dataset import COMBINED, sweep_axes

def speed_trends(by_sources: Study | None, by_ve: Study | None) -> Section:
    """The trends of Sect. 6.3 (Figs. 13–14) and the speed half of conclusion 3."""
    rows = _fig13(by_sources) + _fig14(by_ve)
    rule = (f"'barely varies': relative range below {BARELY_RATIO} times the others'; 'alike': Pearson "
            f"correlation ≥ {ALIKE_CORRELATION}; 'grows quickly': max/min ≥ {QUICK_GROWTH}; 'almost monotonically': "
            f"Spearman ≥ {MONOTONE_RANK}; a dip: a drop between neighbouring speeds within {PAPER_FIG14_DIP[0]:g}–"
            f"{PAPER_FIG14_DIP[1]:g} km/h")
    return Section("Sect. 6.3 — train speed (Figs. 13–14)", "speed", by_sources or by_ve, rows, rule=rule)



def _fig13(study: Study | None) -> list[Row]:
    rows = []
    for output in (LOCOMOTIVE_LATERAL, BRIDGE_VERTICAL):
        quantity = (f"Fig. 13: {output}: 'irregularity' and 'both' vary strongly with speed and alike; "
                    "'earthquake' barely varies")
        paper = "strong, alike; barely"
        if study is None or not has_output(study, output):
            rows.append(Row(quantity, paper, "—", MISSING))
            continue
        ds = study.dataset
        cases = {str(v): v for v in ds[study.sources].values}
        needed = {"earthquake": "earthquake", "irregularity": "irregularity", "both": "earthquake+irregularity"}
        if not all(label in cases for label in needed.values()):
            rows.append(Row(quantity, paper, "—", MISSING, f"the sources axis has {', '.join(cases)}"))
            continue
        speeds = speeds_kmh(study)
        curves = {name: ds["max_sd"].sel(source=COMBINED, output=output, **{study.sources: label}).values
                  for name, label in needed.items()}
        ranges = {name: relative_range(y) for name, y in curves.items()}
        alike = float(np.corrcoef(curves["irregularity"], curves["both"])[0, 1])
        holds = (ranges["earthquake"] < BARELY_RATIO * min(ranges["irregularity"], ranges["both"])
                 and alike >= ALIKE_CORRELATION)
        text = (f"relative range over {speeds.min():g}–{speeds.max():g} km/h: earthquake {ranges['earthquake']:.2f}, "
                f"irregularity {ranges['irregularity']:.2f}, both {ranges['both']:.2f}; correlation "
                f"irregularity–both {alike:.3f}")
        rows.append(Row(quantity, paper, text, HOLDS if holds else FAILS, _ve_note(study),
                        {"speed_kmh": speeds.tolist(), **{k: v.tolist() for k, v in curves.items()}}))
    return rows


def _ve_note(study: Study) -> str:
    axes = sweep_axes(study.dataset)
    if VE_PATH in axes.values():
        return ""
    base = tomllib.loads(study.dataset.attrs["base_toml"])
    ve = base.get("excitation", {}).get("earthquake", {}).get("apparent_velocity", 1000.0)
    return f"at ve = {ve} m/s (the paper: 600)"


def _fig14(study: Study | None) -> list[Row]:
    rows = []
    checks = (
        (PASSENGER_LATERAL, "grows quickly"), (PASSENGER_VERTICAL, "grows quickly"),
        (BRIDGE_LATERAL, "grows almost monotonically, little"), (BRIDGE_VERTICAL, "grows almost monotonically, little"),
        (LOCOMOTIVE_LATERAL, f"not always growing; dips between {PAPER_FIG14_DIP[0]:g} and {PAPER_FIG14_DIP[1]:g} km/h"),
        (LOCOMOTIVE_VERTICAL, f"not always growing; dips between {PAPER_FIG14_DIP[0]:g} and {PAPER_FIG14_DIP[1]:g} km/h"),
    )
    passenger_growth = {}
    for output, paper in checks:
        quantity = f"Fig. 14: max SD of {output} against speed, ve = 600, 1800, ∞"
        if study is None or not has_output(study, output):
            rows.append(Row(quantity, paper, "—", MISSING, "" if study is None else "output not in the sweep"))
            continue
        speeds = speeds_kmh(study)
        texts, verdicts, values = [], [], {}
        for ve in axis_values(study, study.ve):
            y = study.dataset["max_sd"].sel(source=COMBINED, output=output, **{study.ve: ve}).values
            order = np.argsort(speeds)
            s, y = speeds[order], y[order]
            growth = float(np.max(y) / np.min(y))
            rank = spearman(s, y)
            values[str(ve)] = y.tolist()
            if output.startswith("passenger"):
                passenger_growth.setdefault(ve, []).append(growth)
                ok = rank >= MONOTONE_RANK and growth >= QUICK_GROWTH
                texts.append(f"ve = {label_ve(ve)}: ×{growth:.2f}, Spearman {rank:.2f}")
            elif output.startswith("bridge"):
                reference = min(passenger_growth.get(ve, [math.inf]))
                ok = rank >= MONOTONE_RANK and growth < reference
                texts.append(f"ve = {label_ve(ve)}: ×{growth:.2f}, Spearman {rank:.2f}")
            else:
                drops = [(a, b) for a, b, ya, yb in zip(s[:-1], s[1:], y[:-1], y[1:])
                         if yb < ya and a >= PAPER_FIG14_DIP[0] - 1e-9 and b <= PAPER_FIG14_DIP[1] + 1e-9]
                ok = not grows(s, y, 0.0) and bool(drops)
                texts.append(f"ve = {label_ve(ve)}: drops at "
                             + (", ".join(f"{a:g}→{b:g}" for a, b, ya, yb in zip(s[:-1], s[1:], y[:-1], y[1:]) if yb < ya)
                                or "none") + " km/h")
            verdicts.append(ok)
        rows.append(Row(quantity, paper, "; ".join(texts), HOLDS if all(verdicts) else FAILS,
                        values={"speed_kmh": np.sort(speeds).tolist(), "max_sd": values}))
    return rows


def conclusions(sections: dict[str, Section]) -> Section:
    """Conclusions 2 and 3 of the paper, from the rows they rest on."""
    table = sections["wave_table"].rows
    computed = [row for row in table if row.verdict != MISSING]
    rows = []
    if computed:
        changes = [abs(row.values["toolkit"]) for row in computed]
        marked = min(changes) > 0.01
        rows.append(Row("2. wave passage matters (every table entry changes)", "−2.0 … −38.9 %",
                        f"|change| {min(changes):.1%} … {max(changes):.1%}", HOLDS if marked else FAILS,
                        "holds when every computed entry changes by more than 1 %"))
    else:
        rows.append(Row("2. wave passage matters", "−2.0 … −38.9 %", "—", MISSING))
    fig13 = [row for row in sections["speed"].rows if row.quantity.startswith("Fig. 13")]
    if fig13 and all(row.verdict != MISSING for row in fig13):
        verdict = HOLDS if all(row.verdict == HOLDS for row in fig13) else FAILS
        rows.append(Row("3. speed matters little for earthquake-induced, much for irregularity-induced responses",
                        "yes", "see Fig. 13 rows", verdict))
    else:
        rows.append(Row("3. speed matters little for earthquake-induced responses", "yes", "—", MISSING))
    return Section("Conclusions the paper draws (2, 3)", "conclusions", None, rows)
