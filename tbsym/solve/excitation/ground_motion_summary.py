"""What an earthquake input is, before a train runs over it: PSDs, target and implied spectra, samples.

:func:`ground_motion_summary` takes a :class:`~tbsym.solve.excitation.ground_motion.GroundMotion`
(a case's earthquake) and gives, per component (lateral, vertical):

- the two-sided PSD (m²/s³) on a geometric grid over the band (rad/s);
- the target pseudo-acceleration spectrum Sa (m/s²): the design spectrum the PSDs were matched to
  (``motion.design``), or, for the paper's Clough–Penzien earthquake, which has no code target,
  its own implied spectrum;
- the spectrum the PSD implies (:func:`~tbsym.solve.excitation.spectrum_compatible.implied_spectrum`:
  expected peaks of oscillators at rest under the PSD with the motion's modulation, to the end of
  the record; :mod:`~tbsym.solve.excitation.modulated_oscillators`);
- the mean response spectrum of ``n_samples`` seeded samples of the motion at one foundation,
  with the motion's modulation (``GroundMotion.sample``, the samples Monte Carlo uses), each
  followed by 2π/ω_low of zeros so that the oscillators' free vibration counts, as in a record;
- a Clough–Penzien fit to the lateral target (:func:`~tbsym.solve.excitation.psd_fit.fit_clough_penzien`).

The implied spectra use the modulation when it ends (finite tc, c > 0), else a window of the
design's ``duration`` or the modulation's strong phase tc − tb; the damping is the design's,
else 5 %. Periods: :data:`PERIODS` (0.05–4 s); the
band limits the PSD to periods above 2π/ω_high (0.079 s for 80 rad/s), so the implied spectrum
falls below a code spectrum at the shortest periods. Units SI throughout.
"""

from __future__ import annotations

import math

import numpy as np

from tbsym.errors import InputError
from tbsym.solve.excitation.design_spectra import tabulated
from tbsym.solve.excitation.ground_motion import GroundMotion
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.excitation.psd_fit import fit_clough_penzien
from tbsym.solve.excitation.sdof_response import response_spectrum
from tbsym.solve.excitation.spectrum_compatible import StrongPhaseWindow, default_record_length, implied_spectrum
from tbsym.validation import check_integer

#: Periods (s) of the spectra written: geometric over 0.05–4 s.
PERIODS = np.geomspace(0.05, 4.0, 60)
#: Nodes of the PSD written (geometric over the band).
PSD_NODES = 400
#: Time step (s) of the samples: 0.005 s resolves the band's 80 rad/s with 16 points a cycle.
SAMPLE_DT = 0.005
DEFAULT_DAMPING = 0.05
COMPONENTS = ("lateral", "vertical")


def _duration(motion: GroundMotion) -> float:
    if motion.design is not None:
        return float(motion.design.duration)
    modulation = motion.modulation
    if isinstance(modulation, Modulation) and math.isfinite(modulation.tc):
        return float(modulation.tc - modulation.tb)
    raise InputError("modulation = 'none': expected a modulation with a strong phase (tb, tc) to take the "
                     "duration of the implied spectrum from, or a design spectrum with its duration")


def _envelope(motion: GroundMotion, duration: float):
    """The envelope of the motion's records for the implied spectra: its modulation when that
    ends, else a window of the duration (s)."""
    modulation = motion.modulation
    return modulation if isinstance(modulation, Modulation) and modulation.ends else StrongPhaseWindow(duration)


