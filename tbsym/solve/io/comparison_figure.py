"""PEM against Monte Carlo in the paper's style (Figs. 5–6): the PEM SD as a curve, the Monte Carlo
SD as markers on a thin line, and the Monte Carlo confidence band (χ²) shaded between its edges;
one panel per output. matplotlib is imported inside the function."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

from tbsym.solve.io import figure_style as style
from tbsym.solve.io.figure_style import COMBINED, label_of, require_names, unit_of

if TYPE_CHECKING:
    import xarray

# Markers per panel for the Monte Carlo SD: enough to read the curve, few enough to see the PEM line.
MARKERS_PER_PANEL = 40


def is_pem_and_monte_carlo(a: "xarray.Dataset", b: "xarray.Dataset") -> bool:
    """One of the two results is PEM and the other Monte Carlo."""
    return {str(a.attrs.get("method")), str(b.attrs.get("method"))} == {"pem", "monte_carlo"}


def plot_pem_against_monte_carlo(
    pem: "xarray.Dataset",
    monte_carlo: "xarray.Dataset",
    outputs: Sequence[str],
    path,
    source: str = COMBINED,
    notes: Mapping[str, str] | None = None,
) -> Path:
    """SD over time (s) of ``source`` by PEM (curve) and Monte Carlo (markers; its confidence
    band shaded when stored), a panel per output in its unit; ``notes`` (output → text) are
    written in the panels' corner (e.g. the curve difference). Into ``path`` (format from the
    suffix). Returns ``path``."""
    for dataset in (pem, monte_carlo):
        require_names(dataset, "output", outputs, label_of(dataset))
        require_names(dataset, "source", (source,), label_of(dataset))
    time_pem, time_mc = pem["time"].values, monte_carlo["time"].values
    every = max(1, time_mc.size // MARKERS_PER_PANEL)
    has_band = "sd_lower" in monte_carlo
    band_name = ""
    if has_band:
        attrs = {**monte_carlo.attrs, **monte_carlo["sd_lower"].attrs}
        level = attrs.get("confidence_level")
        band_name = (f"{100.0 * float(level):.4g} % band of the Monte Carlo SD" if level is not None
                     else "band of the Monte Carlo SD")
        if attrs.get("confidence_method"):
            band_name += f" ({attrs['confidence_method']})"
    with style.figure_style():
        figure, axes = style.panels(len(outputs), legend_rows=1 if len(outputs) > 1 else 3)
        for axis, output in zip(axes, outputs):
            if has_band:
                lower = monte_carlo["sd_lower"].sel(source=source, output=output).values
                upper = monte_carlo["sd_upper"].sel(source=source, output=output).values
                axis.fill_between(time_mc, lower, upper, color="0.85", linewidth=0.0, label=band_name)
                for edge in (lower, upper):
                    axis.plot(time_mc, edge, color="0.55", linewidth=0.6, linestyle="--")
            sd_mc = monte_carlo["sd"].sel(source=source, output=output).values
            axis.plot(time_mc, sd_mc, color="C3", linewidth=0.7, alpha=0.8)
            axis.plot(time_mc[::every], sd_mc[::every], color="C3", linestyle="none", marker="o",
                      markersize=3.5, markerfacecolor="none", label=label_of(monte_carlo))
            axis.plot(time_pem, pem["sd"].sel(source=source, output=output).values, color="C0", linewidth=1.6,
                      label=label_of(pem))
            if notes and output in notes:
                axis.text(0.02, 0.96, notes[output], transform=axis.transAxes, va="top", ha="left", fontsize=9)
            axis.set_title(style.output_title(output))
            axis.set_xlabel("time t (s)")
            axis.set_ylabel(f"SD ({style.unit_text(unit_of(pem, output))})")
            axis.set_ylim(0.0, 1.15 * axis.get_ylim()[1])  # room for the note
        handles, names = axes[0].get_legend_handles_labels()
        order = [names.index(name) for name in (label_of(pem), label_of(monte_carlo), band_name) if name in names]
        handles, names = [handles[k] for k in order], [names[k] for k in order]
        style.figure_legend(figure, handles, names, len(names) if len(outputs) > 1 else 1)
        style.figure_title(figure, f"PEM against Monte Carlo: standard deviation over time ({style.source_text(source)})")
        return style.save(figure, path)
