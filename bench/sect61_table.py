"""The Sect. 6.1 table: PEM against Monte Carlo with 50, 500 and 5000 samples, written to docs/sect61.md.

For the default case (``tbsym/data/cases/sect61.toml``: ve = 1000 m/s, 180 km/h, no lateral–
vertical cross-PSD, earthquake and high track irregularities together) it

1. runs PEM (or reads an earlier ``tbsym run`` result with ``--pem DIR``) and writes it to
   ``OUT/pem``;
2. runs one Monte Carlo analysis of max(--samples) samples (seed ``--seed``) whose first 50 and 500
   samples give the smaller ensembles (the same samples an N-sample run draws), writing each to
   ``OUT/mc_N`` as soon as it is complete;
3. compares every MC result with PEM as ``tbsym compare OUT/mc_N OUT/pem`` does (combined source,
   curve difference ``max_t |SD_MC − SD_PEM| / max_t SD_PEM``, the reading of docs/paper.md §1) and
   writes the table, next to the paper's numbers, to ``docs/sect61.md`` — after each ensemble, so a
   run stopped early leaves the rows it finished.

Run (about an hour on this 2-core machine, most of it the 5000 samples):

    python bench/sect61_table.py --out results/sect61

Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

from tbsym.solve.methods import montecarlo as mc
from tbsym.solve.methods.montecarlo_statistics import relative_half_width
from tbsym.solve.config.case import load_case
from tbsym.solve.io.compare import CURVE_READING, compare_datasets
from tbsym.solve.io.results import read_results, to_dataset, write_results
from tbsym.solve.methods.runner import run_pem_case

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = (
    "locomotive.lateral_acceleration",
    "locomotive.vertical_acceleration",
    "bridge_midpoint.lateral_displacement",
    "bridge_midpoint.vertical_displacement",
)
LABELS = {
    "locomotive.lateral_acceleration": "locomotive lateral acceleration",
    "locomotive.vertical_acceleration": "locomotive vertical acceleration",
    "bridge_midpoint.lateral_displacement": "bridge midpoint lateral displacement",
    "bridge_midpoint.vertical_displacement": "bridge midpoint vertical displacement",
}
PAPER = {  # docs/paper.md §3 (the paper's Sect. 6.1): MC 50 and 500 samples against PEM
    "locomotive.lateral_acceleration": (0.288, 0.107),
    "locomotive.vertical_acceleration": (0.317, 0.069),
    "bridge_midpoint.lateral_displacement": (0.393, 0.099),
    "bridge_midpoint.vertical_displacement": (0.322, 0.079),
}


def progress_printer(label: str, every: float = 30.0):
    """``progress(step, n_steps)`` printing the fraction done, elapsed time and ETA every ``every`` s
    (the clock starts at the first step)."""
    clock = {}

    def progress(step: int, n_steps: int) -> None:
        now = time.perf_counter()
        start = clock.setdefault("start", now)
        if now - clock.get("last", start) < every and step + 1 < n_steps:
            return
        clock["last"] = now
        done = (step + 1) / n_steps
        eta = (now - start) * (1 - done) / max(done, 1e-9)
        print(f"{label}: {100 * done:5.1f} % ({step + 1}/{n_steps} steps), {now - start:7.0f} s elapsed, "
              f"ETA {eta:6.0f} s, load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)

    return progress


def write_table(path: Path, rows: dict, command: str, info: dict) -> None:
    counts = sorted(rows)
    lines = [
        "# Sect. 6.1: PEM against Monte Carlo",
        "",
        "The paper's check of the pseudo-excitation method (Zhang et al. 2011, Sect. 6.1, Figs. 5–6) on the",
        "default case `tbsym/data/cases/sect61.toml`: China-Star train at 180 km/h, wave passage at",
        "ve = 1000 m/s, no lateral–vertical cross-PSD, earthquake and high track irregularities together",
        "(the combined SD). Entry: the maximum relative difference of the SD curves,",
        f"`{CURVE_READING}` with a = Monte Carlo, b = PEM (the reading of docs/paper.md §1; `tbsym compare`",
        "prints it as *curve diff*).",
        "",
        "| response SD | " + " | ".join(_headers(counts)) + " |",
        "|---|" + "---|" * len(_headers(counts)),
    ]
    for output in OUTPUTS:
        cells = []
        for n in counts:
            value = rows[n]["difference"][output]
            if n in (50, 500):
                cells.append(f"{100 * PAPER[output][(50, 500).index(n)]:.1f} %")
            cells.append(f"{100 * value:.1f} %")
        lines.append(f"| {LABELS[output]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Expected size of the MC entries: the relative sampling error of an SD estimate is about",
        "1/√(2N) at each time (the 95 % chi-square band of the result is ±1.96/√(2N)), and the",
        "maximum over the record of a few tens of nearly independent such errors is two to three",
        "times that:",
        "",
        "| N | 95 % band half-width 1.96/√(2N) | 3/√(2N) |",
        "|---|---|---|",
    ]
    for n in counts:
        lines.append(f"| {n} | {100 * relative_half_width(n):.1f} % | {100 * 3 / math.sqrt(2 * n):.1f} % |")
    lines += [
        "",
        "Peak SDs (combined; PEM, and the relative difference of the MC peak, `max_t a / max_t b − 1`):",
        "",
        "| response SD | unit | PEM max SD | " + " | ".join(f"MC {n}" for n in counts) + " |",
        "|---|---|---|" + "---|" * len(counts),
    ]
    for output in OUTPUTS:
        first = rows[counts[0]]
        cells = [f"{100 * rows[n]['maxima'][output]:+.1f} %" for n in counts]
        lines.append(f"| {LABELS[output]} | {first['unit'][output]} | {first['pem_max'][output]:.4g} | "
                     + " | ".join(cells) + " |")
    lines += [
        "",
        "How it was made:",
        "",
        "```",
        command,
        "```",
        "",
    ]
    lines += [f"- {key}: {value}" for key, value in info.items()]
    lines += [
        "- The 50- and 500-sample ensembles are the first 50 and 500 samples of the largest run (the",
        "  samples `tbsym mc --samples 50 --seed S` and `--samples 500` draw; their SDs agree with those",
        "  runs to the engine's rounding: 3.5e-7 of the peak SD for 50 samples, seed 2011, in single",
        "  precision). The paper's ensembles were independent draws; either way each entry is one",
        "  realisation of a random quantity, so only its size, not its digits, can be compared.",
        "- The same comparison from the command line: `tbsym compare OUT/mc_N OUT/pem`.",
        "",
    ]
    tmp = path.with_suffix(".md.partial")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, path)


def _row(data, pem, n: int) -> dict:
    """The comparison of one MC result with PEM, as ``tbsym compare`` makes it (combined source)."""
    comparison = compare_datasets(data, pem, outputs=list(OUTPUTS), source="combined", label_a=f"mc_{n}",
                                  label_b="pem")
    return {
        "difference": {r.output: r.curve_difference for r in comparison.rows},
        "maxima": {r.output: r.maxima_difference for r in comparison.rows},
        "pem_max": {r.output: r.max_sd_b for r in comparison.rows},
        "unit": {r.output: r.unit for r in comparison.rows},
    }


def _wall_time(directory: Path) -> float:
    """The wall time (s) a result folder's summary.json records (results.nc keeps none)."""
    value = json.loads((directory / "summary.json").read_text(encoding="utf-8")).get("wall_time_s")
    return float("nan") if value is None else float(value)


