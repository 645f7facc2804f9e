"""From a validated :class:`~tbsym.solve.config.case.Case` to a result: model, grids, time axis, PEM run.

Stability of the integration (issue 15) is settled here, where the model and Δt are known:

* :func:`time_axis` refuses, before anything runs, a step that Newmark's method cannot integrate:
  ``Δt·ω_max > Ω_crit`` (:func:`~tbsym.solve.engine.newmark_stability.newmark_stability_limit`; only for
  γ ≥ ½, β < γ/2), and ``newmark_gamma < ½`` (every mode grows) unless the case sets
  ``analysis.allow_negative_numerical_damping = true``. ω_max is :func:`frequency_bound`, an upper
  bound of the coupled train–bridge system's natural frequencies at every instant.
* :func:`integration_guard` around a run bounds every state displacement to
  :data:`DISPLACEMENT_LIMIT` (m, rad; for a bridge mode the modal amplitude that moves some
  bridge DOF that far) and turns a blow-up into one line naming the time, the DOF and the likely
  cause.
"""

from __future__ import annotations

import math
import time as clock
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import block_diag, eigh, eigvalsh

from tbsym import __version__
from tbsym.errors import InputError
from tbsym.solve.config.sources import case_sources
from tbsym.solve.excitation.sources import RandomSource
from tbsym.solve.methods.analysis import pem
from tbsym.solve.model.bridge import BridgeModel, build_bridge
from tbsym.solve.config.case import STEP_PER_RADIAN, Case, step_per_radian
from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.engine.newmark_stability import (NonFiniteStateError, bounded_displacements,
                                           newmark_spectral_radius, newmark_stability_limit)
from tbsym.solve.engine.frequency import FrequencyGrid, refined_grid
from tbsym.solve.model.response import Output, parse_output
from tbsym.solve.io.results import RandomResponse
from tbsym.solve.methods.pem import nearest_steps, union_psd
from tbsym.solve.model.train import Train

# Largest displacement (m) or rotation (rad) of any DOF a run may reach: a thousand times the
# largest legitimate motion (a vehicle carried by a strong earthquake's ground displacement, a
# metre at most) and reached within a few steps once an instability grows; see integration_guard.
DISPLACEMENT_LIMIT = 1.0e3


@dataclass
class Model:
    """The numeric model of a case and the random sources that drive it."""

    case: Case
    bridge: BridgeModel
    train: Train
    system: TrainBridgeSystem
    outputs: list[Output]
    sources: list[RandomSource]


def build_model(case: Case, assessment: bool = True, sources: list[RandomSource] | None = None) -> Model:
    """Bridge, train, coupled system and named outputs of ``case``: its own, then (``assessment``)
    the wheel forces its running-safety assessment needs; ``sources`` the random sources (default
    those the case names, :func:`~tbsym.solve.config.sources.case_sources`)."""
    bridge = build_bridge(case.bridge)
    train = Train.from_names(case.vehicles, case.speed, case.lead_in)
    system = TrainBridgeSystem(bridge, train, case.ground)
    limit = case.assessment.derailment_limit
    outputs = [parse_output(name, case.points, train.n_vehicles, bridge.length, limit,
                            n_piers=bridge.n_piers, n_bearings=bridge.n_bearings)
               for name in dict.fromkeys((*case.outputs, *(case.assessment.contact_outputs() if assessment else ())))]
    sources = case_sources(case) if sources is None else list(sources)
    if len({source.name for source in sources}) != len(sources):
        raise ValueError(f"sources: the names {[source.name for source in sources]} are not distinct")
    return Model(case, bridge, train, system, outputs, sources)


def vehicle_types(model: Model) -> list:
    """The train's distinct vehicle types (by name), front first."""
    distinct = {}
    for vehicle in model.train.vehicles:
        distinct.setdefault(vehicle.name, vehicle)
    return list(distinct.values())


