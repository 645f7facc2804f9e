"""What a command shows while it works, on stderr: one line per long phase and a bar over time steps.

A command opens a :func:`phase_log` (``tbsym run: building the model …``); code of any layer
below marks its long phases with :func:`phase` (``with phase("drawing figures"): …``), which
prints nothing when no log is open (the Python API, a ``--quiet`` command). Both show on a
terminal only, as git's progress does: stderr redirected to a file or a pipe gets the warnings
and errors alone (a bad input there is one line, whenever it is found).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from contextvars import ContextVar


class PhaseLog:
    """The phase lines of one command: ``tbsym COMMAND: LABEL …`` when a phase starts, and the
    seconds each phase took (s, wall clock), for the closing line."""

    def __init__(self, command: str, stream=None):
        self.command = command
        self.stream = stream
        self.seconds: dict[str, float] = {}

    def line(self, text: str) -> None:
        print(f"tbsym {self.command}: {text}", file=self.stream or sys.stderr, flush=True)

    @contextmanager
    def phase(self, label: str):
        self.line(f"{label} …")
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[label] = self.seconds.get(label, 0.0) + time.perf_counter() - start

    def timings(self) -> str:
        """``LABEL 1.2 s, …`` of the phases so far (s)."""
        return ", ".join(f"{label} {seconds:.1f} s" for label, seconds in self.seconds.items())


_CURRENT: ContextVar[PhaseLog | None] = ContextVar("tbsym_phase_log", default=None)


@contextmanager
def phase_log(command: str, enabled: bool = True, stream=None):
    """Open the phase lines of ``command`` for the block (none when not ``enabled`` or when
    ``stream``, default stderr, is not a terminal); yields the :class:`PhaseLog` or None."""
    stream = sys.stderr if stream is None else stream
    if not (enabled and stream.isatty()):
        token = _CURRENT.set(None)
        try:
            yield None
        finally:
            _CURRENT.reset(token)
        return
    log = PhaseLog(command, stream)
    token = _CURRENT.set(log)
    try:
        yield log
    finally:
        _CURRENT.reset(token)


@contextmanager
def phase(label: str):
    """Mark a long phase (``label``: what is being done, e.g. "drawing figures") in the open
    :func:`phase_log`; nothing without one."""
    log = _CURRENT.get()
    if log is None:
        yield
        return
    with log.phase(label):
        yield


def start_phase(label: str) -> None:
    """Print the line of a phase whose end is not marked (the last one of a block, e.g. the step
    loop that follows the model's assembly); nothing without an open :func:`phase_log`."""
    log = _CURRENT.get()
    if log is not None:
        log.line(f"{label} …")


@contextmanager
def step_progress(label: str, enabled: bool = True, building: str | None = None):
    """Yield ``progress(step, n_steps)`` for the engine's step loop: a tqdm bar when stderr is a
    tty. ``building``: the phase before the loop (e.g. "building the model"), shown now in the
    open :func:`phase_log`; its end, the first step, starts the phase ``label`` there too. Without
    a phase log and off a terminal the callback is None."""
    log = _CURRENT.get() if enabled else None
    tty = enabled and sys.stderr.isatty()
    if log is None and not tty:
        yield None
        return
    started = time.perf_counter()
    if log is not None and building:
        log.line(f"{building} …")
    bar = None
    first = True

    def progress(step: int, n_steps: int) -> None:
        nonlocal bar, first
        if first:
            first = False
            if log is not None:
                if building:
                    log.seconds[building] = time.perf_counter() - started
                log.line(f"{label}: {n_steps} time steps …")
            if tty:
                from tqdm import tqdm

                bar = tqdm(total=n_steps, desc=label, unit="step", leave=False)
        if bar is not None:
            bar.update(1)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()
        if log is not None:
            log.seconds[label] = time.perf_counter() - started - log.seconds.get(building, 0.0)
