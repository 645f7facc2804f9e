"""The defaults of a case file, in one place: data only, SI units, each value with its unit.

Every key of a case file is optional; an absent key takes its value here, and these values
are the paper's Sect. 6.1 case (``tbsym/data/cases/sect61.toml`` states them again, as
documentation; a test holds the two equal). The case reader (:mod:`tbsym.solve.config.case`) and the
classes it hands the earthquake tables to (:class:`~tbsym.solve.excitation.ground_motion.GroundMotion`,
:class:`~tbsym.solve.excitation.modulation.Modulation`) take them from here. ``tbsym case [CASE]`` prints a
case with every default filled in.

Defaults that live with their model, one home each, and are not repeated here:

- the bridge (``[bridge]``): the fields of :class:`tbsym.solve.model.bridge.BridgeSpec`, ``Section.paper``
  and ``PierSection.paper``;
- the vehicles: their files, ``tbsym/data/vehicles/*.toml``;
- the running-safety limits ``assessment.derailment_limit`` (0.8) and ``unloading_limit`` (0.6):
  ``DEFAULT_DERAILMENT_LIMIT`` and ``DEFAULT_UNLOADING_LIMIT`` of :mod:`tbsym.solve.model.assessment_spec`,
  with the standards they come from;
- the irregularity band ``excitation.irregularity.band``: ``DEFAULT_TRACK_BAND`` of
  :mod:`tbsym.solve.excitation.spectra`, [0.01, 0.4]·2π rad/m;
- the output points ``locomotive`` (vehicle 1), ``passenger`` (vehicle 6) and ``bridge_midpoint``
  (x = L/2), which follow the train and the bridge (``tbsym.solve.config.case``).

Keys without a value (``analysis.dt``, ``analysis.duration``, ``excitation.earthquake.target_pga``,
``peak_factor``, ``coherency``, ``sites``) are absent here: their default is "from the run" or
"none" (see :data:`NO_VALUE`).

Not to be modified: the tables are shared; copy before changing.
"""

from __future__ import annotations

#: The paper's China-Star train (Sect. 6, Table 2), front first: a locomotive, nine passenger
#: coaches, a locomotive. The one place its composition is written.
CHINA_STAR = ("locomotive",) + ("coach",) * 9 + ("locomotive",)

#: The excitation sources a case may name, in their order.
SOURCES = ("earthquake", "irregularity")

#: The outputs of the paper's Sect. 6 (the case keeps those whose points its train has).
OUTPUTS = (
    "locomotive.lateral_acceleration",
    "locomotive.vertical_acceleration",
    "passenger.lateral_acceleration",
    "passenger.vertical_acceleration",
    "bridge_midpoint.lateral_displacement",
    "bridge_midpoint.vertical_displacement",
    "bridge_midpoint.lateral_acceleration",
    "bridge_midpoint.vertical_acceleration",
)

#: The lateral–vertical factor ρ of Eq. (9) as the paper's parameter studies (Sects. 6.2–6.3)
#: read it, S_hv = S_vh = 0.6·sqrt(S_hh·S_vv): the default of a :class:`GroundMotion` built in
#: code. A case file's default is Sect. 6.1's, ``CASE["excitation"]["earthquake"]["coherence"]``
#: = 0 (no cross-PSD); ``tbsym/data/cases/sect62.toml`` sets 0.6.
EQ9_COHERENCE = 0.6

#: The earthquake of Sect. 6 (Eqs. 8, 43, 44): the defaults of an ``[excitation.earthquake]``
#: table and of ``GroundMotion.paper``. Readings: docs/model.md §5.
EARTHQUAKE = {
    "coherence": 0.0,               # –, ρ of Eq. (9) in [−1, 1]; Sect. 6.1: no cross-PSD
    "apparent_velocity": 1000.0,    # m/s, ve of the wave passage ("inf": uniform input)
    "band": (1.0, 80.0),            # rad/s, no power outside
    "S0h": 3.64e-4,                 # m²/s³, lateral intensity, taken as two-sided (reading)
    "omega_gh": 17.95,              # rad/s, lateral ground frequency
    "zeta_gh": 0.72,                # –, lateral ground damping (also of the filter, ζfh = ζgh)
    "filter_ratio": 0.1,            # –, ωfh/ωgh (reading; the paper allows 0.1…0.2)
    "vertical_intensity_ratio": 0.218,  # –, S0v/S0h, Eq. (44)
    "vertical_frequency_ratio": 1.58,   # –, ωgv/ωgh, Eq. (44)
    "modulation": {                 # ge(t) of Eq. (8)
        "tb": 0.8,                  # s, end of the rise
        "tc": 7.0,                  # s, end of the strong phase ("inf": none)
        "c": 0.35,                  # 1/s, decay rate
    },
}