def ground_motion_summary(motion: GroundMotion, n_samples: int = 50, seed: int = 1) -> dict:
    """The summary of ``motion`` (module notes) as plain values (lists, floats; NaN where a target
    is not defined), ready for JSON; ``n_samples`` ≥ 1 seeded samples (sample i depends on
    ``seed`` and i only)."""
    n_samples = check_integer("--samples", n_samples, 1)
    seed = check_integer("--seed", seed, 0)
    design = motion.design
    damping = float(design.horizontal.damping) if design is not None else DEFAULT_DAMPING
    duration = _duration(motion)
    band = tuple(float(b) for b in motion.band)
    omega = np.geomspace(band[0], band[1], PSD_NODES)
    periods = PERIODS
    spectra = {c: getattr(motion, c) for c in COMPONENTS}
    envelope = _envelope(motion, duration)
    implied = {c: implied_spectrum(spectra[c].psd, periods, damping, duration, band=band, modulation=envelope)
               for c in COMPONENTS}
    if design is not None:
        low, high = design.horizontal.period_range
        inside = (periods >= low) & (periods <= high)
        target = {c: np.full(periods.shape, np.nan) for c in COMPONENTS}
        target["lateral"][inside] = design.horizontal.pseudo_acceleration(periods[inside])
        target["vertical"][inside] = design.vertical_target(periods[inside])
        target_label = design.horizontal.label
        unverified = list(design.unverified)
    else:
        target = dict(implied)
        target_label = "implied spectrum of the Clough-Penzien PSD (no code target)"
        unverified = []

    # the samples: foundation 0 of the motion (modulated), then zeros for the free vibration
    end = default_record_length(_envelope(motion, duration), duration, band)
    t = np.arange(int(math.floor(end / SAMPLE_DT)) + 1) * SAMPLE_DT
    accelerations = motion.sample(t, np.array([0.0]), n_samples, seed, quantities=("acceleration",)).acceleration
    sample_mean = {c: response_spectrum(accelerations[:, 0, k], SAMPLE_DT, periods, damping).mean(axis=0)
                   for k, c in enumerate(COMPONENTS)}

    inside = np.isfinite(target["lateral"]) & (target["lateral"] > 0.0)
    fit = fit_clough_penzien(tabulated(periods[inside], target["lateral"][inside], damping=damping,
                                       label=target_label), duration, damping, periods=periods[inside]
                             [(periods[inside] >= 0.1) & (periods[inside] <= 4.0)], band=band)

    def ratio_error(a, b, low=0.1, high=4.0):
        keep = (periods >= low) & (periods <= high) & np.isfinite(b) & (b > 0)
        return float(np.max(np.abs(a[keep] / b[keep] - 1.0))) if np.any(keep) else math.nan

    components = {}
    for c in COMPONENTS:
        components[c] = {
            "psd_m2_s3": spectra[c].psd(omega).tolist(),
            "target_sa_m_s2": target[c].tolist(),
            "implied_sa_m_s2": implied[c].tolist(),
            "samples_mean_sa_m_s2": sample_mean[c].tolist(),
            "implied_vs_target_max_relative_error_0.1_4s": ratio_error(implied[c], target[c]),
            "samples_vs_target_max_relative_error_0.1_4s": ratio_error(sample_mean[c], target[c]),
        }
    lateral_kind = "design spectrum" if design is not None else "Clough-Penzien parameters"
    return {
        "earthquake": lateral_kind,
        "target": target_label,
        "vertical_target": (design.vertical.label if design is not None and design.vertical is not None
                            else f"{design.vertical_ratio:g} x horizontal" if design is not None else "none"),
        "damping": damping,
        "duration_s": duration,
        "band_rad_s": list(band),
        "modulation": repr(motion.modulation),
        "conventions": "SI; PSD two-sided in omega (rad/s), m^2/s^3; Sa pseudo-spectral acceleration, m/s^2",
        "periods_s": periods.tolist(),
        "omega_rad_s": omega.tolist(),
        "samples": {"n_samples": n_samples, "seed": seed, "dt_s": SAMPLE_DT, "record_length_s": float(t[-1]),
                    "foundation": 0},
        "lateral": components["lateral"],
        "vertical": components["vertical"],
        "design": design.summary() if design is not None else None,
        "clough_penzien_fit": fit.to_dict(),
        "unverified": unverified,
    }
