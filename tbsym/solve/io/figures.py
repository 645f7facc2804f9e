"""PNG figures of result datasets in the manner of the paper: SD over time (Figs. 5–6) and PSD
over frequency at one time (Figs. 9–10).

Datasets are those of :func:`tbsym.solve.io.results.to_dataset`. matplotlib is imported inside the
functions and used through ``matplotlib.figure.Figure`` (Agg canvas, no pyplot state), so that
importing this module stays light and plotting works without a display.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from tbsym.errors import InputError

if TYPE_CHECKING:
    import xarray

COMBINED = "combined"
PANEL_WIDTH_IN, PANEL_HEIGHT_IN = 5.2, 2.9
_SOURCE_LINESTYLES = ("--", ":", "-.", (0, (5, 1, 1, 1)))


def plot_sd(
    datasets: "xarray.Dataset | Sequence[xarray.Dataset]",
    outputs: Sequence[str],
    path,
    labels: Sequence[str] | None = None,
    sources: Sequence[str] | None = None,
) -> Path:
    """SD over time (s), one panel per output (in its unit), into the PNG file ``path``.

    With one dataset every source is drawn (default: "combined" solid, the sources dashed) and
    each its own colour; with several datasets (overlay, e.g. PEM against Monte Carlo) each
    dataset has its colour and only "combined" is drawn unless ``sources`` says otherwise.
    ``labels`` name the datasets in the legend (default their method). A Monte Carlo
    confidence band (``sd_lower``/``sd_upper``) is shaded. Returns ``path``.
    """
    datasets = _as_list(datasets)
    labels = _labels(datasets, labels)
    if sources is None:
        sources = _ordered_sources(datasets[0]) if len(datasets) == 1 else (COMBINED,)
    for dataset, label in zip(datasets, labels):
        _require_names(dataset, "output", outputs, label)
        _require_names(dataset, "source", sources, label)

    figure, axes = _panels(len(outputs))
    for axis, output in zip(axes, outputs):
        unit = _unit(datasets[0], output)
        band_labelled = False
        for dataset_index, (dataset, label) in enumerate(zip(datasets, labels)):
            for source_index, source in enumerate(sources):
                color, linestyle = _style(len(datasets), dataset_index, source_index, source)
                curve = dataset["sd"].sel(source=source, output=output)
                name = _legend_name(label, source, len(datasets), len(sources))
                axis.plot(dataset["time"].values, curve.values, color=color, linestyle=linestyle,
                          linewidth=1.6 if source == COMBINED else 1.1, label=name)
                if "sd_lower" in dataset:
                    lower = dataset["sd_lower"].sel(source=source, output=output).values
                    upper = dataset["sd_upper"].sel(source=source, output=output).values
                    axis.fill_between(dataset["time"].values, lower, upper, color=color, alpha=0.18, linewidth=0,
                                      label=None if band_labelled else _band_label(dataset))
                    band_labelled = True
        axis.set_title(output, fontsize=9)
        axis.set_xlabel("time t (s)")
        axis.set_ylabel(f"SD ({unit})")
        axis.set_ylim(bottom=0.0)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7, loc="best")
    if len(datasets) == 1:
        figure.suptitle(f"standard deviation over time: {labels[0]}", fontsize=10)
    return _save(figure, path)


def plot_psd(
    dataset: "xarray.Dataset",
    outputs: Sequence[str],
    time: float,
    path,
    sources: Sequence[str] | None = None,
) -> float:
    """Two-sided PSD S(ω, t) over ω (rad/s) at the kept PSD time nearest to ``time`` (s), one
    panel per output (unit² per rad/s), every source (default) and combined, into the PNG file
    ``path``. The title states the time used and the one requested. Returns the time used (s)."""
    if "psd" not in dataset:
        raise InputError(f"{_label(dataset)} result has no PSD (a Monte Carlo run keeps none)")
    if not math.isfinite(time):
        raise InputError(f"PSD time = {time!r}: expected a finite time in s")
    sources = _ordered_sources(dataset) if sources is None else tuple(sources)
    _require_names(dataset, "output", outputs, _label(dataset))
    _require_names(dataset, "source", sources, _label(dataset))
    psd_times = dataset["psd_time"].values
    index = int(np.argmin(np.abs(psd_times - time)))
    used = float(psd_times[index])

    figure, axes = _panels(len(outputs))
    omega = dataset["omega"].values
    for axis, output in zip(axes, outputs):
        unit = _unit(dataset, output)
        for source_index, source in enumerate(sources):
            color, linestyle = _style(1, 0, source_index, source)
            spectrum = dataset["psd"].sel(source=source, output=output).isel(psd_time=index).values
            axis.plot(omega, spectrum, color=color, linestyle=linestyle,
                      linewidth=1.6 if source == COMBINED else 1.1, label=source)
        axis.set_title(output, fontsize=9)
        axis.set_xlabel("circular frequency ω (rad/s)")
        axis.set_ylabel(f"S ({_squared(unit)}/(rad/s))")
        axis.set_ylim(bottom=0.0)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7, loc="best")
    exact = math.isclose(used, time, rel_tol=0.0, abs_tol=1e-9)
    note = "" if exact else f" (nearest kept time to the requested {time:.4g} s)"
    figure.suptitle(f"two-sided PSD at t = {used:.4g} s{note}", fontsize=10)
    _save(figure, path)
    return used


# --------------------------------------------------------------------------------------------


def _as_list(datasets) -> list:
    if isinstance(datasets, (list, tuple)):
        if not datasets:
            raise ValueError("plot_sd: no datasets")
        return list(datasets)
    return [datasets]


def _labels(datasets, labels) -> list[str]:
    if labels is None:
        return [_label(dataset) for dataset in datasets]
    labels = [str(label) for label in labels]
    if len(labels) != len(datasets):
        raise ValueError(f"plot_sd: {len(labels)} labels for {len(datasets)} datasets")
    return labels


def _label(dataset) -> str:
    method = str(dataset.attrs.get("method", "result"))
    if method == "monte_carlo" and "n_samples" in dataset.attrs:
        return f"Monte Carlo, {int(dataset.attrs['n_samples'])} samples"
    return {"pem": "PEM", "monte_carlo": "Monte Carlo"}.get(method, method)


def _ordered_sources(dataset) -> tuple[str, ...]:
    names = [str(name) for name in dataset["source"].values]
    return (COMBINED, *[name for name in names if name != COMBINED])


def _require_names(dataset, dimension: str, names, label: str) -> None:
    present = [str(name) for name in dataset[dimension].values]
    missing = [name for name in names if name not in present]
    if missing:
        raise InputError(
            f"{dimension} {', '.join(map(repr, missing))}: not in the {label} result; it has {', '.join(present)}"
        )


def _unit(dataset, output: str) -> str:
    return str(dataset["unit"].sel(output=output).values)


def _squared(unit: str) -> str:
    return f"({unit})²" if any(mark in unit for mark in "/^*· ") else f"{unit}²"


def _band_label(dataset) -> str:
    attrs = dataset["sd_lower"].attrs
    level, method = attrs.get("confidence_level"), attrs.get("confidence_method")
    text = "confidence band" if level is None else f"{100.0 * float(level):.4g} % confidence band"
    return text if method is None else f"{text} ({method})"


def _style(n_datasets: int, dataset_index: int, source_index: int, source: str):
    if n_datasets == 1:
        color = f"C{source_index % 10}"
        linestyle = "-" if source == COMBINED else _SOURCE_LINESTYLES[(source_index - 1) % len(_SOURCE_LINESTYLES)]
    else:
        color = f"C{dataset_index % 10}"
        linestyle = "-" if source == COMBINED else _SOURCE_LINESTYLES[source_index % len(_SOURCE_LINESTYLES)]
    return color, linestyle


def _legend_name(label: str, source: str, n_datasets: int, n_sources: int) -> str:
    if n_datasets == 1:
        return source
    return label if n_sources == 1 else f"{label}: {source}"


def _panels(count: int):
    from matplotlib.figure import Figure

    if count < 1:
        raise InputError("no outputs to plot")
    columns = 1 if count == 1 else 2
    rows = math.ceil(count / columns)
    figure = Figure(figsize=(PANEL_WIDTH_IN * columns, PANEL_HEIGHT_IN * rows + 0.4), layout="constrained")
    grid = figure.subplots(rows, columns, squeeze=False)
    axes = list(grid.ravel())
    for spare in axes[count:]:
        spare.set_visible(False)
    return figure, axes[:count]


def _save(figure, path) -> Path:
    path = Path(path)
    # format given explicitly: callers may write to a temporary name without the .png suffix.
    figure.savefig(path, format="png", dpi=110)
    return path
