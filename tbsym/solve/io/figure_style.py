"""What every tbsym figure shares: readable names and units, output groups, panel grids, one
style, and saving in the format the file name asks for, byte-identical run to run.

Output names (``locomotive.lateral_acceleration``, ``vehicle1.w11L.derailment_margin``) become
titles ("locomotive: lateral acceleration"); SI unit strings (``m/s^2``) become mathtext
(m/s²). The figures are drawn on ``matplotlib.figure.Figure`` (Agg canvas, no pyplot state);
matplotlib is imported inside the functions only.
"""

from __future__ import annotations

import math
import re
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from tbsym.errors import InputError

COMBINED = "combined"
#: The figure groups, in drawing order, and their titles: the train, the deck, the wheel–rail forces.
GROUPS = {"vehicles": "vehicles", "bridge": "bridge deck", "wheel_forces": "wheel–rail forces"}
#: Every figure file a run's result may hold (:func:`tbsym.solve.io.figures.draw_result_figures`),
#: with the single sd.png and psd.png of earlier versions.
RESULT_FIGURE_NAMES = frozenset({"sd.png", "psd.png"} | {f"{kind}_{group}.png" for kind in ("sd", "psd", "psd_map")
                                                         for group in GROUPS})
WHEEL_FORCE_KINDS = {"lateral_force": "lateral force Q", "vertical_force": "vertical force P",
                     "derailment_margin": "derailment margin Q − cP"}
#: File formats by suffix; a name without one of these (a staging name, say) is written as PNG.
FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}
DPI = 120
PANEL_WIDTH_IN, PANEL_HEIGHT_IN = 4.6, 2.9
# A panel's cell: room for its tick labels and y label (left), its title (top) and its x label
# (bottom), in inches; the figure's title lines and legend rows; a colour bar beside a panel.
CELL_LEFT_IN, CELL_RIGHT_IN, CELL_TOP_IN, CELL_BOTTOM_IN = 0.95, 0.2, 0.35, 0.6
TITLE_LINE_IN, LEGEND_ROW_IN, COLOUR_BAR_IN = 0.25, 0.24, 1.05
SINGLE_PANEL_WIDENING = 1.5
FONT_SIZE, LEGEND_FONT_SIZE, TITLE_FONT_SIZE = 10, 9, 10
SOURCE_LINESTYLES = ("--", ":", "-.", (0, (5, 1, 1, 1)))
# PSD figures keep the frequencies holding this fraction of the power (over every kept time).
POWER_FRACTION = 0.999
_STYLE = {
    "font.size": FONT_SIZE, "axes.titlesize": TITLE_FONT_SIZE, "axes.labelsize": FONT_SIZE,
    "legend.fontsize": LEGEND_FONT_SIZE, "xtick.labelsize": 9, "ytick.labelsize": 9,
    "figure.titlesize": 11, "axes.grid": True, "grid.alpha": 0.3, "legend.framealpha": 0.85,
    "mathtext.default": "regular",
    # SVG element ids from a fixed salt instead of a random one: the same figure, the same bytes
    "svg.hashsalt": "tbsym", "pdf.compression": 6,
}
# Deck directions and vehicle rotations: a name in one of these is the bridge or a vehicle.
_BRIDGE_ONLY_DIRECTIONS = ("torsional",)
_VEHICLE_ONLY_DIRECTIONS = ("roll", "yaw", "pitch")
_BRIDGE_POINT = re.compile(r"^(bridge|deck|span|pier|midspan)", re.IGNORECASE)


# --------------------------------------------------------------------------------------------
# Names and units
# --------------------------------------------------------------------------------------------


def unit_text(unit: str) -> str:
    """An SI unit string as mathtext: ``m/s^2`` → ``m/s$^{2}$``; ``N``, ``rad`` unchanged."""
    unit = str(unit)
    if not unit or unit == "1":
        return "–"
    return re.sub(r"\^(-?\d+)", r"$^{\1}$", unit)


def squared_unit_text(unit: str) -> str:
    """``unit²`` as mathtext, bracketed when the unit is compound: ``(m/s$^{2}$)$^{2}$``."""
    text = unit_text(unit)
    compound = any(mark in str(unit) for mark in "/^*· ")
    return f"({text})$^{{2}}$" if compound else f"{text}$^{{2}}$"


def psd_unit_text(unit: str) -> str:
    """The unit of a two-sided PSD in ω of an output in ``unit``: unit² per rad/s, as mathtext."""
    return f"{squared_unit_text(unit)}/(rad/s)"


def is_wheel_force(name: str) -> bool:
    """``POINT.WHEEL.KIND`` with KIND a wheel–rail force (N)."""
    parts = str(name).split(".")
    return len(parts) == 3 and parts[2] in WHEEL_FORCE_KINDS