def _describe_pem(pem, wall_time: float) -> str:
    attrs = pem.attrs
    return f"{attrs.get('n_columns')} complex columns, {attrs.get('n_steps')} steps, {wall_time:.0f} s wall"


def _describe_mc(attrs, n: int, wall_time: float) -> str:
    return (f"seed {attrs['seed']}; the run: {attrs['n_chunks']} chunk(s) of {attrs['chunk_size']} samples, "
            f"{attrs['run_width']} wide, precision {attrs.get('precision', 'double')}; "
            f"{wall_time:.0f} s wall from its start to sample {n}")


def _headers(counts) -> list[str]:
    """A column per sample count, preceded by the paper's value where it printed one."""
    headers = []
    for n in counts:
        if n in (50, 500):
            headers.append(f"paper, MC {n}")
        headers.append(f"MC {n}")
    return headers


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, nargs="+", default=[50, 500, 5000])
    parser.add_argument("--seed", type=int, default=2011)
    parser.add_argument("--out", default="results/sect61", help="directory for the PEM and MC results")
    parser.add_argument("--pem", default=None, metavar="DIR", help="an existing PEM result of the default case")
    parser.add_argument("--doc", default=str(ROOT / "docs" / "sect61.md"))
    parser.add_argument("--chunk-size", type=int, default=None)
    parser.add_argument("--case", default=None, help="another case file (a smoke test); default the Sect. 6.1 case")
    parser.add_argument("--from-results", action="store_true",
                        help="only rewrite the page from the results already in OUT (pem, mc_N)")
    parser.add_argument("--note", default=None, help="a line to add to the page (e.g. how the results were run)")
    args = parser.parse_args()
    out = Path(args.out)
    command = "python bench/sect61_table.py " + " ".join(
        [f"--samples {' '.join(map(str, args.samples))}", f"--seed {args.seed}", f"--out {args.out}"]
        + ([f"--pem {args.pem}"] if args.pem else [])
        + ([f"--chunk-size {args.chunk_size}"] if args.chunk_size else [])
        + ([f"--case {args.case}"] if args.case else []))
    case = load_case(args.case)
    info = {"environment": f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
                           f"{os.cpu_count()} cores shared with other jobs (load average "
                           f"{os.getloadavg()[0]:.1f} at the start)"}
    if args.from_results:
        pem = read_results(out / "pem")
        info = {"PEM": _describe_pem(pem, _wall_time(out / "pem"))}
        rows = {}
        for n in sorted(args.samples):
            data = read_results(out / f"mc_{n}")
            rows[n] = _row(data, pem, n)
            info[f"MC {n}"] = _describe_mc(data.attrs, n, _wall_time(out / f"mc_{n}"))
        if args.note:
            info["note"] = args.note
        write_table(Path(args.doc), rows, command, info)
        print(f"wrote {args.doc}", file=sys.stderr)
        return

    if args.pem is not None:
        pem = read_results(args.pem)
        info["PEM"] = f"read from {args.pem}: " + _describe_pem(pem, _wall_time(Path(args.pem)))
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            response = run_pem_case(case, progress=progress_printer("PEM"))
        write_results(response, out / "pem")
        pem = read_results(out / "pem")
        info["PEM"] = _describe_pem(pem, float(response.wall_time_s))
    rows = {}

    def finished(n: int, response) -> None:
        write_results(response, out / f"mc_{n}")
        data = to_dataset(response)
        rows[n] = _row(data, pem, n)
        info[f"MC {n}"] = _describe_mc(data.attrs, n, float(response.wall_time_s))
        write_table(Path(args.doc), rows, command, info)
        print(f"MC {n}: " + ", ".join(f"{o}: {100 * v:.1f} %" for o, v in rows[n]["difference"].items()),
              file=sys.stderr, flush=True)

    mc.run_mc_checkpoints(case, args.samples, args.seed, args.chunk_size, progress_printer("MC"),
                          on_checkpoint=finished)
    print(f"wrote {args.doc}", file=sys.stderr)


if __name__ == "__main__":
    main()
