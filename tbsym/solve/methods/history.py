"""Deterministic time histories of a case: a recorded ground acceleration, a measured track
irregularity profile, or both, on the coupled train–bridge engine (issue 5).

Inputs
------
* Ground motion: a CSV file with the columns ``time`` (s), ``lateral`` and ``vertical`` (ground
  acceleration, y and z with z down; m/s², g or gal), a header row, one sample per row, times
  from 0 in a uniform step h; or PEER NGA AT2 files (in g), one per component. Read, converted to
  m/s² and bounded by :mod:`tbsym.solve.excitation.records`. It is the free-field motion of the left
  abutment; every foundation (and every wheelset on the ground, docs/model.md §3) sees it with the
  case's wave-passage lag x/ve.
  Velocity and displacement come from integrating the record with the acceleration taken
  piecewise linear between samples (trapezoidal velocity, ``d += h·v + h²(2a_n + a_{n+1})/6``).
  Baseline ("constant", the default): a constant is subtracted from the acceleration so that the
  velocity at the end of the record is zero (no drift of the ground afterwards; a permanent
  offset may remain); "none" integrates the record as it is. After the record the ground is quiet
  (zero acceleration, constant velocity), before t = 0 at rest.
* Irregularity: a CSV file with the columns ``x`` (m, strictly increasing, from the bridge's left
  end), ``ry`` (m), ``rtheta`` (rad), ``rz`` (m); a cubic spline gives values and derivatives
  (``ṙ = V·r′``, ``r̈ = V²·r″``). It must cover every position a wheelset passes during the run.

Time step: the case's ``analysis.dt`` if given, which must then be a whole multiple m·h of the
record's step (the analysis samples the record, it does not resample it); otherwise the largest
multiple of h not above the accuracy step 0.5/ω_max (ω_max the top of the case's excitation
bands), at least h. Without a record: ``analysis.dt`` or 0.5/ω_max of the irregularity band.
Duration: ``analysis.duration`` or until the last wheelset leaves the bridge.

Gravity is included as the mean: the train starts in static equilibrium under gravity (and under
the irregularity displacement at its starting positions) and the reported responses are total
absolute responses, gravity plus inputs. The gravity-only response is reported beside it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tbsym.errors import InputError, positive_finite
from tbsym.solve.config.case import STEP_PER_RADIAN, Case
from tbsym.solve.engine.engine import newmark
from tbsym.solve.io.files import staged_directory
from tbsym.solve.io.netcdf_files import write_netcdf
from tbsym.solve.excitation.inputs import GroundHistory, IrregularityProfiles, ProfileTable
from tbsym.solve.excitation.records import STEP_TOLERANCE, GroundRecord, read_columns, read_ground_motion, strictly_increasing
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.output_evaluator import OutputEvaluator

IRREGULARITY_COLUMNS = ("x", "ry", "rtheta", "rz")
IRREGULARITY_UNITS = {"x": "m", "ry": "m", "rtheta": "rad", "rz": "m"}
BASELINES = ("constant", "none")
HISTORY_CSV = "history.csv"
HISTORY_NC = "history.nc"
HISTORY_PNG = "history.png"


# --------------------------------------------------------------------------------------------
# Reading the input files
# --------------------------------------------------------------------------------------------


def read_irregularity(path) -> ProfileTable:
    """A :class:`~tbsym.solve.excitation.inputs.ProfileTable` from a CSV file with columns x (m, strictly
    increasing), ry (m), rtheta (rad), rz (m)."""
    data, lines = read_columns(path, IRREGULARITY_COLUMNS, IRREGULARITY_UNITS, "irregularity")
    strictly_increasing(path, "x", data["x"], lines, "m")
    return ProfileTable(data["x"], np.vstack([data["ry"], data["rtheta"], data["rz"]]), where=str(path))


def integrate_record(record: GroundRecord, until: float, baseline: str = "constant", *,
                     foundation_x=(0.0,), apparent_velocity: float = np.inf) -> GroundHistory:
    """Ground displacement, velocity and acceleration of ``record`` up to ``until`` (s), as a
    one-column :class:`~tbsym.solve.excitation.inputs.GroundHistory` (m, m/s, m/s²) of the left
    abutment, read by the foundations at ``foundation_x`` (m) with the lag x/ve
    (``apparent_velocity`` m/s).

    Acceleration piecewise linear between samples: ``v_{n+1} = v_n + h(a_n + a_{n+1})/2``,
    ``d_{n+1} = d_n + h·v_n + h²(2a_n + a_{n+1})/6``, from rest at t = 0. ``baseline`` "constant"
    first subtracts the constant acceleration that brings the end-of-record velocity to zero;
    "none" leaves the record as it is. Past the record: zero acceleration, constant velocity.
    """
    if baseline not in BASELINES:
        raise InputError(f"baseline = {baseline!r}: allowed {', '.join(BASELINES)}")
    h = record.dt
    a = np.array(record.acceleration, dtype=float)
    if baseline == "constant":
        a = a - (np.sum(a[:, 1:] + a[:, :-1], axis=1) * h / 2 / record.duration)[:, None]
    velocity = np.concatenate([np.zeros((2, 1)), np.cumsum(h * (a[:, 1:] + a[:, :-1]) / 2, axis=1)], axis=1)
    steps = h * velocity[:, :-1] + h * h * (2 * a[:, :-1] + a[:, 1:]) / 6
    displacement = np.concatenate([np.zeros((2, 1)), np.cumsum(steps, axis=1)], axis=1)
    # quiet after the record: zero acceleration, the final velocity kept, up to `until` and the
    # four samples the cubic interpolation reads
    n_pad = max(int(np.ceil(until / h - 1e-9)) + 3 - a.shape[1], 0)
    later = h * np.arange(1, n_pad + 1)
    acceleration = np.concatenate([a, np.zeros((2, n_pad))], axis=1)
    velocity = np.concatenate([velocity, np.repeat(velocity[:, -1:], n_pad, axis=1)], axis=1)
    displacement = np.concatenate([displacement, displacement[:, -1:] + velocity[:, -1:] * later], axis=1)
    return GroundHistory(h, displacement[:, :, None], velocity[:, :, None], acceleration[:, :, None],
                         np.asarray(foundation_x, dtype=float), float(apparent_velocity))


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


@dataclass
class HistoryResult:
    """Time histories of a case's named outputs. ``time`` (nt,) s; ``response`` (n_out, nt) total
    absolute response (gravity + inputs) and ``gravity`` (n_out, nt) the gravity-only response,
    each in the output's unit (``units``)."""

    time: np.ndarray
    outputs: tuple[str, ...]
    units: tuple[str, ...]
    response: np.ndarray
    gravity: np.ndarray
    attrs: dict = field(default_factory=dict)
    record: GroundRecord | None = None  # the ground-acceleration input, for the figure

    def histories(self) -> dict[str, np.ndarray]:
        """``{"time": t, name: total response, …}`` (s and each output's unit)."""
        return {"time": self.time, **{name: self.response[i] for i, name in enumerate(self.outputs)}}