#: Variance share of the 2N × 2N foundation cross-PSD matrix left out per frequency by the
#: pseudo excitations of a spatially varying earthquake (–; applies with coherency or sites).
TRUNCATION = 1e-3

#: A case file's defaults, table by table as the file has them (see the module notes for the
#: tables that are not here: [bridge], the limits of [assessment], the irregularity band).
CASE = {
    "train": {
        "vehicles": CHINA_STAR,     # names of built-in vehicles or .toml paths, front first
        "speed": 50.0,              # m/s (180 km/h; a file may give speed_kmh instead)
        "lead_in": 50.0,            # m, train front to the bridge's left end at t = 0
        "ground": "moving",         # or "rigid" (the paper's reading)
    },
    "excitation": {
        "sources": SOURCES,
        "earthquake": EARTHQUAKE,
        "irregularity": {
            "kind": "german_high",  # or "german_low"
        },
    },
    "analysis": {
        "steady_start": True,       # irregularity responses start in their steady state
        "prewarp": True,            # PEM columns answered by the transfer function at their own ω
        "newmark_gamma": 0.5,       # –, average acceleration
        "newmark_beta": 0.25,       # –
        "allow_negative_numerical_damping": False,  # newmark_gamma < ½ refused
        "precision": "single",      # the engine's per-step product in float32 ("double")
        "psd_times": (),            # s, PSDs kept at these times (besides every psd_decimation steps)
        "psd_decimation": 16,       # steps between kept PSDs (0.19 s on the default step)
    },
    "grid": {
        "n_base": 30,               # frequency nodes spread over each band
        "points_per_halfwidth": 0.5,   # nodes per half-power half-width ζω at each resonance
    },
    "outputs": {
        "names": OUTPUTS,
    },
    "assessment": {
        "enabled": True,
        "vehicles": (1,),           # 1-based; () for a train without vehicles
        "comfort": True,            # Sperling and ISO 2631-1 of the car bodies
    },
}

#: Keys whose default is no value: what happens without them.
NO_VALUE = {
    "analysis.dt": "1.5/ω_max of the run (s); 0.5/ω_max with prewarp = false or other Newmark parameters",
    "analysis.duration": "until the last wheelset leaves the bridge (s)",
    "excitation.earthquake.target_pga": "the intensities as given, unscaled",
    "excitation.earthquake.peak_factor": "Davenport's, from the strong phase (with target_pga)",
    "excitation.earthquake.coherency": "none: wave passage alone, the 2 × 2 spectra of Eq. (9)",
    "excitation.earthquake.sites": "none: one site",
    "excitation.earthquake.spectrum": "none: the Clough–Penzien parameters (a design spectrum instead: README)",
}

#: The unit of every case-file key that has one (dotted path; ``*`` stands for any name).
UNITS = {
    "bridge.spans": "m",
    "bridge.pier_height": "m",
    "bridge.rayleigh_alpha": "1/s",
    "bridge.rayleigh_beta": "s",
    "bridge.*.area": "m²",
    "bridge.*.I_lateral": "m⁴",
    "bridge.*.I_vertical": "m⁴",
    "bridge.*.I_longitudinal": "m⁴",
    "bridge.*.torsion_constant": "m⁴",
    "bridge.*.youngs_modulus": "Pa",
    "bridge.*.density": "kg/m³",
    "train.speed": "m/s",
    "train.lead_in": "m",
    "excitation.earthquake.apparent_velocity": "m/s",
    "excitation.earthquake.band": "rad/s",
    "excitation.earthquake.S0h": "m²/s³",
    "excitation.earthquake.omega_gh": "rad/s",
    "excitation.earthquake.target_pga": "m/s²",
    "excitation.earthquake.truncation": "variance share",
    "excitation.earthquake.spectrum.ag": "g",
    "excitation.earthquake.spectrum.basic_acceleration_g": "g",
    "excitation.earthquake.spectrum.duration": "s",
    "excitation.earthquake.spectrum.periods": "s",
    "excitation.earthquake.spectrum.sa": "m/s²",
    "excitation.earthquake.modulation.tb": "s",
    "excitation.earthquake.modulation.tc": "s",
    "excitation.earthquake.modulation.c": "1/s",
    "excitation.earthquake.*.S0": "m²/s³",
    "excitation.earthquake.*.omega_g": "rad/s",
    "excitation.earthquake.*.omega_f": "rad/s",
    "excitation.earthquake.coherency.k": "m",
    "excitation.earthquake.coherency.omega0": "rad/s",
    "excitation.irregularity.band": "rad/m",
    "analysis.dt": "s",
    "analysis.duration": "s",
    "analysis.psd_times": "s",
    "outputs.points.*.x": "m",
    "assessment.thresholds.*": "the output's unit",
}
