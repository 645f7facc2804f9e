"""`tbsym report`: the Sect. 6.2–6.3 checks on sweeps whose numbers are set by construction.

The sweeps are real (`sweep_from_dict` on the paper's base case, `combine` of results.nc files),
but each case's result is synthetic: an SD bump of a chosen height and PSD peaks at chosen
frequencies, so every number and verdict of the report has a known answer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.io.compare import compare_datasets
from tbsym.solve.paper.paper_targets import PAPER_CASE, PAPER_WAVE_PASSAGE, spectral_peaks
from tbsym.solve.paper.report import build_report, write_report
from tbsym.solve.paper.report_base_case import bridge_frequencies
from tbsym.solve.paper.report_rows import DIFFERS, FAILS, HOLDS, MATCHES, MISSING
from tbsym.solve.paper.report_studies import configuration_differences, studies
from tbsym.solve.paper.report_wave_passage import stationary_check
from tbsym.solve.io.results import RandomResponse, read_results, to_dataset
from tbsym.solve.study.sweep_dataset import combine, write_sweep_dataset
from tbsym.solve.study.sweep_spec import sweep_from_dict

VELOCITY = "excitation.earthquake.apparent_velocity"
OUTPUTS = (
    "locomotive.lateral_acceleration",
    "locomotive.vertical_acceleration",
    "passenger.lateral_acceleration",
    "passenger.vertical_acceleration",
    "bridge_midpoint.lateral_acceleration",
    "bridge_midpoint.vertical_acceleration",
)
TIME = np.linspace(0.0, 10.0, 201)
OMEGA = np.linspace(0.5, 40.0, 791)  # 0.05 rad/s spacing
BUMP = np.exp(-(((TIME - 5.0) / 1.5) ** 2))  # peak 1 at t = 5 s, a kept PSD time
WIDTH = 0.15  # rad/s, half-width of the synthetic PSD peaks


def lorentzian(centres, heights=None):
    heights = np.ones(len(centres)) if heights is None else heights
    return sum(h / (1.0 + ((OMEGA - c) / WIDTH) ** 2) for c, h in zip(centres, heights))


def fake_study(directory: Path, axes: dict, peak, psd_peaks=None, base="sect62") -> Path:
    """A sweep of ``base`` along ``axes`` whose case results have max combined SD ``peak(values,
    output)`` (all of it earthquake) and PSD peaks at ``psd_peaks(values, output)`` (rad/s)."""
    sweep = sweep_from_dict({"name": directory.name, "base": base, "axes": axes}, f"{directory.name}.toml")
    directories = []
    for case in sweep.cases:
        sources = tuple(case.data["excitation"].get("sources", ["earthquake", "irregularity"]))
        variance = np.zeros((len(sources), len(OUTPUTS), TIME.size))
        psd = np.zeros((len(sources), len(OUTPUTS), OMEGA.size, TIME[::20].size))
        for k, output in enumerate(OUTPUTS):
            variance[0, k] = (peak(case.values, output, sources) * BUMP) ** 2
            centres = psd_peaks(case.values, output) if psd_peaks else [5.0]
            psd[0, k] = lorentzian(centres)[:, None]
        response = RandomResponse(
            time=TIME, sources=sources, outputs=OUTPUTS, units=("m/s^2",) * len(OUTPUTS), variance=variance,
            mean=np.zeros((len(OUTPUTS), TIME.size)), method="pem", omega=OMEGA, psd_time=TIME[::20], psd=psd,
            case_text=case.text,
        )
        path = directory / "cases" / case.name
        path.mkdir(parents=True)
        to_dataset(response).to_netcdf(path / "results.nc", engine="scipy")
        directories.append(path)
    write_sweep_dataset(combine(sweep, directories), directory / "sweep.nc")
    return directory


# Table targets: the paper's value plus an offset (fractions); two entries are 15 pp off.
OFFSETS = {key: (0.15 if key[0].startswith("bridge") and key[1] == 1800.0 else 0.05) for key in PAPER_WAVE_PASSAGE}


def wave_peak(values, output, sources):
    ve = float(values[VELOCITY]) if values[VELOCITY] != "inf" else math.inf
    reference = 1.0 + OUTPUTS.index(output)
    if math.isinf(ve):
        return reference
    key = (output, ve)
    if key in PAPER_WAVE_PASSAGE:
        return reference * (1.0 + PAPER_WAVE_PASSAGE[key] + OFFSETS[key])
    return reference * 0.9


BRIDGE_LATERAL_MODES = None


def lateral_modes():
    global BRIDGE_LATERAL_MODES
    if BRIDGE_LATERAL_MODES is None:
        BRIDGE_LATERAL_MODES = bridge_frequencies(PAPER_CASE.read_text(), "lateral")
    return BRIDGE_LATERAL_MODES


def wave_psd(values, output):
    ve = float(values[VELOCITY]) if values[VELOCITY] != "inf" else math.inf
    modes = lateral_modes()
    orders = {600.0: (1, 3, 5), 1200.0: (1, 3), 1800.0: (1, 3), math.inf: (1,)}[ve]
    bridge = [modes[o - 1] for o in orders]
    if output == "locomotive.lateral_acceleration":
        return [3.6, bridge[-1]]  # the second peak follows the bridge's highest one
    if output == "bridge_midpoint.lateral_acceleration":
        return bridge
    return [5.0]


@pytest.fixture(scope="module")
def wave_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("studies")
    fake_study(root / "wave", {VELOCITY: [600, 1200, 1800, "inf"]}, wave_peak, wave_psd)
    return root


def section(report, kind):
    return next(s for s in report.sections if s.kind == kind)


def test_wave_table_sets_the_sweeps_numbers_beside_the_papers(wave_dir):
    report = build_report(wave_dir)
    assert set(report.studies) == {"wave_table", "ve_trend"}
    assert not report.studies["wave_table"].placeholder  # the paper's base, only ve swept
    rows = {row.quantity: row for row in section(report, "wave_table").rows}
    for (output, ve), printed in PAPER_WAVE_PASSAGE.items():
        row = rows[f"{output}, ve = {ve:g} m/s vs ∞"]
        assert row.values["toolkit"] == pytest.approx(printed + OFFSETS[(output, ve)], abs=1e-12)
        assert row.values["paper"] == printed
        assert row.verdict == (DIFFERS if OFFSETS[(output, ve)] > 0.1 else MATCHES)
        if row.verdict == DIFFERS:
            assert "coherence = 0.6" in row.note and "damping = 0.001583" in row.note
    # the curve reading, against the independent implementation of `tbsym compare`
    ds = report.studies["wave_table"].dataset
    cases = {float(v): read_results(wave_dir / "wave" / "cases" / str(name))
             for v, name in zip(ds["apparent_velocity"].values, ds["case_dir"].values)}
    comparison = compare_datasets(cases[600.0], cases[math.inf])
    for entry in comparison.rows:
        key = f"{entry.output}, ve = 600 m/s vs ∞"
        if key in rows:
            assert rows[key].values["curve_reading"] == pytest.approx(entry.curve_difference, rel=1e-12)
            assert rows[key].values["toolkit"] == pytest.approx(entry.maxima_difference, rel=1e-12)


def test_psd_trends_find_the_peaks_put_there(wave_dir):
    rows = section(build_report(wave_dir), "wave_trends").rows
    fig9 = [row for row in rows if row.quantity.startswith("Fig. 9")]
    assert [row.verdict for row in fig9] == [HOLDS, HOLDS]
    for value in fig9[0].values["first_peaks"].values():
        assert value == pytest.approx(3.6, abs=0.05)
    fig10 = [row for row in rows if row.quantity.startswith("Fig. 10")]
    assert fig10[0].verdict == HOLDS and fig10[0].values["modes"]["inf"] == [1]
    assert fig10[0].values["modes"]["600.0"] == [1, 3, 5]
    assert fig10[1].verdict == FAILS  # every synthetic peak has height 1: ∞ does not stand above 600
    # |changes| at 600: bridge 27.3, 33.9 % > locomotive 14.1, 0.2 %; at 1800: bridge 3.7, 8.7 % > 0.5, 3.0 %
    assert rows[0].quantity.startswith("wave passage changes the bridge") and rows[0].verdict == HOLDS
    assert rows[0].values["1800.0"]["bridge_midpoint.lateral_acceleration"] == pytest.approx(0.037)


def test_spectral_peaks_are_the_local_maxima_above_the_floor():
    psd = lorentzian([3.6, 15.38, 22.63], [1.0, 0.5, 0.02])
    np.testing.assert_allclose(spectral_peaks(OMEGA, psd), [3.6, 15.38], atol=0.026)
    np.testing.assert_allclose(spectral_peaks(OMEGA, psd, floor=0.01), [3.6, 15.38, 22.63], atol=0.026)
    padded = np.concatenate([OMEGA, [np.nan] * 5])
    np.testing.assert_allclose(spectral_peaks(padded, np.concatenate([psd, [np.nan] * 5])), [3.6, 15.38], atol=0.026)


def test_velocity_trends_and_their_verdicts(tmp_path):
    def peak(values, output, sources):
        ve = float(values[VELOCITY])
        if output == "bridge_midpoint.lateral_acceleration":
            return 2.0 - abs(math.log(ve / 1000.0))  # peaks at 1000 m/s
        if output == "bridge_midpoint.vertical_acceleration":
            return 1.0 + abs(ve - 2000.0) / 1000.0  # largest at the ends: peaks at 400, not 600
        if output == "passenger.vertical_acceleration":
            return 1.0 + 0.1 * math.sin(ve / 300.0)  # goes up and down
        return 1.0 + ve / 4000.0  # grows
    fake_study(tmp_path / "ve", {VELOCITY: [400, 600, 1000, 1500, 2500, 4000]}, peak)
    rows = section(build_report(tmp_path), "wave_trends").rows
    verdicts = {row.quantity: row.verdict for row in rows}
    assert verdicts["Fig. 11: max SD of locomotive.lateral_acceleration grows gradually with ve"] == HOLDS
    assert verdicts["Fig. 11: max SD of passenger.vertical_acceleration grows gradually with ve"] == FAILS
    assert verdicts["Fig. 12: max SD of bridge_midpoint.lateral_acceleration peaks at ve = 1000 m/s"] == HOLDS
    assert verdicts["Fig. 12: max SD of bridge_midpoint.vertical_acceleration peaks at ve = 600 m/s"] == FAILS
    # no 600/1800/∞ sweep: the table and the PSD trends are not computed
    assert all(row.verdict == MISSING for row in section(build_report(tmp_path), "wave_table").rows)


def test_speed_trends_of_figs_13_and_14(tmp_path):
    speeds = [100, 180, 220, 260, 340, 420]

    def by_source(values, output, sources):
        v = values["train.speed_kmh"]
        quake = 1.0 + 0.01 * v / 420.0
        irregular = 0.2 + 2.0 * (v / 420.0) ** 2
        return quake if sources == ("earthquake",) else irregular if sources == ("irregularity",) else \
            math.sqrt(quake**2 + irregular**2)

    fake_study(tmp_path / "fig13", {"train.speed_kmh": speeds,
                                    "excitation.sources": [["earthquake"], ["irregularity"], ["earthquake", "irregularity"]]},
               by_source)

    def by_velocity(values, output, sources):
        v = values["train.speed_kmh"]
        if output.startswith("passenger"):
            return 0.1 + v / 100.0  # ×3.3 over the speeds
        if output.startswith("bridge"):
            return 1.0 + 0.001 * v
        return 1.0 + v / 1000.0 - (0.05 if v == 260 else 0.0)  # a dip from 220 to 260
    fake_study(tmp_path / "fig14", {"train.speed_kmh": speeds, VELOCITY: [600, 1800, "inf"]}, by_velocity)
    report = build_report(tmp_path)
    assert {"speed_sources", "speed_ve"} <= set(report.studies)
    rows = section(report, "speed").rows
    fig13 = [row for row in rows if row.quantity.startswith("Fig. 13")]
    assert [row.verdict for row in fig13] == [HOLDS, HOLDS]
    assert fig13[0].values["earthquake"] == pytest.approx([1.0 + 0.01 * v / 420.0 for v in speeds])
    assert all(row.verdict == HOLDS for row in rows if row.quantity.startswith("Fig. 14")), \
        [(row.quantity, row.toolkit) for row in rows if row.verdict != HOLDS]
    conclusions = section(report, "conclusions").rows
    assert conclusions[1].verdict == HOLDS and conclusions[0].verdict == MISSING


def test_a_reduced_base_is_a_placeholder_naming_what_differs(tmp_path):
    base = {"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 180.0},
            "excitation": {"earthquake": {"coherence": 0.6}}}
    fake_study(tmp_path / "small", {VELOCITY: [600, 1800, "inf"]}, wave_peak, base=base)
    report = build_report(tmp_path)
    study = report.studies["wave_table"]
    assert study.placeholder
    assert "bridge.n_modes = 10 (paper: 60)" in study.differences
    assert any(item.startswith("vehicles = ('locomotive', 'coach')") for item in study.differences)
    assert not any("apparent_velocity" in item for item in study.differences)  # the swept field
    path = tmp_path / "out" / "r.md"
    _, written = write_report(tmp_path, path)
    text = written.read_text()
    assert "**placeholder**" in text and "tbsym sweep train_speed --out DIR/train_speed" in text
    assert "No sweep with figures found." in text  # the synthetic sweeps drew none


def test_the_papers_case_has_no_differences_from_itself():
    import xarray as xr

    dataset = xr.Dataset(attrs={"base_toml": PAPER_CASE.read_text(),
                                "axes": '{"apparent_velocity": "excitation.earthquake.apparent_velocity"}'})
    assert configuration_differences(dataset) == []
    sect61 = PAPER_CASE.with_name("sect61.toml").read_text()
    dataset.attrs["base_toml"] = sect61
    assert configuration_differences(dataset) == ["earthquake.coherence = 0.0 (paper: 0.6)"]


def test_cli_report(wave_dir, tmp_path, capsys):
    assert main(["report", str(wave_dir)]) == 0
    out = capsys.readouterr().out
    assert "matches" in out and (wave_dir / "report.md").is_file()
    text = (wave_dir / "report.md").read_text()
    assert "| locomotive.lateral_acceleration, ve = 600 m/s vs ∞ | -19.1 % | -14.1 % | matches |" in text
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no sweep.nc" in err
    with pytest.raises(InputError, match="no such directory"):
        build_report(tmp_path / "absent")


def test_a_differing_deck_entry_carries_the_stationary_bridge_alone_estimate(wave_dir):
    from tbsym.solve.model.bridge import build_bridge
    from tbsym.solve.excitation.ground_motion import GroundMotion
    from tbsym.solve.paper.wave_passage_check import stationary_wave_passage_change

    rows = {row.quantity: row for row in section(build_report(wave_dir), "wave_table").rows}
    lateral = rows["bridge_midpoint.lateral_acceleration, ve = 1800 m/s vs ∞"]
    assert lateral.verdict == DIFFERS
    stationary = lateral.values["stationary"]
    # the base is the paper's case: its bridge and lateral Clough–Penzien spectrum, built here directly
    direct = stationary_wave_passage_change(build_bridge(), GroundMotion.paper().lateral, 200.0, "lateral",
                                            [1800.0])[1800.0]
    assert stationary["estimate"] == pytest.approx(direct, abs=1e-12)
    assert stationary["low"] <= direct <= stationary["high"]
    assert f"{direct * 100:+.1f} %" in lateral.note
    # the paper's −11.3 % is out of every reading's reach; a β outside them reaches it
    assert stationary["readings_reaching"] == [] and "No docs/model.md reading brings the estimate" in lateral.note
    assert stationary["beta_reaching"] > 2.0 * 0.1583e-2 and "outside the readings" in lateral.note
    # the vertical entry is 15 pp off by construction, but the estimate sits within 10 pp of the paper
    vertical = rows["bridge_midpoint.vertical_acceleration, ve = 1800 m/s vs ∞"]
    assert vertical.verdict == DIFFERS
    assert abs(vertical.values["stationary"]["estimate"] - PAPER_WAVE_PASSAGE[
        ("bridge_midpoint.vertical_acceleration", 1800.0)]) <= 0.10
    assert "With the readings in effect the estimate is within ±10 pp" in vertical.note
    # matching entries and vehicle outputs carry none
    assert all("stationary" not in row.values for row in rows.values() if row.verdict == MATCHES)
    assert stationary_check(PAPER_CASE.read_text(), "locomotive.lateral_acceleration", 1800.0,
                                    -0.045) is None


def test_of_two_sweeps_serving_one_study_the_one_with_more_cases_is_taken(tmp_path):
    # the same study twice, in both orders of discovery (sweeps are found sorted by path)
    for small, large in (("a_small", "b_large"), ("b_small", "a_large")):
        root = tmp_path / small[0]
        fake_study(root / small, {VELOCITY: [600, 1800, "inf"]}, wave_peak)
        fake_study(root / large, {VELOCITY: [600, 1000, 1800, "inf"]}, wave_peak)
        chosen = studies(root)
        assert chosen["wave_table"].directory.name == large
        assert chosen["wave_table"].dataset.sizes["apparent_velocity"] == 4
        assert not chosen["wave_table"].placeholder
    # the paper's configuration still comes first: a placeholder with more cases loses
    reduced = {"bridge": {"n_modes": 10}, "train": {"vehicles": ["locomotive", "coach"], "speed_kmh": 180.0},
               "excitation": {"earthquake": {"coherence": 0.6}}}
    root = tmp_path / "placeholder"
    fake_study(root / "a_reduced", {VELOCITY: [400, 600, 1000, 1800, "inf"]}, wave_peak, base=reduced)
    fake_study(root / "b_paper", {VELOCITY: [600, 1800, "inf"]}, wave_peak)
    chosen = studies(root)
    assert chosen["wave_table"].directory.name == "b_paper"
    assert chosen["ve_trend"].directory.name == "a_reduced" and chosen["ve_trend"].placeholder  # the only one