def natural_modes(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies (rad/s) and damping ratios of the bridge and of every vehicle type
    (wheelsets held): the resonances the frequency grids refine around."""
    omegas = [model.bridge.omega]
    zetas = [model.bridge.damping_ratio]
    for vehicle in vehicle_types(model):
        m = vehicle.matrices
        eigenvalues, shapes = eigh(m.Kvv, m.Mvv)
        omega = np.sqrt(np.clip(eigenvalues, 0.0, None))
        modal_c = np.einsum("im,ij,jm->m", shapes, m.Cvv, shapes)
        omegas.append(omega)
        zetas.append(modal_c / (2.0 * np.maximum(omega, 1e-12)))
    return np.concatenate(omegas), np.concatenate(zetas)


def frequency_bound(model: Model) -> tuple[float, str]:
    """ω_max (rad/s): an upper bound of every natural frequency of the coupled train–bridge
    system at every instant, with a phrase saying what sets it.

    The coupled matrices (tbsym.solve.model.coupled) are ``K(t) = K_b + Σ_i P_iᵀ·K_i·P_i`` and
    ``M(t) = M_b + Σ_i P_iᵀ·M_i·P_i``: the bridge's modal diag(ω²) and I, plus for each vehicle
    ``K_i = [[Kvv, Kvd], [Kdv, Kdd]]``, ``M_i = diag(Mvv, Mdd)`` in its 15 coordinates and the
    deck points under its wheelsets, which ``P_i`` maps from the state (``G_i(t)``, zero off the
    bridge). A Rayleigh quotient of such sums is at most the largest quotient of its terms, so
    ω_max² ≤ max(ω_bridge², λ_max(K_i, M_i)): the vehicle's modes with its wheelsets free
    (carrying their own mass) bound what it adds at any contact state. The bound is attained
    when the bridge's highest kept mode dominates (the paper's 60 modes) and exceeds the
    instantaneous value by up to ~30 % when a vehicle does (a wheelset on its primary
    suspension against a stiffer deck) — on the safe side.
    """
    bridge_max = float(model.bridge.omega.max()) if model.bridge.omega.size else 0.0
    best, what = bridge_max, f"the bridge's highest kept mode ({model.bridge.n_modes} modes)"
    for vehicle in vehicle_types(model):
        m = vehicle.matrices
        stiffness = np.block([[m.Kvv, m.Kvd], [m.Kvd.T, m.Kdd]])
        omega = math.sqrt(max(float(eigvalsh(stiffness, block_diag(m.Mvv, m.Mdd))[-1]), 0.0))
        if omega > best:
            best, what = omega, f"the {vehicle.name} with its wheelsets free; bridge {bridge_max:.4g} rad/s"
    return best, what


def displacement_bounds(model: Model) -> np.ndarray:
    """Per state DOF the largest magnitude a run may reach (:data:`DISPLACEMENT_LIMIT`): m or rad
    for the vehicle coordinates; for bridge mode j (√kg·m) the amplitude at which it alone moves
    some bridge DOF by DISPLACEMENT_LIMIT (m or rad)."""
    system = model.system
    peak_shape = np.max(np.abs(model.bridge.mode_shapes), axis=0) if model.bridge.n_modes else np.zeros(0)
    modal = DISPLACEMENT_LIMIT / np.maximum(peak_shape, 1e-300)
    return np.concatenate([np.full(system.n_vehicle_dof, DISPLACEMENT_LIMIT), modal])


def _growth_per_step(omega_dt: float, gamma: float, beta: float) -> float:
    return float(newmark_spectral_radius(omega_dt, gamma, beta)[0])


def check_integration(model: Model, dt: float, n_steps: int, step_source: str | None = None) -> None:
    """Refuse (InputError) a step Δt (s) or Newmark parameters that cannot integrate ``model``
    (module docstring); warn of the growth of an allowed γ < ½. ``step_source`` names Δt in
    the message (default: ``analysis.dt`` or the default step)."""
    case = model.case
    gamma, beta = float(case.newmark_gamma), float(case.newmark_beta)
    omega_max, what = frequency_bound(model)
    omega_dt = omega_max * dt
    if step_source is None:
        quiet = quiet_step_per_radian(case, model.sources)
        step_source = f"analysis.dt = {dt:g} s" if case.dt is not None else \
            f"the default step Δt = {dt:.4g} s ({quiet:g}/ω_max of the excitation bands)"
    if gamma < 0.5:
        growth = _growth_per_step(omega_dt, gamma, beta)
        total = n_steps * math.log10(growth)
        growth_text = (f"an undamped mode by up to ×{growth:.4g} per step, about 10^{total:.0f} over the "
                       f"{n_steps} steps, at Δt·ω_max = {dt:g} s × {omega_max:.4g} rad/s = {omega_dt:.3g}")
        if not case.allow_negative_numerical_damping:
            raise InputError(
                f"{case.source}: analysis.newmark_gamma = {case.newmark_gamma!r}: expected >= 0.5; γ < ½ is "
                f"negative numerical damping, every mode grows ({growth_text}); set "
                "analysis.allow_negative_numerical_damping = true to run it anyway"
            )
    limit = newmark_stability_limit(gamma, beta)
    if omega_dt > limit:
        kind = "is unstable" if gamma >= 0.5 else "grows violently"
        raise InputError(
            f"{case.source}: {step_source} is too large for newmark_gamma = {gamma:g}, newmark_beta = {beta:g}: "
            f"Newmark's method {kind} beyond Δt·ω_max = Ω_crit = 1/√(γ/2 − β) = {limit:.4g} (Hughes §9.1), "
            f"here Δt·ω_max = {dt:g} s × {omega_max:.4g} rad/s = {omega_dt:.3g} (ω_max: upper bound of the "
            f"coupled train–bridge frequencies, set by {what}); expected analysis.dt <= "
            f"{limit / omega_max:.4g} s, or newmark_beta >= newmark_gamma/2 = {gamma / 2:g} (stable at any step)"
        )
    if gamma < 0.5:
        warnings.warn(
            f"analysis.newmark_gamma = {gamma:g} < ½ (allowed by analysis.allow_negative_numerical_damping): "
            f"every mode grows ({growth_text})", stacklevel=3,
        )


def instability_cause(model: Model, dt: float) -> str:
    """The likely cause of a blow-up of ``model`` integrated with step ``dt`` (s), as a phrase."""
    case = model.case
    gamma, beta = float(case.newmark_gamma), float(case.newmark_beta)
    omega_max, _ = frequency_bound(model)
    omega_dt = omega_max * dt
    if gamma < 0.5:
        return (f"newmark_gamma = {gamma:g} < ½ amplifies every mode (up to ×"
                f"{_growth_per_step(omega_dt, gamma, beta):.4g} per step at Δt·ω_max = {dt:g} s × "
                f"{omega_max:.4g} rad/s = {omega_dt:.3g}); use newmark_gamma >= 0.5")
    limit = newmark_stability_limit(gamma, beta)
    if omega_dt > limit:
        return (f"the step: Δt·ω_max = {dt:g} s × {omega_max:.4g} rad/s = {omega_dt:.3g} > {limit:.4g}, "
                f"the stability limit of newmark_gamma = {gamma:g}, newmark_beta = {beta:g}")
    within = "any step" if math.isinf(limit) else f"Δt·ω_max <= {limit:.4g}"
    return (f"an input (NaN, inf or far too large: check the input files and excitation settings); the step "
            f"is within the stability of newmark_gamma = {gamma:g}, newmark_beta = {beta:g} ({within}; here "
            f"Δt·ω_max = {dt:g} s × {omega_max:.4g} rad/s = {omega_dt:.3g})")


@contextmanager
def integration_guard(model: Model, dt: float):
    """Around the engine runs of ``model`` with step ``dt`` (s): displacements bounded by
    :func:`displacement_bounds`, and a :class:`NonFiniteStateError` re-raised as one line naming
    the time, the DOF (vehicle coordinate or bridge mode) and :func:`instability_cause`."""
    with bounded_displacements(displacement_bounds(model)):
        try:
            yield
        except NonFiniteStateError as error:
            raise NonFiniteStateError(
                f"{error} — {model.system.dof_name(error.dof)}; likely cause: {instability_cause(model, dt)}",
                error.time, error.dof,
            ) from None


def source_bands(sources: list[RandomSource]) -> dict[str, tuple[float, float]]:
    """The frequency band (rad/s) of every source, in order."""
    return {source.name: tuple(source.band()) for source in sources}


def default_step(case: Case) -> float:
    """The time step (s) a case gets when it sets none: :func:`quiet_step_per_radian` over the
    highest frequency of its sources' bands (:func:`fitted_step`)."""
    sources = case_sources(case)
    highest = max(high for _, high in source_bands(sources).values())
    return fitted_step(case, quiet_step_per_radian(case, sources) / highest)