def analysis_step(case: Case, record: GroundRecord | None, irregularity: bool,
                  dt: float | None = None) -> tuple[float, float]:
    """The analysis time step (s) and ω_max (rad/s, the top of the excitation bands): the step is
    ``dt`` or the case's, which must be a whole multiple of the record's step, else the largest
    multiple of it not above 0.5/ω_max (module docstring)."""
    requested = dt if dt is not None else case.dt
    if requested is not None:
        requested = positive_finite("analysis.dt", requested)
    bands = []
    if record is not None:
        bands.append(case.earthquake.band[1])
    if irregularity:
        bands.append(case.irregularity.time_band(case.speed)[1])
    omega_max = max(bands)
    accuracy_step = STEP_PER_RADIAN / omega_max
    if record is None:
        return (requested if requested is not None else accuracy_step), omega_max
    h = record.dt
    if requested is None:
        return h * max(1, math.floor(accuracy_step / h * (1 + 1e-9))), omega_max
    ratio = requested / h
    if round(ratio) < 1 or abs(ratio - round(ratio)) > STEP_TOLERANCE * ratio:
        raise InputError(
            f"{record.source}: time step {h:.9g} s does not divide the analysis step analysis.dt = {requested:.9g} s; "
            f"expected analysis.dt = m × {h:.9g} s (m = 1, 2, …) or a record sampled at a divisor of it"
        )
    return h * round(ratio), omega_max


def _check_route(profile: ProfileTable, train, t_end: float, source: str) -> None:
    """The profile must describe the track under every wheelset over the whole run."""
    if train.n_vehicles == 0:
        return
    low = float(train.wheelset_x(0.0).min())
    high = float(train.wheelset_x(t_end).max())
    covered = profile.x_range
    if covered[0] > low + 1e-9 or covered[1] < high - 1e-9:
        raise InputError(
            f"{source}: x covers [{covered[0]:g}, {covered[1]:g}] m but the wheelsets run over "
            f"[{low:g}, {high:g}] m during the analysis (a {train.length:g} m train starting "
            f"{train.lead_in:g} m before the bridge, until t = {t_end:g} s); extend the profile "
            "(with zeros if need be) or shorten analysis.duration"
        )


