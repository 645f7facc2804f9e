"""Draw the README's picture, docs/images/sect61_sd.png, from a result of the paper's case:

    tbsym run -o results/sect61
    python examples/readme_figure.py results/sect61 docs/images/sect61_sd.png

Two outputs' SD(t) (m/s², m) per source and combined, read back with ``tbsym.read_results``.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import tbsym  # noqa: E402

PANELS = (("locomotive.lateral_acceleration", "locomotive, lateral acceleration", "m/s²"),
          ("bridge_midpoint.lateral_displacement", "bridge midpoint, lateral displacement", "m"))
STYLES = {"combined": dict(color="black", lw=1.8), "earthquake": dict(color="tab:red", lw=1.2, ls="--"),
          "irregularity": dict(color="tab:blue", lw=1.2, ls=":")}


def main(directory: str, png: str) -> None:
    results = tbsym.read_results(directory)
    figure, axes = plt.subplots(1, 2, figsize=(9.0, 3.2), dpi=100, constrained_layout=True)
    for axis, (output, title, unit) in zip(axes, PANELS):
        for source in ("combined", "earthquake", "irregularity"):  # the dashed sources over the total
            sd = results["sd"].sel(source=source, output=output)
            axis.plot(results["time"], sd, label=source, **STYLES[source])
        axis.set(title=title, xlabel="time t (s)", ylabel=f"SD ({unit})")
        axis.set_ylim(bottom=0)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=9, loc="upper left")
    name = results.attrs.get("case_name", "sect61")
    figure.suptitle(f"{name}: standard deviation over time (PEM), China-Star train at 180 km/h, ve = 1000 m/s",
                    fontsize=10)
    figure.savefig(png, format="png", metadata={"Software": None})


if __name__ == "__main__":
    main(*sys.argv[1:3])
