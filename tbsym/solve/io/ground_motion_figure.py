"""``ground_motion.png``: the earthquake input of a case, from the summary ``tbsym ground-motion`` writes.

Two panels: the lateral and vertical two-sided PSDs (m²/s³, log scale) over ω (rad/s), and the
pseudo-acceleration spectra Sa (m/s²) over the period T (s): target, the PSD's implied spectrum
and the samples' mean, lateral in strong colours, vertical lighter. The summary is the dict of
:func:`tbsym.solve.excitation.ground_motion_summary.ground_motion_summary` (plain lists; this
layer knows no excitation objects). matplotlib through ``Figure`` (Agg, no pyplot state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLOURS = {"target": "black", "implied": "tab:blue", "samples": "tab:orange"}


def plot_ground_motion(summary: dict, path) -> Path:
    """Draw the two panels of ``summary`` into the PNG ``path``; returns the path."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11.0, 4.2), layout="constrained")
    psd_axes, sa_axes = figure.subplots(1, 2)
    omega = np.asarray(summary["omega_rad_s"])
    for component, style in (("lateral", "-"), ("vertical", "--")):
        psd_axes.semilogy(omega, summary[component]["psd_m2_s3"], style, color="tab:blue", label=component)
    psd_axes.set_xlabel("ω (rad/s)")
    psd_axes.set_ylabel("two-sided PSD (m²/s³)")
    psd_axes.set_title("ground-acceleration PSD", fontsize=10)
    psd_axes.set_xlim(omega[0], omega[-1])
    psd_axes.grid(True, which="both", alpha=0.3)
    psd_axes.legend(fontsize=8)

    periods = np.asarray(summary["periods_s"])
    n = summary["samples"]["n_samples"]
    for component, alpha, width in (("lateral", 1.0, 1.6), ("vertical", 0.45, 1.1)):
        values = summary[component]
        prefix = "horizontal" if component == "lateral" else "vertical"
        sa_axes.plot(periods, np.asarray(values["target_sa_m_s2"], dtype=float), "-", color=COLOURS["target"],
                     alpha=alpha, lw=width, label=f"{prefix}: target")
        sa_axes.plot(periods, values["implied_sa_m_s2"], "--", color=COLOURS["implied"], alpha=alpha, lw=width,
                     label=f"{prefix}: implied by the PSD")
        sa_axes.plot(periods, values["samples_mean_sa_m_s2"], ":", color=COLOURS["samples"], alpha=alpha,
                     lw=width + 0.4, label=f"{prefix}: mean of {n} samples")
    sa_axes.set_xlabel("period T (s)")
    sa_axes.set_ylabel(f"Sa (m/s²), {100 * summary['damping']:g} % damping")
    sa_axes.set_xlim(0.0, periods[-1])
    curves = [np.asarray(summary["lateral"][k], dtype=float) for k in
              ("target_sa_m_s2", "implied_sa_m_s2", "samples_mean_sa_m_s2")]
    top = max(float(np.nanmax(c)) for c in curves)
    sa_axes.set_ylim(0.0, 1.45 * top)  # headroom for the legend above the plateau
    title = summary["target"]
    if len(title) > 75:
        title = title[:72] + "…"
    sa_axes.set_title(f"response spectra\ntarget: {title}", fontsize=9)
    sa_axes.grid(True, alpha=0.3)
    sa_axes.legend(fontsize=7.5, ncol=2)
    figure.suptitle(f"earthquake input ({summary['earthquake']}), strong-motion duration "
                    f"{summary['duration_s']:g} s", fontsize=10)
    path = Path(path)
    figure.savefig(path, format="png", dpi=110)
    return path
