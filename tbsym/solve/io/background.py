"""One call run in a thread of its own while the caller goes on, its result (or its error) taken later.

Used where work that depends on nothing the caller does next can run beside it: a Monte Carlo
run's next block of sample reads (:mod:`tbsym.solve.excitation.samples`) and its steady-start
gains while the sample tables are built (:mod:`tbsym.solve.methods.montecarlo_chunks`). The call
must not share mutable state with what the caller does meanwhile.
"""

from __future__ import annotations

import threading

__all__ = ["Background"]


class Background:
    """``function(*args)`` started in a daemon thread; :meth:`result` waits for it and returns
    its value or raises its exception."""

    def __init__(self, function, *args, name: str = "tbsym-background"):
        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, args=(function, args), name=name, daemon=True)
        self._thread.start()

    def _run(self, function, args) -> None:
        try:
            self._value = function(*args)
        except BaseException as error:  # raised where the result is taken
            self._error = error

    def result(self):
        """The call's value, once it has returned; its exception if it raised."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value