def quantity_text(name: str) -> str:
    """What an output measures, in words: ``lateral acceleration``, ``vertical force P``."""
    parts = str(name).split(".")
    if is_wheel_force(name):
        return WHEEL_FORCE_KINDS[parts[2]]
    measure = parts[-1] if len(parts) > 1 else parts[0]
    return measure.replace("_", " ")


def point_text(name: str) -> str:
    """Where an output is, in words: ``locomotive``, ``bridge midpoint``, ``vehicle 1, wheel w11L``."""
    parts = str(name).split(".")
    point = parts[0]
    number = re.fullmatch(r"vehicle(\d+)", point)
    where = f"vehicle {number.group(1)}" if number else point.replace("_", " ")
    return f"{where}, wheel {parts[1]}" if is_wheel_force(name) else where


def output_title(name: str) -> str:
    """A panel title for an output: ``locomotive: lateral acceleration``."""
    return f"{point_text(name)}: {quantity_text(name)}" if "." in str(name) else str(name)


def guess_group(name: str) -> str:
    """The figure group of an output named ``name`` when the caller gives none: wheel–rail
    forces by their kind, the bridge by a torsional direction or a point named bridge…/deck…/
    pier…, else the vehicles. The commands pass the case's own grouping instead."""
    if is_wheel_force(name):
        return "wheel_forces"
    point, _, measure = str(name).partition(".")
    direction = measure.partition("_")[0]
    if direction in _BRIDGE_ONLY_DIRECTIONS:
        return "bridge"
    if direction in _VEHICLE_ONLY_DIRECTIONS:
        return "vehicles"
    return "bridge" if _BRIDGE_POINT.match(point) else "vehicles"


def grouped(outputs, groups: dict[str, str] | None = None) -> dict[str, list[str]]:
    """``outputs`` split by figure group (:data:`GROUPS` order, empty groups left out), each in the
    given order. ``groups`` maps an output to its group (default :func:`guess_group`)."""
    found: dict[str, list[str]] = {group: [] for group in GROUPS}
    for name in outputs:
        group = (groups or {}).get(name) or guess_group(name)
        if group not in found:
            raise ValueError(f"output {name!r}: figure group {group!r}; expected one of {', '.join(GROUPS)}")
        found[group].append(name)
    return {group: names for group, names in found.items() if names}


def source_text(source: str) -> str:
    """A source's legend name: ``all sources`` for the combined one."""
    return "all sources" if source == COMBINED else str(source).replace("_", " ")


def time_text(seconds: float) -> str:
    return f"t = {seconds:.3g} s"


# --------------------------------------------------------------------------------------------
# Figures and files
# --------------------------------------------------------------------------------------------


@contextmanager
def figure_style():
    """The style every tbsym figure is drawn and saved in (fonts ≥ 9 pt, grids, fixed SVG ids)."""
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        yield


def panels(count: int, columns: int | None = None, width: float = PANEL_WIDTH_IN,
           height: float = PANEL_HEIGHT_IN, legend_rows: int = 0, title_lines: int = 1,
           colour_bars: bool = False):
    """A Figure of ``count`` panels on a fixed grid (2 columns unless 1 panel or ``columns``
    given), each cell ``width`` × ``height`` in with room for its title, axis labels and, with
    ``colour_bars``, a colour bar (``axis.colour_bar_axis``); ``title_lines`` of figure title
    above and ``legend_rows`` of a figure legend below (:func:`figure_legend`). (figure, axes).

    The margins are fixed in inches instead of measured by a layout engine, which would
    measure every tick label of every panel once more: the grid is as readable and the drawing
    takes half the time."""
    from matplotlib.figure import Figure

    if count < 1:
        raise InputError("no outputs to plot")
    if count == 1 and columns is None:
        width *= SINGLE_PANEL_WIDENING  # the figure's title and legend need the room
    columns = columns or (1 if count == 1 else 2)
    rows = math.ceil(count / columns)
    bar = COLOUR_BAR_IN if colour_bars else 0.0
    top = TITLE_LINE_IN * title_lines + 0.1
    bottom = LEGEND_ROW_IN * legend_rows + (0.1 if legend_rows else 0.0)
    figure_width, figure_height = width * columns + bar * columns, height * rows + top + bottom
    figure = Figure(figsize=(figure_width, figure_height))
    axes = []
    for index in range(count):
        row, column = divmod(index, columns)
        x0 = column * (width + bar) + CELL_LEFT_IN
        y0 = figure_height - top - (row + 1) * height + CELL_BOTTOM_IN
        box = [x0 / figure_width, y0 / figure_height, (width - CELL_LEFT_IN - CELL_RIGHT_IN) / figure_width,
               (height - CELL_BOTTOM_IN - CELL_TOP_IN) / figure_height]
        axis = figure.add_axes(box)
        if colour_bars:
            axis.colour_bar_axis = figure.add_axes([(x0 + box[2] * figure_width + 0.08) / figure_width, box[1],
                                                    0.12 / figure_width, box[3]])
        axes.append(axis)
    figure.tbsym_layout = {"top_in": top, "bottom_in": bottom, "height_in": figure_height}
    return figure, axes