def run_history(case: Case, ground_motion=None, irregularity=None, *, dt: float | None = None,
                baseline: str = "constant", progress=None) -> HistoryResult:
    """Deterministic response of ``case`` to a recorded ground motion and/or an irregularity profile.

    ``ground_motion``: a CSV path or a :class:`GroundRecord` (left-abutment acceleration, m/s²);
    ``irregularity``: a CSV path or a :class:`~tbsym.solve.excitation.inputs.ProfileTable`; at least one.
    ``dt`` (s) overrides the case's analysis step; ``baseline`` see :func:`integrate_record`;
    ``progress(step, n_steps)`` is called every step if given. The case's own random excitation
    settings are not used, except the apparent wave velocity ve and the bands that set the default
    step. Raises InputError on bad input and NonFiniteStateError (naming the time and the state
    quantity) if the integration blows up.
    """
    from tbsym import __version__
    from tbsym.solve.methods.runner import build_model, integration_guard, time_axis

    if ground_motion is None and irregularity is None:
        raise InputError("history: no input; give a ground-motion file, an irregularity file or both")
    if baseline not in BASELINES:
        raise InputError(f"baseline = {baseline!r}: allowed {', '.join(BASELINES)}")
    record = ground_motion if isinstance(ground_motion, GroundRecord) or ground_motion is None \
        else read_ground_motion(ground_motion)
    profile = irregularity if isinstance(irregularity, ProfileTable) or irregularity is None \
        else read_irregularity(irregularity)
    step_size, omega_max = analysis_step(case, record, profile is not None, dt)
    # the step as the user knows it, for a refusal by time_axis (the model's case carries it as dt)
    step_source = None if (dt if dt is not None else case.dt) is not None else (
        f"the analysis step Δt = {step_size:g} s (the largest multiple of the record's step {record.dt:g} s "
        "not above 0.5/ω_max of the excitation bands)" if record is not None else
        f"the default step Δt = {step_size:.4g} s (0.5/ω_max of the excitation bands)")
    model = build_model(replace(case, dt=step_size), assessment=False)  # outputs as named
    t = time_axis(model, omega_max, step_source)  # warns if the step is coarse for ω_max
    system, train = model.system, model.train
    profile_source = str(irregularity) if not isinstance(irregularity, ProfileTable) else "<memory>"
    if profile is not None:
        _check_route(profile, train, float(t[-1]), profile_source)

    ve = case.earthquake.apparent_velocity
    inputs = []
    if record is not None:
        inputs.append(integrate_record(record, float(t[-1]), baseline, foundation_x=system.bridge.foundation_x,
                                       apparent_velocity=ve))
    # without vehicles an irregularity loads nothing
    track = IrregularityProfiles(profile, train.speed) if profile is not None and train.n_vehicles else None
    if track is not None:
        inputs.append(track)
    # a column per input, then gravity alone: the total is the mean plus the inputs' responses
    problem = TrainBridgeProblem(system, inputs, gravity=True)
    evaluator = OutputEvaluator(system, model.outputs)
    t0 = float(t[0])
    problem.start(t0)
    # Start in static equilibrium under gravity and under the irregularity's displacement under
    # the wheelsets at t = 0; the ground starts at rest.
    u0 = np.zeros((system.n_dof, problem.n_columns))
    if track is not None:
        state = problem.at(t0)
        r = track.at(state.contact.x)[0]
        u0[:, problem.column_slices[-1]] = np.linalg.solve(
            state.matrices.K, system.irregularity_load(state.matrices, r, 0 * r, 0 * r))

    outputs = model.outputs
    response = np.zeros((len(outputs), t.size))
    gravity = np.zeros((len(outputs), t.size))

    def observe(k, time, y):
        extra = problem.input_outputs(evaluator, time)
        if extra is not None:
            y = y + extra
        mean = y[:, problem.gravity_column] + problem.mean_offset(evaluator, time)
        gravity[:, k] = mean
        response[:, k] = mean + y[:, : problem.n_input_columns].sum(axis=1)
        if progress is not None:
            progress(k, t.size)

    with integration_guard(model, float(step_size)):  # names the DOF (TrainBridgeSystem.dof_name) and the likely cause
        newmark(problem, t, u0, None, outputs=problem.output_rows(evaluator), observe_outputs=observe,
                gamma=case.newmark_gamma, beta=case.newmark_beta)
    attrs = {
        "tbsym_version": __version__,
        "case_name": case.name,
        "case_toml": case.text,
        "ground_motion": record.source if record is not None else "",
        "irregularity": profile_source if profile is not None else "",
        "dt_s": float(step_size),
        "record_dt_s": float(record.dt) if record is not None else 0.0,
        "baseline": baseline if record is not None else "",
        "integration": "acceleration piecewise linear between record samples (trapezoidal velocity)",
        "apparent_velocity_m_s": float(ve),
        "ground": case.ground,
        "gravity": "included: total = gravity mean + response to the inputs; gravity alone in 'gravity'",
        "newmark_gamma": float(case.newmark_gamma),
        "newmark_beta": float(case.newmark_beta),
    }
    return HistoryResult(
        time=t, outputs=tuple(o.name for o in outputs), units=tuple(o.unit for o in outputs),
        response=response, gravity=gravity, attrs=attrs, record=record,
    )


