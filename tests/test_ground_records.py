"""Ground-motion records (issue 15, items 5 and 14): units and scale, the 5 g bound with the line
and a unit suggestion, PEER AT2 files (header, NPTS, components), format detection, and the
``tbsym history`` command on them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.excitation.records import PEAK_BOUND, STANDARD_GRAVITY, read_at2, read_ground_motion, record_format

G = 9.80665  # m/s², standard gravity, written out so that the constant itself is checked
DT = 0.005  # s


def pulse(n=61, amplitude=1.0, phase=0.0):
    """A smooth pulse sampled at DT: amplitude·sin(2π·3t + phase)·sin(πt/T)²."""
    t = DT * np.arange(n)
    return t, amplitude * np.sin(2 * np.pi * 3 * t + phase) * np.sin(np.pi * t / t[-1]) ** 2


def write_csv(path: Path, t, lateral, vertical, comment="") -> Path:
    rows = ([comment] if comment else []) + ["time,lateral,vertical"]
    rows += [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, lateral, vertical)]
    path.write_text("\n".join(rows) + "\n")
    return path


def at2_texts(values) -> list[str]:
    """The values as an AT2 file writes them (E15.7)."""
    return [f"{v:15.7E}" for v in values]


def write_at2(path: Path, texts, npts=None, dt=f"{DT:.4f}", line3="ACCELERATION TIME SERIES IN UNITS OF G",
              line4=None, per_line=5) -> Path:
    header = ["PEER NGA STRONG MOTION DATABASE RECORD", "TEST QUAKE 1/1/2000, SOME STATION, 090", line3,
              line4 if line4 is not None else f"NPTS={len(texts) if npts is None else npts:>6}, DT=   {dt} SEC"]
    body = ["".join(texts[i:i + per_line]) for i in range(0, len(texts), per_line)]
    path.write_text("\n".join(header + body) + "\n")
    return path


# --------------------------------------------------------------------------------------------
# Units and scale
# --------------------------------------------------------------------------------------------


def test_a_record_in_g_equals_the_same_in_m_s2_times_standard_gravity_and_gal_is_a_hundredth(tmp_path):
    assert STANDARD_GRAVITY == G
    t, a = pulse(amplitude=0.3)
    b = -0.5 * a[::-1]
    reference = read_ground_motion(write_csv(tmp_path / "ms2.csv", t, a * G, b * G))
    for units in ("g", "G"):
        in_g = read_ground_motion(write_csv(tmp_path / "g.csv", t, a, b), units=units)
        np.testing.assert_allclose(in_g.acceleration, reference.acceleration, rtol=1e-15, atol=0)
        assert in_g.dt == pytest.approx(DT) and in_g.source == f"{tmp_path / 'g.csv'} (in g)"
    for units in ("gal", "cm/s2", "cm/s^2"):
        in_gal = read_ground_motion(write_csv(tmp_path / "gal.csv", t, 100 * a, 100 * b), units=units)
        np.testing.assert_allclose(in_gal.acceleration, np.vstack([a, b]), rtol=1e-14, atol=0)
    for units in (None, "m/s2", "m/s^2", "m/s²"):
        plain = read_ground_motion(tmp_path / "ms2.csv", units=units)
        np.testing.assert_array_equal(plain.acceleration, reference.acceleration)
        assert plain.source == str(tmp_path / "ms2.csv")


def test_scale_multiplies_after_the_units_and_must_be_positive_and_finite(tmp_path):
    t, a = pulse(amplitude=0.3)
    path = write_csv(tmp_path / "g.csv", t, a, 0 * a)
    scaled = read_ground_motion(path, units="g", scale=1.5)
    np.testing.assert_allclose(scaled.acceleration[0], a * G * 1.5, rtol=1e-15)
    assert scaled.source.endswith("(in g, × 1.5)")
    for bad in (0, -1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(InputError, match=r"^scale = .*: expected a finite number > 0$"):
            read_ground_motion(path, scale=bad)
    with pytest.raises(InputError, match=r"^units = 'mm/s2': expected one of m/s2, g \(9\.80665 m/s²\), gal \(cm/s²\)$"):
        read_ground_motion(path, units="mm/s2")


# --------------------------------------------------------------------------------------------
# The bound
# --------------------------------------------------------------------------------------------


def record_with(tmp_path, value, row=9, column="lateral"):
    """A quiet CSV record with ``value`` in ``column`` at data row ``row`` (from 0; file line
    row + 3, after a comment and the header)."""
    t = DT * np.arange(40)
    a = {"lateral": 0.01 * np.sin(t), "vertical": 0.005 * np.cos(t)}
    a[column][row] = value
    return write_csv(tmp_path / "rec.csv", t, a["lateral"], a["vertical"], comment="# station X")


BOUND_CASES = {
    "gal read as m/s²": (312.5, {}, "lateral", r"line 12: lateral = 312\.5 m/s² is over the 49\.03 m/s² \(5 g\) bound "
                         r"on ground acceleration \(the largest recorded are about 4 g\); looks like gal \(cm/s²\): "
                         r"try --units gal$"),
    "m/s² read as g": (-30.0, {"units": "g"}, "vertical", r"line 12: vertical = -30 g \(-294\.2 m/s²\) is over .*; "
                       r"looks like m/s²: try --units m/s2$"),
    "gal read as g": (450.0, {"units": "g"}, "lateral", r"line 12: lateral = 450 g \(4413 m/s²\) .*looks like gal "
                      r"\(cm/s²\): try --units gal$"),
    "mm/s² read as m/s²": (8000.0, {}, "lateral", r"looks like mm/s²: try --units m/s2 --scale 0\.001$"),
    "too large a scale": (3.0, {"scale": 20}, "lateral", r"line 12: lateral = 3 m/s² × 20 \(60 m/s²\) is over .*; "
                          r"unscaled it peaks at 3 m/s²: check --scale 20$"),
    "1e300": (1e300, {}, "lateral", r"line 12: lateral = 1e\+300 m/s² is over .*; no unit makes it a plausible "
              r"ground acceleration: check the value$"),
    "1.7e308 in g": (1.7e308, {"units": "g"}, "vertical", r"line 12: vertical = 1\.7e\+308 g \(beyond the "
                     r"floating-point range\) is over"),
}


@pytest.mark.parametrize("name", list(BOUND_CASES))
def test_a_peak_above_5_g_is_refused_naming_the_line_the_value_and_the_likely_unit(tmp_path, recwarn, name):
    value, options, column, message = BOUND_CASES[name]
    path = record_with(tmp_path, value, column=column)
    with pytest.raises(InputError) as raised:
        read_ground_motion(path, **options)
    assert str(raised.value).startswith(f"{path} line 12: ") and "\n" not in str(raised.value)
    assert re.search(message, str(raised.value)), raised.value
    assert not recwarn.list  # no numpy overflow warning on the way


def test_the_bound_is_5_g_inclusive(tmp_path):
    assert PEAK_BOUND == pytest.approx(49.03325)
    record = read_ground_motion(record_with(tmp_path, -5.0), units="g")
    assert np.abs(record.acceleration).max() == pytest.approx(PEAK_BOUND)
    with pytest.raises(InputError, match="line 12: lateral = 5.001 g"):
        read_ground_motion(record_with(tmp_path, 5.001), units="g")


# --------------------------------------------------------------------------------------------
# PEER AT2
# --------------------------------------------------------------------------------------------


def test_an_at2_record_is_read_in_g_with_its_header_step_as_the_lateral_component(tmp_path):
    texts = ["  .1000000E-02", " -.2500000E-01", "  .3000000E+00", "  0.0000000E+00", " -1.2500000E-01",
             "  .5000000E-02", "  4.0000000E-02"]
    values = np.array([float(x) for x in texts])
    path = write_at2(tmp_path / "RSN1_H1.AT2", [f" {x}" for x in texts], dt=".0100")
    part = read_at2(path)
    assert part.dt == pytest.approx(0.01)
    np.testing.assert_array_equal(part.values, values)
    np.testing.assert_array_equal(part.lines, [5, 5, 5, 5, 5, 6, 6])
    record = read_ground_motion(path)
    np.testing.assert_array_equal(record.acceleration, np.vstack([values * G, 0 * values]))
    assert record.dt == pytest.approx(0.01) and record.source == f"{path} (lateral)"
    # the older PEER layout of line 4, and detection by content under another extension
    old = write_at2(tmp_path / "record.txt", [f" {x}" for x in texts], line4="    7    0.01000    NPTS, DT",
                    line3="ACCELERATION TIME HISTORY IN UNITS OF G. FILTER POINTS: HP=0.1 Hz LP=40.0 Hz")
    assert record_format(old) == "at2" and record_format(tmp_path / "x.AT2") == "at2"
    np.testing.assert_array_equal(read_ground_motion(old).acceleration, record.acceleration)
    assert record_format(write_csv(tmp_path / "record.dat", *pulse(n=5), np.zeros(5))) == "csv"


def test_lateral_and_vertical_at2_components_pair_up_and_the_shorter_is_quiet_after_its_end(tmp_path):
    _, a = pulse(n=12, amplitude=0.2)
    _, b = pulse(n=9, amplitude=0.1, phase=1.0)
    lateral = write_at2(tmp_path / "H1.AT2", at2_texts(a))
    vertical = write_at2(tmp_path / "UP.AT2", at2_texts(b))
    a, b = (np.array([float(x) for x in at2_texts(v)]) for v in (a, b))
    record = read_ground_motion(lateral, vertical=vertical, scale=2.0)
    np.testing.assert_array_equal(record.acceleration, np.vstack([a * G * 2, np.r_[b, 0, 0, 0] * G * 2]))
    assert record.source == f"{lateral} (lateral), {vertical} (vertical), × 2"
    alone = read_ground_motion(vertical=vertical)
    np.testing.assert_array_equal(alone.acceleration, np.vstack([0 * b, b * G]))
    assert alone.source == f"{vertical} (vertical)"
    other_step = write_at2(tmp_path / "UP2.AT2", at2_texts(b), dt=".0100")
    with pytest.raises(InputError, match=r"UP2\.AT2 line 4: DT = 0\.01 s but .*H1\.AT2 has DT = 0\.005 s"):
        read_ground_motion(lateral, vertical=other_step)
    csv = write_csv(tmp_path / "both.csv", *pulse(n=5), np.zeros(5))
    with pytest.raises(InputError, match=r"both\.csv: the vertical file must be a one-component PEER AT2"):
        read_ground_motion(lateral, vertical=csv)
    with pytest.raises(InputError, match=r"both\.csv: a CSV record gives both components"):
        read_ground_motion(csv, vertical=vertical)
    with pytest.raises(InputError, match=r"units gal: .*H1\.AT2 is a PEER AT2 record, in g by its format"):
        read_ground_motion(lateral, units="gal")
    np.testing.assert_array_equal(read_ground_motion(lateral, units="g").acceleration[0], a * G)


BAD_AT2 = {
    "no NPTS": ({"line4": "DT=   .0050 SEC"}, r"line 4: 'DT=   \.0050 SEC'; expected the AT2 header's NPTS and DT, "
                r"like 'NPTS=  5590, DT=   \.0050 SEC'"),
    "NPTS not a number": ({"npts": "many"}, r"line 4: NPTS = many; expected a whole number of samples ≥ 4"),
    "zero DT": ({"dt": "0.0"}, r"line 4: DT = 0\.0; expected a time step > 0 \(s\)"),
    "fewer values than NPTS": ({"npts": 9}, r"line 4: NPTS = 9 but 7 values follow on lines 5–6; expected as many "
                               r"values as NPTS"),
    "more values than NPTS": ({"npts": 5}, r"line 4: NPTS = 5 but 7 values follow"),
    "velocity series": ({"line3": "VELOCITY TIME SERIES IN UNITS OF CM/S"},
                        r"line 3: 'VELOCITY TIME SERIES IN UNITS OF CM/S' is a velocity series \(PEER VT2\)"),
    "units not g": ({"line3": "ACCELERATION TIME SERIES IN UNITS OF CM/S/S"},
                    r"line 3: units of CM/S/S; expected a PEER acceleration record in G"),
}


@pytest.mark.parametrize("name", list(BAD_AT2))
def test_a_malformed_at2_file_is_one_line_naming_the_file_and_line(tmp_path, name):
    options, message = BAD_AT2[name]
    path = write_at2(tmp_path / "bad.AT2", at2_texts(np.linspace(-0.1, 0.1, 7)), **options)
    with pytest.raises(InputError) as raised:
        read_ground_motion(path)
    assert str(raised.value).startswith(f"{path} line ") and "\n" not in str(raised.value)
    assert re.search(message, str(raised.value)), raised.value


def test_at2_values_and_truncated_headers_and_other_peer_series(tmp_path):
    texts = at2_texts(np.linspace(-0.1, 0.1, 7))
    texts[6] = "  0.1x"
    with pytest.raises(InputError, match=r"bad\.AT2 line 6: '0\.1x' is not a number \(acceleration, g\)"):
        read_ground_motion(write_at2(tmp_path / "bad.AT2", texts))
    texts[6] = "  7.5"  # g: the bound holds for AT2 records too
    with pytest.raises(InputError, match=r"line 6: 7\.5 g \(73\.55 m/s²\) is over .*looks like m/s², not g: check "
                                         r"the file \(an AT2 record is in g\)"):
        read_ground_motion(write_at2(tmp_path / "bad.AT2", texts))
    short = tmp_path / "short.at2"
    short.write_text("PEER NGA STRONG MOTION DATABASE RECORD\nTEST\n")
    with pytest.raises(InputError, match=r"short\.at2 line 2: the file ends inside the AT2 header"):
        read_ground_motion(short)
    with pytest.raises(InputError, match=r"RSN1_H1\.VT2: a PEER velocity series; expected the acceleration record"):
        read_ground_motion(tmp_path / "RSN1_H1.VT2")
    with pytest.raises(InputError, match=r"nope\.AT2: no such ground-motion file"):
        read_ground_motion(tmp_path / "nope.AT2")


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def case_file(tmp_path) -> Path:
    """One locomotive entering the paper's bridge (20 modes), 0.2 s in steps of 0.01 s."""
    path = tmp_path / "case.toml"
    path.write_text("""
[bridge]
n_modes = 20
[train]
vehicles = ["locomotive"]
speed = 50.0
lead_in = 5.0
[excitation.earthquake]
apparent_velocity = 500.0
band = [1.0, 40.0]
[analysis]
dt = 0.01
duration = 0.2
[outputs]
names = ["locomotive.lateral_acceleration", "locomotive.vertical_acceleration", "bridge_midpoint.lateral_displacement"]
""")
    return path