def quiet_step_per_radian(case: Case, sources: list[RandomSource]) -> float:
    """The default (and largest quiet) Δt·ω_max of ``case`` driven by ``sources``:
    :func:`~tbsym.solve.config.case.step_per_radian`, the prewarped one only when every source
    is sampled prewarped (:attr:`~tbsym.solve.excitation.sources.RandomSource.prewarped`)."""
    return step_per_radian(case) if all(source.prewarped for source in sources) else STEP_PER_RADIAN


def fitted_step(case: Case, step: float) -> float:
    """A default ``step`` (s) shortened so that ``analysis.duration``, when the case gives one, is a
    whole number of steps: the run ends at the duration asked for."""
    if case.duration is None or not math.isfinite(case.duration / step):
        return step
    return case.duration / max(math.ceil(case.duration / step - 1e-9), 1)


def frequency_grids(model: Model) -> dict[str, FrequencyGrid]:
    """A grid per source over its band (rad/s), refined around the resonances inside it."""
    case = model.case
    omega, zeta = natural_modes(model)
    grids = {}
    for source, (low, high) in source_bands(model.sources).items():
        inside = (omega > low) & (omega < high)
        grids[source] = refined_grid(
            (low, high), omega[inside], zeta[inside], n_base=case.n_base,
            points_per_halfwidth=case.points_per_halfwidth,
        )
    return grids


