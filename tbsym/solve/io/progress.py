"""A progress bar over time steps: tqdm on a terminal, silent otherwise."""

from __future__ import annotations

import sys
from contextlib import contextmanager


@contextmanager
def step_progress(label: str, enabled: bool = True):
    """Yield ``progress(step, n_steps)`` for the engine's step loop; a bar only when stderr is a tty."""
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    from tqdm import tqdm

    bar = None

    def progress(step: int, n_steps: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=n_steps, desc=label, unit="step", leave=False)
        bar.update(1)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()
