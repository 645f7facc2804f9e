"""The paper's printed Sect. 6.2–6.3 values (docs/paper.md) and the rules that compare the toolkit's numbers with them.

The only numbers of ``tbsym report`` not computed from sweep results are the printed values here.
Verdict rules (the paper's words made testable; stated in the report beside each verdict):

- table entries match when the toolkit's value is within ±10 percentage points of the printed one;
- a PSD peak is a local maximum of at least 5 % of the curve's largest value; a peak is "at" a
  frequency when within 3 % of it (the locomotive's 3.6 rad/s: within 0.3 rad/s);
- "grows gradually" / "grows": no decrease between neighbouring axis values larger than 1 % of
  the curve's maximum; "almost monotonically": Spearman rank correlation ≥ 0.7 with the axis;
- "varies strongly" against "barely varies": the relative range (max − min)/max over the speeds
  of the earthquake-only curve is below 0.3 times that of the irregularity and 'both' curves;
  "alike": their Pearson correlation over the speeds is ≥ 0.9;
- "grows quickly": the largest value is ≥ 1.5 times the smallest; "little": less than the
  passenger's ratio.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

PAPER_CASE = Path(__file__).resolve().parents[2] / "data" / "cases" / "sect62.toml"


LOCOMOTIVE_LATERAL = "locomotive.lateral_acceleration"
LOCOMOTIVE_VERTICAL = "locomotive.vertical_acceleration"
PASSENGER_LATERAL = "passenger.lateral_acceleration"
PASSENGER_VERTICAL = "passenger.vertical_acceleration"
BRIDGE_LATERAL = "bridge_midpoint.lateral_acceleration"
BRIDGE_VERTICAL = "bridge_midpoint.vertical_acceleration"

# The paper's printed values (docs/paper.md §4). Sect. 6.2 table: max_t SD(ve) / max_t SD(∞) − 1,
# both excitations acting (the reading of docs/paper.md §4, found to match), as fractions.
PAPER_WAVE_PASSAGE = {
    (LOCOMOTIVE_LATERAL, 600.0): -0.191,
    (LOCOMOTIVE_LATERAL, 1800.0): -0.045,
    (LOCOMOTIVE_VERTICAL, 600.0): -0.048,
    (LOCOMOTIVE_VERTICAL, 1800.0): -0.020,
    (BRIDGE_LATERAL, 600.0): -0.323,
    (BRIDGE_LATERAL, 1800.0): -0.113,
    (BRIDGE_VERTICAL, 600.0): -0.389,
    (BRIDGE_VERTICAL, 1800.0): -0.237,
}
PAPER_LOCOMOTIVE_LATERAL_FREQUENCY = 3.6  # rad/s, Fig. 9
PAPER_BRIDGE_LATERAL_FREQUENCIES = {1: 15.38, 3: 17.55, 5: 22.63}  # rad/s, order of the lateral mode
PAPER_BRIDGE_VERTICAL_FREQUENCY = 11.42  # rad/s, first vertical mode
PAPER_FIG10_MODES = {600.0: {1, 3, 5}, 1200.0: {1, 3}, 1800.0: {1, 3}, math.inf: {1}}
PAPER_FIG12_PEAKS = {BRIDGE_LATERAL: 1000.0, BRIDGE_VERTICAL: 600.0}  # m/s
PAPER_FIG14_DIP = (220.0, 260.0)  # km/h

TABLE_TOLERANCE = 0.10  # ±10 percentage points
PEAK_FLOOR = 0.05
PEAK_RELATIVE_WINDOW = 0.03
LOCOMOTIVE_PEAK_WINDOW = 0.3  # rad/s
GROWTH_TOLERANCE = 0.01
MONOTONE_RANK = 0.7
BARELY_RATIO = 0.3
ALIKE_CORRELATION = 0.9
QUICK_GROWTH = 1.5


# Readings (docs/model.md §20) an entry depends on; a differing entry lists them with the values in effect.
READINGS = {
    "ground": "train.ground: off-bridge ground, moving with the free field (docs/model.md §3 reading) or rigid as "
              "in the paper (entry spikes)",
    "damping": "bridge.rayleigh_beta: 0.1583e-2 read for the printed 0.1583 (docs/model.md §4)",
    "coherence": "excitation.earthquake.coherence: Eq. 9 read as a coherence with a square root (docs/model.md §5)",
    "filter": "ωf/ωg of the Clough–Penzien filter: 0.1 of the printed 0.1…0.2 (docs/model.md §5)",
    "steady_start": "analysis.steady_start: irregularity responses started in their steady state (docs/model.md §8)",
    "sources": "excitation.sources: docs/paper.md §4 reads the table with both excitations; the locomotive's "
               "vertical entries need the irregularities",
}
ENTRY_READINGS = {
    "bridge_midpoint": ("damping", "coherence", "filter", "ground"),
    "locomotive": ("sources", "ground", "steady_start", "coherence", "damping", "filter"),
    "passenger": ("sources", "ground", "steady_start", "coherence", "damping", "filter"),
}



def relative_change(a: float, b: float) -> float:
    """a / b − 1 (a fraction)."""
    return a / b - 1.0 if b != 0 else math.nan


def curve_difference(sd_a: np.ndarray, sd_b: np.ndarray) -> float:
    """max_t |a − b| / max_t b on a shared time axis (NaN padding ignored)."""
    keep = np.isfinite(sd_a) & np.isfinite(sd_b)
    return float(np.max(np.abs(sd_a[keep] - sd_b[keep])) / np.max(sd_b[keep]))


def spectral_peaks(omega: np.ndarray, psd: np.ndarray, floor: float = PEAK_FLOOR) -> np.ndarray:
    """Frequencies (rad/s, ascending) of the local maxima of ``psd`` over ``omega`` that reach
    ``floor`` times its largest value; NaN padding ignored."""
    keep = np.isfinite(omega) & np.isfinite(psd)
    omega, psd = omega[keep], psd[keep]
    if psd.size < 3 or np.max(psd) <= 0:
        return np.array([])
    inner = (psd[1:-1] > psd[:-2]) & (psd[1:-1] >= psd[2:]) & (psd[1:-1] >= floor * np.max(psd))
    return omega[1:-1][inner]


def grows(x: np.ndarray, y: np.ndarray, tolerance: float = GROWTH_TOLERANCE) -> bool:
    """No drop between neighbouring x (sorted) larger than ``tolerance`` times max y."""
    order = np.argsort(x)
    steps = np.diff(np.asarray(y, dtype=float)[order])
    return bool(np.all(steps >= -tolerance * np.nanmax(y)))


def spearman(x, y) -> float:
    """Spearman rank correlation of two samples."""
    return float(spearmanr(x, y).statistic)


def relative_range(y) -> float:
    y = np.asarray(y, dtype=float)
    return float((np.max(y) - np.min(y)) / np.max(y))
