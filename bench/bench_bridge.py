"""Benchmark: build the paper's bridge and extract 60 modes (target < 5 s), and the deck
interpolation the time loop calls every step (44 positions; target ≪ 1 ms).

Run: ``python bench/bench_bridge.py [--deck-elements N]``. Prints wall times; asserts nothing.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from tbsym.solve.model.bridge import BridgeSpec, build_bridge


def best_of(repeats: int, function):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--deck-elements", type=int, default=100)
    parser.add_argument("--modes", type=int, default=60)
    args = parser.parse_args()
    spec = replace(BridgeSpec.paper(), deck_elements=args.deck_elements, n_modes=args.modes)

    build_time, model = best_of(3, lambda: build_bridge(spec))
    print(f"bridge: {spec.deck_elements} deck elements, {model.n_free} free DOFs, {model.n_support} support DOFs")
    print(f"build + {model.n_modes}-mode extraction + static influence: {build_time:.3f} s (best of 3; target < 5 s)")

    x = np.linspace(0.0, model.length, 44)
    calls = 2000
    modal_time, _ = best_of(3, lambda: [model.deck_modal_values(x) for _ in range(calls)])
    support_time, _ = best_of(3, lambda: [model.deck_support_values(x) for _ in range(calls)])
    matrix_time, _ = best_of(3, lambda: [model.deck_dof_interpolation(x) for _ in range(calls // 10)])
    print(f"deck_modal_values, 44 positions:   {1e6 * modal_time / calls:8.1f} µs per call")
    print(f"deck_support_values, 44 positions: {1e6 * support_time / calls:8.1f} µs per call")
    print(f"deck_dof_interpolation, 44 positions: {1e6 * matrix_time / (calls // 10):8.1f} µs per call")


if __name__ == "__main__":
    main()
