"""Issue 18 item 5: a case's earthquake given by a design spectrum (``[excitation.earthquake] spectrum``)."""

from __future__ import annotations

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.config.case import case_from_dict
from tbsym.solve.excitation.design_spectra import GRAVITY, eurocode8, gb50011
from tbsym.solve.excitation.modulation import Modulation
from tbsym.solve.excitation.spectrum_compatible import spectrum_compatible_psd
from tbsym.solve.excitation.tabulated_psd import TabulatedPSD

EC8_C = {"code": "EC8", "type": 1, "ground": "C", "ag": 0.15, "damping": 0.05, "duration": 10.0}
TINY_BAND = [1.0, 25.0]


def tiny(earthquake: dict) -> dict:
    """The tiny case of tbsym/__init__.py's examples with ``earthquake`` as its earthquake table."""
    return {"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive"]},
            "excitation": {"sources": ["earthquake"], "earthquake": {"band": TINY_BAND} | earthquake},
            "analysis": {"duration": 0.2}, "grid": {"n_base": 4, "points_per_halfwidth": 0.25},
            "outputs": {"names": ["locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement"]},
            "assessment": {"vehicles": []}}


def test_ec8_case_runs_on_the_spectrum_compatible_psd():
    from tbsym.solve.methods.runner import run_pem_case

    case = case_from_dict(tiny({"spectrum": EC8_C}), "tiny.toml")
    motion = case.earthquake
    assert isinstance(motion.lateral, TabulatedPSD) and isinstance(motion.vertical, TabulatedPSD)
    # the duration alone makes the modulation: Eq. (8) with the paper's rise and decay, a 10 s strong
    # phase; the PSDs are matched for that modulation
    assert motion.modulation == Modulation(0.8, 10.8, 0.35)
    lateral = spectrum_compatible_psd(eurocode8(0.15 * GRAVITY, "C", 1), 10.0, band=TINY_BAND,
                                      modulation=motion.modulation)
    vertical = spectrum_compatible_psd(eurocode8(0.15 * GRAVITY, "C", 1, component="vertical"), 10.0,
                                       band=TINY_BAND, modulation=motion.modulation)
    omega = np.linspace(0.5, 30.0, 997)
    matrix = motion.psd_matrix(omega)
    assert np.array_equal(matrix[:, 0, 0], np.where(omega <= 25.0, lateral.psd(omega), 0.0))
    assert np.array_equal(matrix[:, 1, 1], np.where(omega <= 25.0, vertical.psd(omega), 0.0))
    assert motion.coherence == 0.0 and motion.apparent_velocity == 1000.0  # the case's, untouched
    response = run_pem_case(case)
    sd = response.all_variances()[-1] ** 0.5
    assert np.all(np.isfinite(sd)) and np.all(sd[:, -1] > 0.0)


def test_vertical_ratio_scales_the_lateral_psd_by_its_square():
    case = case_from_dict({"excitation": {"earthquake": {"spectrum": EC8_C | {"vertical_ratio": 0.5}}}})
    omega = np.geomspace(1.0, 80.0, 50)
    np.testing.assert_allclose(case.earthquake.vertical.psd(omega), 0.25 * case.earthquake.lateral.psd(omega),
                               rtol=1e-12)


def test_gb50011_and_table_spectra_and_their_resolved_tables():
    gb = {"code": "GB50011", "site_class": "II", "group": 2, "intensity": 8, "duration": 10.0}
    case = case_from_dict({"excitation": {"earthquake": {"spectrum": gb}}})
    expected = spectrum_compatible_psd(gb50011(site_class="II", group=2, intensity=8), 10.0,
                                       modulation=case.earthquake.modulation)
    omega = np.geomspace(1.0, 80.0, 40)
    np.testing.assert_array_equal(case.earthquake.lateral.psd(omega), expected.psd(omega))
    resolved = case.resolved["excitation"]["earthquake"]
    assert resolved["spectrum"] == {"code": "GB50011", "damping": 0.05, "duration": 10.0, "site_class": "II",
                                    "group": 2, "level": "frequent", "intensity": 8}
    assert "S0h" not in resolved and "vertical_intensity_ratio" not in resolved
    assert case_from_dict(case.resolved).earthquake == case.earthquake  # the resolved case reads back

    table = {"code": "table", "periods": [0.1, 0.5, 2.0, 4.0], "sa": [3.0, 3.0, 0.75, 0.19],
             "vertical_ratio": 0.6}
    case = case_from_dict({"excitation": {"earthquake": {"spectrum": table}}})
    # duration defaults to the modulation's strong phase tc − tb (7 − 0.8 s)
    assert case.resolved["excitation"]["earthquake"]["spectrum"]["duration"] == pytest.approx(6.2)
    assert case.earthquake.design.lateral_match.relative_error() < 0.01