def figure_title(figure, text: str) -> None:
    """The figure's title in the room :func:`panels` left above the grid."""
    figure.suptitle(text, y=1.0 - 0.06 / figure.tbsym_layout["height_in"], va="top")


def figure_legend(figure, handles, names, columns: int) -> None:
    """One legend for the figure in the room :func:`panels` left under the grid."""
    figure.legend(handles, names, loc="lower center", ncols=columns, frameon=False,
                  bbox_to_anchor=(0.5, 0.02 / figure.tbsym_layout["height_in"]))


def file_format(path) -> str:
    """The format of a figure file from its name's suffix (.png, .pdf, .svg; case-insensitive);
    a name with none of them is PNG (staging names such as ``.sd.png.partial``)."""
    known = [suffix.lower() for suffix in Path(path).suffixes if suffix.lower() in FORMATS]
    return FORMATS[known[-1]] if known else "png"  # ".fig.pdf.x1y2z3.partial" is PDF


def save(figure, path, fmt: str | None = None) -> Path:
    """Write ``figure`` to ``path`` in ``fmt`` (default from the suffix, :func:`file_format`),
    without a date or other run-dependent metadata, so the bytes depend on the figure alone."""
    path = Path(path)
    fmt = fmt or file_format(path)
    metadata = {"png": {"Software": None}, "pdf": {"CreationDate": None, "ModDate": None, "Producer": None},
                "svg": {"Date": None}}[fmt]
    with figure_style():
        figure.savefig(path, format=fmt, dpi=DPI, metadata=metadata)
    return path


def content_limit(omega, power, fraction: float = POWER_FRACTION) -> float:
    """The frequency (rad/s) below which ``fraction`` of the power lies: ``power`` (…, nω) is a
    PSD on the grid ``omega`` (rad/s), summed over its leading axes (times, outputs) and
    integrated by trapezoids. The last frequency when there is no power."""
    omega = np.asarray(omega, dtype=float)
    density = np.asarray(power, dtype=float).reshape(-1, omega.size).sum(axis=0)
    if omega.size < 2 or not np.any(density > 0.0):
        return float(omega[-1])
    cumulative = np.concatenate([[0.0], np.cumsum(np.diff(omega) * (density[1:] + density[:-1]) / 2)])
    index = int(np.searchsorted(cumulative, fraction * cumulative[-1]))
    return float(omega[min(index, omega.size - 1)])


# --------------------------------------------------------------------------------------------
# Reading result datasets
# --------------------------------------------------------------------------------------------


def label_of(dataset) -> str:
    """The method of a result in words: ``PEM``, ``Monte Carlo, 500 samples``."""
    method = str(dataset.attrs.get("method", "result"))
    if method == "monte_carlo" and "n_samples" in dataset.attrs:
        return f"Monte Carlo, {int(dataset.attrs['n_samples'])} samples"
    return {"pem": "PEM", "monte_carlo": "Monte Carlo"}.get(method, method)


def ordered_sources(dataset) -> tuple[str, ...]:
    """``combined`` first, then the dataset's sources."""
    names = [str(name) for name in dataset["source"].values]
    return (COMBINED, *[name for name in names if name != COMBINED])


def require_names(dataset, dimension: str, names, label: str) -> None:
    """InputError naming every one of ``names`` missing along ``dimension`` of ``dataset``."""
    present = [str(name) for name in dataset[dimension].values]
    missing = [name for name in names if name not in present]
    if missing:
        raise InputError(
            f"{dimension} {', '.join(map(repr, missing))}: not in the {label} result; it has {', '.join(present)}"
        )


def unit_of(dataset, output: str) -> str:
    """The SI unit string of ``output`` (a data variable or a coordinate along ``output``)."""
    return str(dataset["unit"].sel(output=output).values)


def peak_time(dataset, output: str, source: str = COMBINED) -> float:
    """The time (s) of the largest SD of ``output`` for ``source``."""
    if "t_max" in dataset:
        return float(dataset["t_max"].sel(source=source, output=output))
    curve = dataset["sd"].sel(source=source, output=output).values
    return float(dataset["time"].values[int(np.argmax(curve))])