# --------------------------------------------------------------------------------------------
# On disk
# --------------------------------------------------------------------------------------------


def to_dataset(result: HistoryResult):
    """An xarray Dataset (``history.nc``): ``response`` and ``gravity`` (output, time) in each
    output's unit, the coordinates ``time`` (s), ``output`` and ``unit`` (output; UDUNITS-parsable),
    the CF attributes (:func:`~tbsym.solve.io.netcdf_files.cf_attributes`, no time stamp) and the
    run's attributes (numbers typed, anything else as text)."""
    import xarray as xr

    from tbsym import __version__
    from tbsym.solve.io.netcdf_files import cf_attributes, udunits, unit_attributes

    attrs = {key: (value if isinstance(value, (str, int, float)) else str(value)) for key, value in result.attrs.items()}
    inputs = " and ".join(name for name, key in (("a recorded ground motion", "ground_motion"),
                                                  ("a measured irregularity profile", "irregularity"))
                          if attrs.get(key)) or "gravity alone"
    attrs = cf_attributes(
        title=f"Deterministic time histories of a train crossing a bridge under {inputs}",
        history=f"written by tbsym {__version__} (`tbsym history` or tbsym.history); no time stamp",
        source=f"tbsym {__version__}, Newmark integration of the coupled train-bridge system",
    ) | attrs
    in_unit = unit_attributes([udunits(unit) for unit in result.units], "unit")
    return xr.Dataset(
        {
            "response": (("output", "time"), result.response,
                         {"long_name": "total absolute response: gravity mean + inputs", **in_unit}),
            "gravity": (("output", "time"), result.gravity,
                        {"long_name": "response to gravity alone (the mean)", **in_unit}),
        },
        coords={
            "time": ("time", result.time, {"units": "s", "long_name": "time from the start of the run"}),
            "output": ("output", np.array(result.outputs, dtype=object), {"long_name": "response quantity"}),
            "unit": ("output", np.array(result.units, dtype=object),
                     {"long_name": "SI unit of the output (UDUNITS-parsable)"}),
        },
        attrs=attrs,
    )


def write_csv(result: HistoryResult, path) -> None:
    """``time [s]`` then one column ``name [unit]`` per output: the total response."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time [s]"] + [f"{name} [{unit}]" for name, unit in zip(result.outputs, result.units)])
        for k, time in enumerate(result.time):
            writer.writerow([f"{time:.10g}"] + [f"{value:.10g}" for value in result.response[:, k]])


def plot_history(result: HistoryResult, path, outputs=None) -> None:
    """``history.png``: a panel per output (default all; else those named in ``outputs``) over
    time (s), the total response and, dashed, gravity alone, and the input ground acceleration
    under them (:func:`tbsym.solve.io.history_figure.plot_history`)."""
    from tbsym.solve.io.history_figure import plot_history as draw

    chosen = list(result.outputs) if outputs is None else list(outputs)
    missing = [name for name in chosen if name not in result.outputs]
    if missing:
        raise InputError(f"figure outputs {missing}: not outputs of this history; it has {list(result.outputs)}")
    rows = [result.outputs.index(name) for name in chosen]
    record = result.record
    draw(result.time, chosen, [result.units[k] for k in rows], result.response[rows], result.gravity[rows], path,
         record_acceleration=None if record is None else record.acceleration,
         record_dt=None if record is None else record.dt,
         record_label="" if record is None else f"ground acceleration of the left abutment, {record.source}")


def write_history(result: HistoryResult, directory, *, overwrite: bool = False, figure_outputs=None) -> Path:
    """Write ``DIR/history.csv``, ``DIR/history.nc`` (netCDF4,
    :func:`~tbsym.solve.io.netcdf_files.write_netcdf`) and ``DIR/history.png`` (of
    ``figure_outputs``, default all): all into a staging folder first, published in one step
    (:func:`~tbsym.solve.io.files.staged_directory`), so an error or a kill leaves ``DIR`` as it was.
    ``DIR`` must be new or empty or, with ``overwrite``, an earlier tbsym result, which is then
    replaced as a whole. Returns ``DIR``; InputError naming it if it is refused or cannot be
    written."""
    directory = Path(directory)
    with staged_directory(directory, "history", overwrite=bool(overwrite), field="--out") as staging:
        plot_history(result, staging / HISTORY_PNG, figure_outputs)
        write_csv(result, staging / HISTORY_CSV)
        write_netcdf(to_dataset(result), staging / HISTORY_NC)
    return directory