def test_paper_case_has_no_design_spectrum():
    case = case_from_dict({})
    assert case.earthquake.design is None and "spectrum" not in case.resolved["excitation"]["earthquake"]


@pytest.mark.parametrize("spectrum, extra, message", [
    (EC8_C | {"ground": "F"}, {}, "excitation.earthquake.spectrum.ground = 'F': expected one of A, B, C, D, E"),
    (EC8_C | {"code": "ASCE7"}, {}, "excitation.earthquake.spectrum.code = 'ASCE7': expected one of EC8, GB50011, table"),
    (EC8_C | {"type": 3}, {}, "excitation.earthquake.spectrum.type = 3: expected one of 1, 2"),
    (EC8_C | {"duration": 0.0}, {}, "excitation.earthquake.spectrum.duration = 0.0: expected a finite number > 0"),
    ({"code": "GB50011", "site_class": "V", "intensity": 7}, {},
     "excitation.earthquake.spectrum.site_class = 'V': expected one of I0, I1, II, III, IV"),
    ({"code": "table", "periods": [0.1, 0.5, 0.4], "sa": [1.0, 2.0, 1.0], "vertical_ratio": 0.6}, {},
     "excitation.earthquake.spectrum.periods[2] = 0.4: expected periods strictly increasing"),
    ({"code": "table", "periods": [0.1, 0.5, 1.0], "sa": [1.0, -2.0, 1.0], "vertical_ratio": 0.6}, {},
     "excitation.earthquake.spectrum.sa[1] = -2.0: expected a spectral acceleration >= 0"),
    ({"code": "table", "periods": [0.1, 1.0], "sa": [1.0, 1.0]}, {},
     "excitation.earthquake.spectrum.vertical_ratio: missing key"),
    (EC8_C, {"S0h": 1e-3}, "excitation.earthquake.spectrum and excitation.earthquake.S0h: give either"),
    (EC8_C, {"target_pga": 1.5}, "excitation.earthquake.spectrum and excitation.earthquake.target_pga: give either"),
    (EC8_C | {"colour": "red"}, {}, "excitation.earthquake.spectrum.colour"),
    (EC8_C, {"modulation": {"tb": 0.8, "tc": 7.0, "c": 0.35}},
     "excitation.earthquake.spectrum.duration = 10.0: expected the modulation's strong phase tc − tb = 6.2 s"),
])
def test_bad_spectrum_keys_name_the_field(spectrum, extra, message):
    with pytest.raises(InputError) as error:
        case_from_dict({"excitation": {"earthquake": {"spectrum": spectrum} | extra}}, "bad.toml")
    assert message in str(error.value)
    assert str(error.value).startswith("bad.toml: 1 invalid field(s): ")
    assert "\n" not in str(error.value)


def test_a_target_no_psd_can_meet_names_its_period():
    # a spike narrower than any oscillator's bandwidth
    table = {"code": "table", "periods": [0.1, 0.49, 0.5, 0.51, 4.0], "sa": [2.0, 2.0, 40.0, 2.0, 2.0],
             "vertical_ratio": 0.6, "duration": 10.0}
    with pytest.raises(InputError, match=r"excitation\.earthquake\.spectrum: target at T = [0-9.]+ s"):
        case_from_dict({"excitation": {"earthquake": {"spectrum": table}}})


def test_tbsym_case_prints_the_spectrum_and_what_was_derived_and_reads_back(tmp_path, capsys):
    import tomllib

    from tbsym.cli import main
    from tbsym.solve.config.case import load_case

    path = tmp_path / "ec8.toml"
    path.write_text('[excitation.earthquake]\nspectrum = { code = "EC8", ground = "C", ag = 0.15, '
                    'duration = 10.0, vertical_ratio = 0.7 }\n')
    assert main(["case", str(path)]) == 0
    text = capsys.readouterr().out
    assert "# excitation.earthquake.spectrum, as derived" in text
    assert "#   vertical: 0.7 × horizontal" in text and "#   unverified: EN 1998-1 Table 3.2" in text
    assert "ag = 0.15  # g" in text and "duration = 10.0  # s" in text
    back = tmp_path / "back.toml"
    back.write_text(text)
    assert tomllib.loads(text)["excitation"]["earthquake"]["spectrum"]["vertical_ratio"] == 0.7
    assert load_case(back).earthquake == load_case(path).earthquake
