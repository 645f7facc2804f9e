"""The figure of deterministic time histories (``tbsym history``'s ``history.png``): a panel per
output, the total response and gravity alone, and the input ground acceleration under them.
matplotlib is imported inside the function."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.io import figure_style as style

_RECORD_COMPONENTS = ("lateral", "vertical")


def plot_history(
    time,
    outputs: Sequence[str],
    units: Sequence[str],
    response,
    gravity,
    path,
    record_acceleration=None,
    record_dt: float | None = None,
    record_label: str = "",
) -> Path:
    """Time histories over ``time`` (nt,) s, one panel per output with its quantity and unit:
    ``response`` (n_out, nt) the total response (gravity + inputs) and ``gravity`` (n_out, nt)
    gravity alone, dashed; one legend for all. With ``record_acceleration`` (2, n) m/s², the
    lateral and vertical ground acceleration of the left abutment sampled every ``record_dt``
    s from t = 0, a full-width panel under the histories over the same time range, titled by
    ``record_label``. Into ``path`` (format from the suffix). Returns ``path``."""
    from matplotlib.figure import Figure

    time = np.asarray(time, dtype=float)
    count = len(outputs)
    if count < 1:
        raise InputError("no outputs to plot")
    columns = 1 if count == 1 else 2
    rows = math.ceil(count / columns)
    has_record = record_acceleration is not None
    with style.figure_style():
        height = style.PANEL_HEIGHT_IN * (rows + 0.9 * has_record) + 0.7
        figure = Figure(figsize=(style.PANEL_WIDTH_IN * columns, height), layout="constrained")
        grid = figure.add_gridspec(rows + has_record, columns,
                                   height_ratios=[1.0] * rows + ([0.9] if has_record else []))
        axes = [figure.add_subplot(grid[k // columns, k % columns]) for k in range(count)]
        for axis, name, unit, total, mean in zip(axes, outputs, units, response, gravity):
            axis.plot(time, total, color="C0", linewidth=1.0, label="total: gravity + inputs")
            axis.plot(time, mean, color="C1", linewidth=1.0, linestyle="--", label="gravity alone")
            axis.set_title(style.output_title(name))
            axis.set_xlabel("time t (s)")
            axis.set_ylabel(f"{style.quantity_text(name)} ({style.unit_text(unit)})")
            axis.set_xlim(time[0], time[-1])
        handles, names = axes[0].get_legend_handles_labels()
        if has_record:
            record = np.asarray(record_acceleration, dtype=float)
            record_axis = figure.add_subplot(grid[rows, :])
            record_time = float(record_dt) * np.arange(record.shape[1])
            for component, values, colour in zip(_RECORD_COMPONENTS, record, ("C2", "C3")):
                if np.any(values != 0.0):
                    record_axis.plot(record_time, values, color=colour, linewidth=0.8,
                                     label=f"{component} ground acceleration")
            record_axis.set_xlim(time[0], time[-1])
            record_axis.set_title(f"input: {record_label}" if record_label else "input ground acceleration")
            record_axis.set_xlabel("time t (s)")
            record_axis.set_ylabel(f"acceleration ({style.unit_text('m/s^2')})")
            more_handles, more_names = record_axis.get_legend_handles_labels()
            handles, names = handles + more_handles, names + more_names
        figure.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), frameon=False)
        figure.suptitle("time histories (left abutment's record with the wave-passage lag at each foundation)"
                        if has_record else "time histories")
        return style.save(figure, path)