def test_history_from_at2_components_equals_the_history_from_the_equivalent_csv(tmp_path, capsys):
    t, a = pulse(amplitude=0.05)
    _, b = pulse(amplitude=0.02, phase=0.5)
    texts = at2_texts(a), at2_texts(b)
    lateral = write_at2(tmp_path / "H1.AT2", texts[0])
    vertical = write_at2(tmp_path / "UP.AT2", texts[1])
    # the CSV holds the same numbers converted to m/s² (17 digits: the same doubles)
    a, b = (np.array([float(x) for x in text]) * G for text in texts)
    csv = write_csv(tmp_path / "same.csv", t, a, b)
    case = str(case_file(tmp_path))
    assert main(["history", case, "--ground-motion", str(lateral), "--vertical", str(vertical),
                 "--out", str(tmp_path / "at2"), "--quiet"]) == 0
    assert main(["history", case, "--ground-motion", str(csv), "--out", str(tmp_path / "csv"), "--quiet"]) == 0
    from_at2, from_csv = ((tmp_path / name / "history.csv").read_text() for name in ("at2", "csv"))
    assert from_at2 == from_csv
    values = np.genfromtxt(tmp_path / "csv" / "history.csv", delimiter=",", skip_header=1)
    assert values.shape == (21, 4) and np.abs(values[:, 3]).max() > 0  # the deck moved