#: The most time steps a run may take: 280 times the paper's 3613, far beyond any crossing, and
#: small enough that a run's per-step histories fit in memory (a larger count is a typo).
MAX_STEPS = 1_000_000


def time_axis(model: Model, omega_max: float, step_source: str | None = None) -> np.ndarray:
    """Uniform times (s) from 0: Δt from the case or :func:`quiet_step_per_radian` over ω_max;
    duration from the case or until the last wheelset leaves the bridge. ``omega_max`` (rad/s) is the top of the
    excitation bands (accuracy). InputError if the step or the Newmark parameters cannot
    integrate the model (:func:`check_integration`; ``step_source`` names the step there)."""
    case = model.case
    duration = case.duration if case.duration is not None else model.train.time_to_clear(model.bridge.length)
    quiet = quiet_step_per_radian(case, model.sources)
    dt = case.dt if case.dt is not None else fitted_step(case, quiet / omega_max)
    steps = math.ceil(duration / dt - 1e-9) if math.isfinite(duration / dt) else math.inf
    if steps > MAX_STEPS:
        length = f"analysis.duration = {duration:g} s" if case.duration is not None else \
            f"the time the train takes to clear the bridge, {duration:.6g} s"
        raise InputError(
            f"{case.source}: {length} in steps of {dt:g} s is {steps:.3g} steps: expected at most {MAX_STEPS} "
            "(check analysis.duration, analysis.dt, train.speed and train.lead_in)"
        )
    n_steps = max(int(steps), 1)
    check_integration(model, dt, n_steps, step_source)
    if omega_max * dt > quiet * (1 + 1e-9):
        warnings.warn(
            f"analysis.dt = {dt:g} s is coarse for the highest frequency of the run, "
            f"{omega_max:.4g} rad/s (ω_max·Δt = {omega_max * dt:.3g} > {quiet:g})",
            stacklevel=2,
        )
    return np.arange(n_steps + 1) * dt


