"""The public face (issue 13, item 8): ``import tbsym`` is light, its entry points' examples run
(doctests on a tiny case), and the wrappers refuse bad input before computing."""

from __future__ import annotations

import doctest
import subprocess
import sys
import tempfile

import pytest

import tbsym
from tbsym.errors import InputError

ENTRY_POINTS = ("load_case", "run", "run_monte_carlo", "history", "read_results", "export_csv", "compare")


def test_import_is_light():
    """`import tbsym` (and so `tbsym --help`'s version) pulls in none of the numeric stack."""
    heavy = ("numpy", "scipy", "xarray", "casadi", "sympy", "matplotlib")
    code = f"import tbsym, sys; print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""


def test_entry_points_documented():
    for name in ENTRY_POINTS:
        function = getattr(tbsym, name)
        assert name in tbsym.__all__
        assert function.__doc__ and ">>> " in function.__doc__, name
    assert "SI" in tbsym.__doc__


def test_lazy_types():
    from tbsym.solve.config.case import Case
    from tbsym.solve.io.results import RandomResponse

    assert tbsym.Case is Case and tbsym.RandomResponse is RandomResponse
    assert {"Case", "Comparison", "GroundRecord", "HistoryResult", "RandomResponse"} <= set(dir(tbsym))
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        tbsym.nonexistent  # noqa: B018


def test_doctests(tmp_path, monkeypatch):
    """Every example in tbsym/__init__.py runs as shown (its temporary folders under tmp_path)."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    result = doctest.testmod(tbsym, optionflags=doctest.ELLIPSIS, report=True)
    assert result.attempted > 0
    assert result.failed == 0


def test_bad_input_refused_before_computing(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine\n")
    # the output directory is checked first: the default (full) case is never run
    with pytest.raises(InputError, match="foreign"):
        tbsym.run(None, foreign)
    with pytest.raises(InputError, match="foreign"):
        tbsym.run_monte_carlo(None, 10, 1, foreign)
    with pytest.raises(InputError, match="give ground_motion"):
        tbsym.history(None)
    with pytest.raises(TypeError, match="case: expected"):
        tbsym.run(42)
    with pytest.raises(TypeError, match="A: expected"):
        tbsym.compare(42, tmp_path)
    with pytest.raises(InputError, match="no such directory"):
        tbsym.read_results(tmp_path / "missing")


def test_history_record_options_need_a_file():
    import numpy as np

    record = tbsym.GroundRecord(0.01, np.zeros((2, 5)))
    with pytest.raises(InputError, match="GroundRecord is in m/s"):
        tbsym.history(None, record, units="g")
    with pytest.raises(InputError, match="give ground_motion"):
        tbsym.history(None, irregularity="x.csv", scale=2.0)