@pytest.mark.parametrize("value, extra", [("1e300", []), ("1e300", ["--baseline", "none"]),
                                          ("1.7e308", []), ("1.7e308", ["--units", "g"])])
def test_absurd_accelerations_exit_2_at_reading_with_one_line_and_no_warning(tmp_path, capsys, recwarn, value, extra):
    t = DT * np.arange(30)
    rows = ["time,lateral,vertical"] + [f"{x:.3f},0.01,0" for x in t]
    rows[21] = f"{t[20]:.3f},{value},0"  # line 22
    path = tmp_path / "absurd.csv"
    path.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    assert main(["history", str(case_file(tmp_path)), "--ground-motion", str(path), *extra,
                 "--out", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.out == "", captured
    assert captured.err.startswith(f"tbsym history: error: {path} line 22: lateral = {float(value):g} ")
    assert "is over the 49.03 m/s² (5 g) bound" in captured.err and "warning" not in captured.err.lower()
    assert not recwarn.list
    assert not out.exists()


@pytest.mark.parametrize("arguments, message", [
    (["--scale", "0"], r"--scale = '0': expected a finite number > 0"),
    (["--scale", "abc"], r"--scale = 'abc': expected a finite number > 0"),
    (["--units", "mm/s2"], r"--units 'mm/s2': allowed m/s2, g \(9\.80665 m/s²\), gal \(cm/s²\)"),
])
def test_bad_units_and_scale_are_one_line_errors(tmp_path, capsys, arguments, message):
    record = write_csv(tmp_path / "rec.csv", *pulse(n=8), np.zeros(8))
    out = tmp_path / "out"
    assert main(["history", str(case_file(tmp_path)), "--ground-motion", str(record), *arguments,
                 "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and re.search(message, error), error
    assert not out.exists()


def test_units_without_a_record_and_a_bad_at2_header_through_the_command(tmp_path, capsys):
    profile = tmp_path / "flat.csv"
    profile.write_text("x,ry,rtheta,rz\n-100,0,0,0\n0,0,0,0\n100,0,0,0\n500,0,0,0\n")
    assert main(["history", str(case_file(tmp_path)), "--irregularity", str(profile), "--units", "g",
                 "--out", str(tmp_path / "out")]) == 2
    assert "--units and --scale apply to a ground-motion record" in capsys.readouterr().err
    bad = write_at2(tmp_path / "bad.AT2", at2_texts(np.zeros(7)), npts=8)
    assert main(["history", str(case_file(tmp_path)), "--ground-motion", str(bad), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error == f"tbsym history: error: {bad} line 4: NPTS = 8 but 7 values follow on lines 5–6; expected as many " \
                    "values as NPTS (a truncated or edited file?)\n"
    assert not (tmp_path / "out").exists()