def psd_times(case: Case, t: np.ndarray) -> np.ndarray:
    """The times (s) whose PSDs are kept: every ``psd_decimation``-th step plus the requested ones
    (each at its nearest step). InputError naming the case file when a requested time lies more
    than half a step outside the run."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    requested = np.asarray(case.psd_times, dtype=float)
    outside = requested[(requested < t[0] - 0.5 * dt) | (requested > t[-1] + 0.5 * dt)]
    if outside.size:
        # the end may be implicit: say where it comes from
        end = (f"analysis.duration = {case.duration:g} s" if case.duration is not None
               else "the last wheelset leaves the bridge; set analysis.duration for a longer run")
        raise InputError(
            f"{case.source}: analysis.psd_times = {list(case.psd_times)!r}: {outside[0]:g} s is outside the run; "
            f"expected times within 0 … {t[-1]:.6g} s (the run ends at {t[-1]:.6g} s: {end})"
        )
    return t[np.unique(nearest_steps(t, np.concatenate([t[:: case.psd_decimation], requested])))]


def run_pem_case(case: Case, progress=None, sources: list[RandomSource] | None = None) -> RandomResponse:
    """The pseudo-excitation analysis of ``case`` with its gravity mean, as a RandomResponse;
    ``sources`` the random sources (default those the case names)."""
    start = clock.perf_counter()
    model = build_model(case, sources=sources)
    grids = frequency_grids(model)
    omega_max = max(g.omega[-1] for g in grids.values())
    t = time_axis(model, omega_max)
    with integration_guard(model, float(t[1] - t[0])):
        response = pem(model.system, model.sources, list(grids.values()), model.outputs, t, psd_times(case, t),
                       progress=progress, gamma=case.newmark_gamma, beta=case.newmark_beta,
                       precision=case.precision, prewarp=case.prewarp)
    source_attrs = {}
    for source in model.sources:
        source_attrs.update(source.attrs())
    return replace(
        response,
        case_text=case.text,
        wall_time_s=clock.perf_counter() - start,
        attrs={
            "tbsym_version_run": __version__,
            "case_name": case.name,
            "n_columns": response.attrs["n_columns"],
            "n_steps": int(t.size - 1),
            "dt_s": float(t[1] - t[0]),
            **source_attrs,
            **{f"n_frequencies_{name}": grid.size for name, grid in grids.items()},
        },
    )


def merge_source_runs(parts, case_text: str = "", attrs: dict | None = None) -> RandomResponse:
    """The PEM response of a case with several sources from the results of its one-source runs.

    ``parts``: result Datasets (:func:`~tbsym.solve.io.results.read_results`) of the same case with
    one source each, run on the same time axis with the same outputs.
    The sources are independent, so the variances and PSDs of the case are theirs side by side
    and the combined source is their sum (Eq. 41); the mean (gravity) is the same in every run.
    Equal, up to rounding, to running the case itself with that time step (a test checks).
    Raises ValueError when the parts do not fit together.
    """
    from tbsym.solve.io.results import COMBINED

    first = parts[0]
    time, outputs = first["time"].values, list(first["output"].values)
    variances, nodes, psd, units, run_attrs = [], {}, {}, list(first["unit"].values), {}
    for part in parts:
        if part.attrs.get("method") != "pem" or "psd" not in part:
            raise ValueError("merge_source_runs: every part must be a PEM result with PSDs")
        if not np.array_equal(part["time"].values, time) or list(part["output"].values) != outputs \
                or not np.array_equal(part["psd_time"].values, first["psd_time"].values):
            raise ValueError("merge_source_runs: the parts differ in time axis, PSD times or outputs")
        sources = [str(s) for s in part["source"].values if s != COMBINED]
        if len(sources) != 1 or sources[0] in nodes:
            raise ValueError(f"merge_source_runs: expected one new source per part, got {sources}")
        source = sources[0]
        variances.append(part["variance"].sel(source=source).values)
        nodes[source] = part["omega"].values  # a one-source run keeps its PSD on its own grid
        psd[source] = part["psd"].sel(source=source).values
        for key in ("n_steps", "dt_s", "earthquake_input"):
            if key in part.attrs:
                run_attrs.setdefault(key, part.attrs[key])
        run_attrs.update({key: part.attrs[key] for key in part.attrs if str(key).startswith("n_frequencies_")})
    run_attrs["n_columns"] = int(sum(int(part.attrs.get("n_columns", 0)) for part in parts))
    omega, merged_psd = union_psd(nodes, psd)
    return RandomResponse(
        time=time, sources=tuple(nodes), outputs=tuple(outputs), units=tuple(units),
        variance=np.array(variances), mean=first["mean"].values, method="pem", omega=omega,
        psd_time=first["psd_time"].values, psd=merged_psd, case_text=case_text,
        attrs={**run_attrs, "tbsym_version_run": __version__, **(attrs or {})},
    )
