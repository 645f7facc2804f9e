"""The documented example beyond the paper (issue 9): uniform, wave-passage and incoherent ground
motion with soft soil under two piers, side by side, PEM against Monte Carlo.

The three cases are `tbsym/data/cases/beyond_{uniform,wave_passage,incoherent}.toml`: the Sect. 6.1
train and bridge with both excitations, the earthquake scaled to the paper's design PGA of
0.15 g, and the leading locomotive's eight wheels assessed. For each case this runs PEM (`tbsym
run`) and a seeded Monte Carlo ensemble (`tbsym mc`) and writes one Markdown page: the SDs, the
derailment-coefficient and wheel-unloading exceedance probabilities (PEM: Vanmarcke's first
passage; Monte Carlo: the fraction of samples, 95 % Wilson interval), the number of pseudo
excitations, and the wall times.

At the standard limits (Q/P 0.8, ΔP/P0 0.6) the probabilities are small where the ground motion
is not uniform, beyond what a Monte Carlo ensemble of this size resolves; every case is therefore
also assessed at a check level (``--check-limits``, default Q/P 0.5, ΔP/P0 0.3) where they are
not, which is where PEM and Monte Carlo can be told apart.

Run: ``python bench/beyond_table.py [--samples N] [--seed S] [--check-limits C U] [--out
docs/beyond.md] [--keep DIR [--reuse]]`` (``--reuse``: rewrite the page from the results kept by
an earlier run) (about 4 min per 1000 samples per case and limit pair on this
machine, plus 1–3 min of PEM). Prints the page's path; asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from tbsym.solve.post.assessment import assess
from tbsym.solve.post.assessment_compare import compare_assessments
from tbsym.solve.config.case import load_case
from tbsym.solve.methods.montecarlo import run_mc_case
from tbsym.solve.io.results import read_results, to_dataset, write_results
from tbsym.solve.methods.runner import run_pem_case

CASES_DIR = Path(__file__).resolve().parents[1] / "tbsym" / "data" / "cases"
CASES = {
    "uniform": "beyond_uniform.toml",
    "wave passage, ve = 600 m/s": "beyond_wave_passage.toml",
    "incoherent (Harichandran–Vanmarcke) + soft soil under piers 3, 4": "beyond_incoherent.toml",
}


def run_case(path: Path, samples: int, seed: int, keep: Path, limits=None) -> dict:
    case = _case(path, limits)
    start = time.perf_counter()
    pem = run_pem_case(case)
    pem_wall = time.perf_counter() - start
    pem_data = to_dataset(pem)
    start = time.perf_counter()
    mc = run_mc_case(case, samples, seed)
    mc_wall = time.perf_counter() - start
    mc_data = to_dataset(mc)
    tag = "" if limits is None else "_check"
    write_results(pem, keep / (path.stem + tag) / "pem")
    write_results(mc, keep / (path.stem + tag) / "mc")
    return summarise(case, pem_data, mc_data, pem_wall, mc_wall)


def reload_case(path: Path, keep: Path, limits=None) -> dict:
    """The same summary from the result directories of an earlier run kept under ``keep``."""
    case = _case(path, limits)
    tag = "" if limits is None else "_check"
    pem_data = read_results(keep / (path.stem + tag) / "pem")
    mc_data = read_results(keep / (path.stem + tag) / "mc")
    return summarise(case, pem_data, mc_data, float(pem_data.attrs["wall_time_s"]), float(mc_data.attrs["wall_time_s"]))


def _case(path: Path, limits):
    case = load_case(path)
    if limits is not None:
        c, u = limits
        case = dataclasses.replace(case, assessment=dataclasses.replace(
            case.assessment, derailment_limit=c, unloading_limit=u))
    return case


def summarise(case, pem_data, mc_data, pem_wall: float, mc_wall: float) -> dict:
    pem_report = assess(pem_data, case.assessment, case.points)
    mc_report = assess(mc_data, case.assessment, case.points)
    return {
        "case": case, "pem": pem_data, "mc": mc_data, "pem_report": pem_report, "mc_report": mc_report,
        "comparison": compare_assessments(pem_report, mc_report), "pem_wall": pem_wall, "mc_wall": mc_wall,
        "columns": int(pem_data.attrs["n_columns"]),
    }


def _p(value: float) -> str:
    return "0" if value == 0 else (f"{value:.2g}" if value >= 1e-3 else f"{value:.1e}")


def _ci(interval) -> str:
    return f"[{_p(interval[0])}, {_p(interval[1])}]"


def safety_table(results: dict, title: str, samples: int) -> list[str]:
    first = results[next(iter(results))]
    c, u = first["pem_report"]["derailment_limit"], first["pem_report"]["unloading_limit"]
    lines = [
        "", f"## Running safety of the leading locomotive's eight wheels, {title} (Q/P {c:g}, ΔP/P0 {u:g})", "",
        "Probability that the event happens at least once during the crossing. PEM: Vanmarcke's "
        "first passage of the Gaussian response with its mean (`tbsym.solve.post.extremes`); 'any wheel' "
        "is bracketed by the largest wheel probability and the union bound, because the two wheels of "
        f"an axle carry opposite lateral forces. Monte Carlo: fraction of {samples} samples, 95 % Wilson "
        "interval.", "",
        "| ground motion | event | PEM, largest wheel | PEM, any wheel (bracket) | Monte Carlo, any wheel | "
        "Monte Carlo, that wheel | PEM / MC, that wheel | wheels with PEM inside the MC interval |",
        "|---|---|---|---|---|---|---|---|",
    ]
    labels = {"p_derailment": f"Q/P > {c:g}", "p_unloading": f"ΔP/P0 > {u:g}"}
    for name, r in results.items():
        for kind, label in labels.items():
            pem_vehicle = r["pem_report"]["vehicles"]["1"][kind]
            mc_vehicle = r["mc_report"]["vehicles"]["1"][kind]
            wheel = pem_vehicle["wheel"]
            mc_wheel = r["mc_report"]["vehicles"]["1"]["wheels"][wheel]
            rows = [row for row in r["comparison"]["rows"]
                    if row["kind"] == kind and row["scope"].startswith("vehicle 1 w")]
            inside = sum(row["pem_in_ci"] for row in rows)
            lines.append(
                f"| {name} | {label} | {_p(pem_vehicle['max_over_wheels'])} ({wheel}) | "
                f"{_p(pem_vehicle['max_over_wheels'])} … {_p(pem_vehicle['union_bound'])} | "
                f"{_p(mc_vehicle['any_wheel'])} {_ci(mc_vehicle['any_wheel_ci'])} | "
                f"{_p(mc_wheel[kind])} {_ci(mc_wheel[kind + '_ci'])} | {_ratio(pem_vehicle['max_over_wheels'], mc_wheel[kind])} | "
                f"{inside} of {len(rows)} |")
    wheel_rows = [row for r in results.values() for row in r["comparison"]["rows"] if row["scope"].startswith("vehicle 1 w")]
    ratios = [row["pem"] / row["mc"] for row in wheel_rows if row["mc"] > 0]
    lines += ["", f"Over all wheel events of this table PEM lies inside the Monte Carlo 95 % interval in "
              f"{sum(row['pem_in_ci'] for row in wheel_rows)} of {len(wheel_rows)}"
              + (f"; where Monte Carlo saw the event, PEM / MC ranges from {min(ratios):.2f} to {max(ratios):.2f} "
                 f"(median {np.median(ratios):.2f})." if ratios else ".")]
    return lines


def page(results: dict, checks: dict, samples: int, seed: int) -> str:
    names = list(results)
    first = results[names[0]]
    outputs = list(first["case"].outputs)
    lines = [
        "# Beyond the paper: incoherent ground motion, soft soil, running safety",
        "",
        "Generated by `python bench/beyond_table.py "
        f"--samples {samples} --seed {seed}`; every number below is computed by that command.",
        "",
        "The paper's bridge and train (Sect. 6.1: China-Star train at 180 km/h, seven-span bridge, "
        "earthquake and high track irregularities, lateral–vertical coherence 0.6) with the earthquake "
        "scaled to the paper's design PGA of 0.15 g, under three ground motions: uniform (ve = ∞); "
        "wave passage at ve = 600 m/s, fully coherent; and the same wave passage with loss of "
        "coherence (Harichandran–Vanmarcke 1986) and soft soil (ωg = 5 rad/s, ζg = 0.2) under the two "
        "central piers. Case files: " + ", ".join(f"`tbsym/data/cases/{CASES[n]}`" for n in names) + ".",
        "",
        "## Cost",
        "",
        "| ground motion | pseudo excitations (PEM columns) | PEM wall time | Monte Carlo wall time |",
        "|---|---|---|---|",
    ]
    for name in names:
        r = results[name]
        lines.append(f"| {name} | {r['columns']} | {r['pem_wall']:.0f} s | {r['mc_wall']:.0f} s "
                     f"({samples} samples) |")
    lines += ["", "## Maximum SD over the crossing (PEM, combined source; Monte Carlo / PEM in brackets)", "",
              "| output | unit | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for output in outputs:
        unit = str(first["pem"]["unit"].sel(output=output).values)
        cells = []
        for name in names:
            r = results[name]
            pem_sd = float(r["pem"]["max_sd"].sel(source="combined", output=output))
            mc_sd = float(r["mc"]["max_sd"].sel(source="combined", output=output))
            cells.append(f"{pem_sd:.4g} ({mc_sd / pem_sd:.3f})")
        lines.append(f"| {output} | {unit} | " + " | ".join(cells) + " |")
    for title, set_ in (("at the standard limits", results), ("at the check level", checks)):
        lines += safety_table(set_, title, samples)
    lines += ["", "## Derailment-coefficient and unloading statistics (PEM)", "",
              "| ground motion | max SD(Q)/P0 | max SD(ΔP)/P0 |", "|---|---|---|"]
    for name in names:
        stats = results[name]["pem_report"]["vehicles"]["1"]
        q = stats.get("max_sd_Q_over_P0", {})
        p = stats.get("max_sd_dP_over_P0", {})
        lines.append(f"| {name} | {_stat(q)} | {_stat(p)} |")
    lines += ["", "Reading the tables: with a 95 % interval about one event in twenty falls outside by chance, "
              "and the eight wheels of one vehicle are correlated. A count of a few samples (the rare events "
              "at the standard limits) bounds the probability only loosely. Vanmarcke's first passage is an "
              "approximation whose error depends on the barrier level and the bandwidth of the response "
              "(`tbsym.solve.post.extremes`); the check level, where the probabilities are large, is where it "
              "shows.", ""]
    lines += ["", "Readings: as the Sect. 6.1 case (docs/model.md); the wheel forces are the contact reactions of the "
              "derivation split over the two contact points (README, 'Wheel–rail forces'); the limits "
              "0.8 and 0.6 are configurable defaults whose sources `tbsym.solve.model.assessment_spec` names.", ""]
    return "\n".join(lines)


def _ratio(pem: float, mc: float) -> str:
    return f"{pem / mc:.2f}" if mc > 0 else "—"


def _stat(entry) -> str:
    if isinstance(entry, dict) and "value" in entry:
        return f"{entry['value']:.3g} ({entry.get('wheel', '')})"
    if isinstance(entry, (int, float)):
        return f"{entry:.3g}"
    return str(entry)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--check-limits", nargs=2, type=float, default=(0.5, 0.3), metavar=("C", "U"),
                        help="derailment and unloading limits of the check level (default 0.5 0.3)")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "beyond.md"))
    parser.add_argument("--keep", default=None, metavar="DIR", help="keep the result directories under DIR")
    parser.add_argument("--reuse", action="store_true", help="write the page from the results kept under --keep")
    args = parser.parse_args()
    keep = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="beyond-"))
    results, checks = {}, {}
    for name, file in CASES.items():
        if args.reuse:
            results[name] = reload_case(CASES_DIR / file, keep)
            checks[name] = reload_case(CASES_DIR / file, keep, tuple(args.check_limits))
            continue
        results[name] = run_case(CASES_DIR / file, args.samples, args.seed, keep)
        checks[name] = run_case(CASES_DIR / file, args.samples, args.seed, keep, tuple(args.check_limits))
        print(f"{name}: PEM {results[name]['pem_wall']:.0f} s, Monte Carlo {results[name]['mc_wall']:.0f} s", flush=True)
    samples, seed = args.samples, args.seed
    if args.reuse:  # the ensemble the kept results were made with
        kept = next(iter(results.values()))["mc"].attrs
        samples, seed = int(kept["n_samples"]), int(kept["seed"])
    Path(args.out).write_text(page(results, checks, samples, seed), encoding="utf-8")
    print(f"wrote {args.out}")
    if not args.keep:
        shutil.rmtree(keep, ignore_errors=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
