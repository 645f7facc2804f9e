"""Drawing a sweep's figures, the paper's, from its combined Dataset (``OUT/sweep.nc``).

SD curves and PSDs for several values of one axis (Figs. 7–10), max SD against an axis per source
(Fig. 13) or per value of a second axis (Figs. 11–12, 14). matplotlib (Agg) is imported when a
figure is drawn."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tbsym.solve.io import figure_style as style
from tbsym.solve.io.files import staged_file
from tbsym.solve.study.sweep_dataset import COMBINED, sweep_axes, varying_axes
from tbsym.solve.study.sweep_labels import axis_label, value_text
from tbsym.solve.study.sweep_spec import DEFAULT_PSD_OMEGA_MAX

if TYPE_CHECKING:
    import xarray

MIN_FIGURE_VALUES = 3  # finite values of an axis for a curve against it: two points make no trend


class SweepFigureWarning(UserWarning):
    """A figure the sweep's axes do not allow (:func:`figure_notes` says which and why)."""


def plot_sweep(dataset: "xarray.Dataset", directory: str | Path, omega_max: float | None = None) -> list[Path]:
    """The figures the sweep's axes allow, into ``directory`` (created), each written through a
    temporary file. With one varying axis G (the others single-valued): ``sd_by_G.png`` (SD
    over time, a curve per value of G: Figs. 7–8 for G = apparent_velocity), ``psd_by_G.png``
    (PSD at ``psd_at_time``: Figs. 9–10), and for a numeric G with ≥ 3 finite values
    ``max_sd_vs_G.png`` (max SD per source against G: Figs. 11–12; Fig. 13 from the sources of a
    speed sweep). With two varying axes X, G: ``max_sd_vs_X_by_G.png`` for each numeric X with
    ≥ 3 finite values (combined source, a curve per value of G: Fig. 13 with G = sources,
    Fig. 14 with G = apparent_velocity). Three or more varying axes: none. ``omega_max``
    (rad/s): the PSD figures' frequency range (default the sweep file's, else 40 rad/s).
    Each line of :func:`figure_notes` (figures left out, and why) is a :class:`SweepFigureWarning`."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if omega_max is None:
        omega_max = float(dataset.attrs.get("figures_omega_max", DEFAULT_PSD_OMEGA_MAX))
    outputs = [str(o) for o in dataset["output"].values]
    flat = _flat(dataset)
    fields = sweep_axes(dataset)
    labels = [", ".join(value_text(fields.get(name, name), flat[name].values[i]) for name in varying_axes(dataset))
              for i in range(flat.sizes["case"])]
    planned, notes = _plan(dataset, flat)
    for note in notes:
        warnings.warn(note, SweepFigureWarning, stacklevel=2)
    written = []
    with style.figure_style():
        for kind, x, group, name in planned:
            if kind in ("sd", "psd"):
                written.append(_plot_curves(flat, outputs, labels, directory / name, kind=kind, omega_max=omega_max))
            elif group is None:
                written.append(_plot_max_by_source(flat, outputs, x, directory / name))
            else:
                written.append(_plot_max_by_group(flat, outputs, x, group, directory / name))
    return written


def figure_notes(dataset: "xarray.Dataset") -> list[str]:
    """Why :func:`plot_sweep` leaves figures out, one line each naming the axis and its values:
    one varying numeric axis of fewer than 3 finite values (no max-SD figure against it), two
    varying axes of which neither has 3 (none at all; with one figure drawn, the other axis is
    its legend), three or more varying axes, or none. Empty when nothing is left out."""
    return _plan(dataset, _flat(dataset))[1]


def _plan(dataset, flat) -> tuple[list[tuple[str, str | None, str | None, str]], list[str]]:
    """``(figures, notes)``: the figures the axes allow as ``(kind, x, group, file name)`` with
    kind "sd", "psd" or "max", and a note for each one left out."""
    varying = varying_axes(dataset)
    if dataset.attrs.get("sweep_mode") == "list":
        varying = varying[:1]  # zipped axes vary together: the first one is the independent variable
    fields = sweep_axes(dataset)
    planned: list[tuple[str, str | None, str | None, str]] = []
    notes: list[str] = []
    if not varying:
        notes.append("no figures: no axis has more than one value; the figures compare cases along an axis")
    elif len(varying) == 1:
        group = varying[0]
        planned += [("sd", group, None, f"sd_by_{group}.png"), ("psd", group, None, f"psd_by_{group}.png")]
        name = f"max_sd_vs_{group}.png"
        if _plottable_x(flat[group].values):
            planned.append(("max", group, None, name))
        elif _numeric(flat[group].values):
            notes.append(_too_few(name, fields.get(group, group), flat[group].values))
    elif len(varying) == 2:
        short = []
        for x, group in (varying, varying[::-1]):
            name = f"max_sd_vs_{x}_by_{group}.png"
            if _plottable_x(flat[x].values):
                planned.append(("max", x, group, name))
            elif _numeric(flat[x].values):
                short.append(_too_few(name, fields.get(x, x), flat[x].values))
        # With one figure drawn, the other axis is its legend (Fig. 14: speed by ve = 600, 1800, ∞):
        # no figure against it was wanted.
        if not planned:
            notes += short
        if not planned and not notes:
            notes.append(f"no figures: neither varying axis ({', '.join(fields.get(v, v) for v in varying)}) is "
                         "numeric; a max-SD figure is drawn against a numeric axis of at least 3 finite values")
    else:
        notes.append(f"no figures: {len(varying)} axes vary ({', '.join(fields.get(v, v) for v in varying)}); "
                     "the figures take one or two varying axes")
    return planned, notes


def _too_few(name: str, field_path: str, values) -> str:
    distinct = list(dict.fromkeys(float(v) for v in values))
    finite = [v for v in distinct if math.isfinite(v)]
    shown = ", ".join("inf" if math.isinf(v) else f"{v:g}" for v in distinct)
    return (f'no figure {name}: the axis "{field_path}" = [{shown}] has {len(finite)} finite '
            f"value{'' if len(finite) == 1 else 's'}; a figure against an axis needs at least "
            f"{MIN_FIGURE_VALUES}")


def _flat(dataset):
    """The dataset with its case dimensions stacked into one ``case`` dimension (C order) and
    every axis a coordinate along it."""
    if "case" in dataset.dims:
        return dataset
    dims = list(sweep_axes(dataset))
    stacked = dataset.stack(case=dims)
    return stacked.reset_index("case")


def _numeric(values) -> bool:
    return values.dtype.kind == "f"


def _plottable_x(values) -> bool:
    return _numeric(values) and np.unique(values[np.isfinite(values)]).size >= MIN_FIGURE_VALUES


def _legend(flat, name: str, value) -> str:
    return value_text(json.loads(flat.attrs["axes"]).get(name, name), value)


def _colours(count: int) -> list:
    if count <= 10:
        return [f"C{i}" for i in range(count)]
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(i / max(count - 1, 1)) for i in range(count)]


def _panels(count: int):
    return style.panels(count, width=5.0, height=3.0)


def _save(figure, path: Path) -> Path:
    with staged_file(path) as temporary:
        style.save(figure, temporary, style.file_format(path))
    return path


def _unit(flat, output: str) -> str:
    return str(flat["unit"].sel(output=output).values)


def _plot_curves(flat, outputs, labels, path: Path, kind: str, omega_max: float = DEFAULT_PSD_OMEGA_MAX) -> Path:
    """SD over time (``kind="sd"``) or PSD at ``psd_at_time`` (``"psd"``) of the combined source,
    a curve per case, a panel per output."""
    figure, axes = _panels(len(outputs))
    colours = _colours(flat.sizes["case"])
    for axis, output in zip(axes, outputs):
        unit = _unit(flat, output)
        times = flat["psd_at_time"].sel(output=output).values if kind == "psd" else ()
        one_time = len(set(np.round(np.asarray(times, dtype=float), 9))) == 1  # then said once, in the title
        for i, label in enumerate(labels):
            if kind == "sd":
                x = flat["time"].isel(case=i).values
                y = flat["sd"].sel(source=COMBINED, output=output).isel(case=i).values
            else:
                x = flat["omega"].isel(case=i).values
                y = flat["psd_at"].sel(source=COMBINED, output=output).isel(case=i).values
                at = float(flat["psd_at_time"].sel(output=output).isel(case=i))
                label = label if one_time else f"{label} (t = {at:.3g} s)"
                keep = x <= omega_max
                x, y = x[keep], y[keep]
            axis.plot(x, y, color=colours[i], linewidth=1.2, label=label)
        axis.set_title(style.output_title(output) + (f", t = {float(times[0]):.3g} s" if one_time else ""))
        if kind == "sd":
            axis.set_xlabel("time t (s)")
            axis.set_ylabel(f"SD ({style.unit_text(unit)})")
        else:
            axis.set_xlabel("circular frequency ω (rad/s)")
            axis.set_ylabel(f"S ({style.psd_unit_text(unit)})")
            axis.set_xlim(0.0, omega_max)
        axis.set_ylim(bottom=0.0)
        axis.legend(loc="best")
    title = "SD over time" if kind == "sd" else "two-sided PSD"
    title += " (all sources of each case together)"
    style.figure_title(figure, f"{flat.attrs.get('sweep_name', 'sweep')}: {title}")
    return _save(figure, path)


def _plot_against(axis, x_values, y_values, colour, label, linestyle="-", at_infinity="at ∞"):
    x_values = np.asarray(x_values, dtype=float)
    finite = np.isfinite(x_values)
    order = np.argsort(x_values[finite])
    axis.plot(x_values[finite][order], np.asarray(y_values)[finite][order], color=colour, linestyle=linestyle,
              marker="o", markersize=3, linewidth=1.3, label=label)
    for y in np.asarray(y_values)[~finite]:  # ve = ∞: a level line
        axis.axhline(y, color=colour, linestyle=":", linewidth=1.0,
                     label=f"{label}, {at_infinity}" if label else at_infinity)


def _plot_max_by_source(flat, outputs, x: str, path: Path) -> Path:
    figure, axes = _panels(len(outputs))
    sources = [str(s) for s in flat["source"].values]
    ordered = [COMBINED] + [s for s in sources if s != COMBINED]
    for axis, output in zip(axes, outputs):
        for k, source in enumerate(ordered):
            y = flat["max_sd"].sel(source=source, output=output).values
            if np.all(np.isnan(y)):
                continue
            _plot_against(axis, flat[x].values, y, f"C{k}", style.source_text(source),
                          "-" if source == COMBINED else "--", _at_infinity(flat, x))
        _max_panel(axis, flat, output, x)
    style.figure_title(figure, f"{flat.attrs.get('sweep_name', 'sweep')}: maximum SD over time against the "
                    f"{_axis_name(flat, x)}")
    return _save(figure, path)


def _plot_max_by_group(flat, outputs, x: str, group: str, path: Path) -> Path:
    figure, axes = _panels(len(outputs))
    groups = list(dict.fromkeys(flat[group].values.tolist()))
    colours = _colours(len(groups))
    for axis, output in zip(axes, outputs):
        for colour, value in zip(colours, groups):
            member = np.array([v == value for v in flat[group].values.tolist()])
            y = flat["max_sd"].sel(source=COMBINED, output=output).values[member]
            _plot_against(axis, flat[x].values[member], y, colour, _legend(flat, group, value),
                          at_infinity=_at_infinity(flat, x))
        _max_panel(axis, flat, output, x)
    style.figure_title(figure, f"{flat.attrs.get('sweep_name', 'sweep')}: maximum SD (all sources of each case) "
                    f"against the {_axis_name(flat, x)}")
    return _save(figure, path)


def _at_infinity(flat, x: str) -> str:
    return value_text(json.loads(flat.attrs["axes"]).get(x, x), math.inf)


def _axis_name(flat, x: str) -> str:
    """The axis ``x`` in words, without its unit: ``apparent wave velocity $v_e$``."""
    return axis_label(json.loads(flat.attrs["axes"]).get(x, x)).rsplit(" (", 1)[0]


def _max_panel(axis, flat, output: str, x: str) -> None:
    axis.set_title(style.output_title(output))
    axis.set_xlabel(axis_label(json.loads(flat.attrs["axes"]).get(x, x)))
    axis.set_ylabel(f"max SD ({style.unit_text(_unit(flat, output))})")
    axis.set_ylim(bottom=0.0)
    axis.legend(loc="best")
