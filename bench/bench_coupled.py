"""Per-step cost of the coupled train–bridge model: assembly against the batched solve.

The paper's model (China-Star train, 11 vehicles × 15 DOFs, 60 bridge modes: 225 DOFs) with the
whole train on the bridge, so that the coupling changes at every step. The columns are PEM
columns as ``tbsym run`` builds them (half pseudo-earthquake, half pseudo-irregularity;
:class:`~tbsym.solve.methods.problem.TrainBridgeProblem`), for 1, 100 and 2000 complex columns. Printed, in ms
per step (median over the steps, robust to other processes on the shared cores):

* contact + matrices: wheelset positions, modal projections, the vehicles' generated deck blocks
  projected onto the modes;
* loads: the load columns of the step (grows with the number of columns);
* assembly = contact + matrices + loads (what the issue asks to keep small);
* step: one whole ``newmark`` step with 8 streamed outputs (assembly included), and the engine
  alone (step − assembly): the inverse of A, G = A⁻¹[I, −C, −K] and the product over the columns;
* assembly / step, and (contact + matrices) / step: the issue wants matrix assembly < 10 % of a
  2000-column step.

Run: ``python bench/bench_coupled.py`` (about 30 s on 2 cores). The load average is printed:
compare numbers from quiet runs only.
"""

from __future__ import annotations

import os
import time

import numpy as np

from tbsym.solve.model.bridge import build_bridge
from tbsym.solve.model.coupled import TrainBridgeSystem
from tbsym.solve.engine.engine import newmark
from tbsym.solve.excitation.pseudo_inputs import PseudoEarthquake, PseudoIrregularity
from tbsym.solve.methods.problem import TrainBridgeProblem
from tbsym.solve.model.output_evaluator import OutputEvaluator
from tbsym.solve.model.response import parse_output
from tbsym.solve.model.train import Train

DT = 0.005  # s
N_STEPS = 40
VE = 1000.0  # m/s
OUTPUTS = (
    "locomotive.lateral_acceleration", "locomotive.vertical_acceleration",
    "passenger.lateral_acceleration", "passenger.vertical_acceleration",
    "bridge_midpoint.lateral_displacement", "bridge_midpoint.vertical_displacement",
    "bridge_midpoint.lateral_acceleration", "bridge_midpoint.vertical_acceleration",
)
POINTS = {"locomotive": {"vehicle": 0}, "passenger": {"vehicle": 5}, "bridge_midpoint": {"x": 200.0}}


def pseudo_columns(bridge, train, n_columns: int, rng):
    """PEM columns: ceil(k/2) pseudo-earthquake, the rest pseudo-irregularity (rad/s grids)."""
    k_e = (n_columns + 1) // 2
    k_r = n_columns - k_e
    earthquake = PseudoEarthquake.wave_passage(
        omega=np.linspace(1.0, 80.0, k_e),
        amplitude=rng.standard_normal((2, k_e)),
        foundation_lag=bridge.foundation_x / VE,
        modulation=lambda t: np.minimum((np.clip(t, 0.0, None) / 0.8) ** 2, 1.0),
        apparent_velocity=VE,
    )
    inputs = [earthquake]
    if k_r:
        inputs.append(PseudoIrregularity(
            omega=np.linspace(2.0, 120.0, k_r),
            component=np.arange(k_r) % 3,
            amplitude=1e-3 * np.abs(rng.standard_normal(k_r)),
            wheelset_lag=train.wheelset_lag,
        ))
    return inputs


def assembly_times(system, inputs, times):
    """Median per-step times (s) of contact + matrices and of the loads at fresh times."""
    problem = TrainBridgeProblem(system, inputs, gravity=True)
    matrices, loads = [], []
    for t in times:
        start = time.perf_counter()
        problem.at(t)
        middle = time.perf_counter()
        problem.loads(t)
        end = time.perf_counter()
        matrices.append(middle - start)
        loads.append(end - middle)
    return float(np.median(matrices)), float(np.median(loads))


def step_time(system, inputs, times, outputs):
    """Median interval (s) between steps of a whole newmark run (assembly and the outputs' input
    terms included)."""
    problem = TrainBridgeProblem(system, inputs, gravity=True)
    evaluator = OutputEvaluator(system, outputs)
    stamps = []

    def observe(step, t, y):
        problem.input_outputs(evaluator, t)
        stamps.append(time.perf_counter())

    newmark(problem, times, outputs=problem.output_rows(evaluator), observe_outputs=observe)
    return float(np.median(np.diff(stamps[1:])))


def main():
    bridge = build_bridge()
    train = Train.china_star()
    system = TrainBridgeSystem(bridge, train)
    outputs = [parse_output(name, POINTS, train.n_vehicles, bridge.length) for name in OUTPUTS]
    front = 350.0  # m: the 272 m train is wholly on the 400 m bridge
    t0 = (train.lead_in + front) / train.speed
    times = t0 + np.arange(N_STEPS + 1) * DT
    assert system.contact(times[0]).on_bridge.all() and system.contact(times[-1]).on_bridge.all()
    print(f"coupled train–bridge model: {train.n_vehicles} vehicles, {bridge.n_modes} modes, "
          f"n_dof = {system.n_dof}, train wholly on the bridge; {N_STEPS} steps of {DT} s; "
          f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs")
    print(f"{'columns':>8} {'contact+matrices':>17} {'loads':>9} {'assembly':>9} {'step':>9} "
          f"{'engine alone':>13} {'assembly/step':>14} {'matrices/step':>14}")
    rng = np.random.default_rng(0)
    for n_columns in (1, 100, 2000):
        inputs = pseudo_columns(bridge, train, n_columns, rng)
        t_matrices, t_loads = assembly_times(system, inputs, times)
        t_step = step_time(system, inputs, times, outputs)
        assembly = t_matrices + t_loads
        print(f"{n_columns:>8} {t_matrices * 1e3:>14.3f} ms {t_loads * 1e3:>6.3f} ms {assembly * 1e3:>6.3f} ms "
              f"{t_step * 1e3:>6.3f} ms {(t_step - assembly) * 1e3:>10.3f} ms {assembly / t_step:>13.1%} "
              f"{t_matrices / t_step:>13.1%}")


if __name__ == "__main__":
    main()
