"""The figures (issue 16): what is drawn is the stored data (read back from the matplotlib
artists), the frequency axis ends where a known fraction of the power lies, units are mathtext,
outputs are grouped, the format follows the file name and the bytes are deterministic, Monte
Carlo bands are one hatched legend entry per source, PEM against Monte Carlo in the paper's
style, the input record under the histories, readable sweep axes, and ``--figures``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.io import figure_style, figures, forked, psd_figures
from tbsym.solve.io.compare import compare_datasets, write_comparison
from tbsym.solve.io.figure_style import content_limit, grouped, output_title, psd_unit_text, unit_text
from tbsym.solve.io.results import RandomResponse, to_dataset, write_result_files
from tbsym.solve.model.response import output_group
from tbsym.solve.study.sweep_labels import axis_label, value_text

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SOURCES = ("earthquake", "irregularity")
OUTPUTS = ("locomotive.lateral_acceleration", "bridge_midpoint.vertical_displacement",
           "vehicle1.w11L.vertical_force", "vehicle1.w11R.vertical_force", "vehicle1.w11L.lateral_force")
UNITS = ("m/s^2", "m", "N", "N", "N")
# The PSD of every synthetic output is g(t)·exp(−ω/DECAY): 99.9 % of its power below DECAY·ln 1000.
DECAY = 4.0  # rad/s


def synthetic_response(method: str = "pem", nt: int = 81) -> RandomResponse:
    """Every output with its own SD peak time; a PSD g(t)·exp(−ω/DECAY) per source and output."""
    time = np.linspace(0.0, 4.0, nt)
    centres = np.linspace(1.0, 3.0, len(OUTPUTS))[np.newaxis, :, np.newaxis]
    weights = np.array([1.0, 0.3])[:, np.newaxis, np.newaxis]
    variance = weights * (0.05 + np.exp(-(((time - centres) / 0.5) ** 2)))
    mean = np.zeros((len(OUTPUTS), nt))
    if method == "monte_carlo":
        sd = np.sqrt(np.concatenate([variance, variance.sum(axis=0, keepdims=True)]))
        return RandomResponse(time=time, sources=SOURCES, outputs=OUTPUTS, units=UNITS, variance=variance,
                              mean=mean, method="monte_carlo", n_samples=50, seed=3, sd_lower=0.8 * sd,
                              sd_upper=1.25 * sd, confidence_level=0.95, confidence_method="chi-square")
    omega = np.linspace(0.1, 100.0, 1000)
    psd_time = time[::8]
    envelope = 1.0 + psd_time  # g(t)
    psd = (weights[..., np.newaxis] * np.ones((1, len(OUTPUTS), 1, 1))
           * np.exp(-omega / DECAY)[np.newaxis, np.newaxis, :, np.newaxis] * envelope)
    return RandomResponse(time=time, sources=SOURCES, outputs=OUTPUTS, units=UNITS, variance=variance,
                          mean=mean, method="pem", omega=omega, psd_time=psd_time, psd=psd)


@pytest.fixture(scope="module")
def pem():
    return to_dataset(synthetic_response("pem"))


@pytest.fixture(scope="module")
def monte_carlo():
    return to_dataset(synthetic_response("monte_carlo"))


@pytest.fixture
def drawn(monkeypatch):
    """The figures saved during the test, {file name: Figure}, still written to disk."""
    saved = {}
    original = figure_style.save

    def keep(figure, path, fmt=None):
        saved[path.name] = figure
        return original(figure, path, fmt)

    monkeypatch.setattr(figure_style, "save", keep)
    monkeypatch.setattr(forked, "can_fork", lambda: False)  # the figures kept must be drawn in this process
    return saved


def lines_by_label(axis) -> dict:
    return {line.get_label(): line for line in axis.get_lines()}


def legend_texts(figure) -> list[str]:
    legends = list(figure.legends) + [axis.get_legend() for axis in figure.axes if axis.get_legend()]
    return [text.get_text() for legend in legends for text in legend.get_texts()]


def every_font_size(figure) -> list[float]:
    legends = list(figure.legends) + [axis.get_legend() for axis in figure.axes if axis.get_legend()]
    return [text.get_fontsize() for legend in legends for text in legend.get_texts()]


# ------------------------------------------------------------------ names, units, limits


def test_the_content_limit_holds_the_stated_fraction_of_the_power():
    omega = np.linspace(0.0, 200.0, 20001)
    assert content_limit(omega, np.exp(-omega / DECAY)) == pytest.approx(DECAY * math.log(1000.0), abs=0.02)
    flat = np.linspace(0.0, 50.0, 5001)
    assert content_limit(flat, np.ones((3, flat.size))) == pytest.approx(0.999 * 50.0, abs=0.011)
    assert content_limit(flat, np.zeros(flat.size)) == 50.0  # no power: the whole grid


def test_units_are_mathtext_and_outputs_read_as_words():
    assert unit_text("m/s^2") == "m/s$^{2}$" and unit_text("rad/s^2") == "rad/s$^{2}$" and unit_text("N") == "N"
    assert psd_unit_text("m/s^2") == "(m/s$^{2}$)$^{2}$/(rad/s)" and psd_unit_text("m") == "m$^{2}$/(rad/s)"
    assert output_title("locomotive.lateral_acceleration") == "locomotive: lateral acceleration"
    assert output_title("bridge_midpoint.vertical_displacement") == "bridge midpoint: vertical displacement"
    assert output_title("vehicle3.w12R.derailment_margin") == "vehicle 3, wheel w12R: derailment margin Q − cP"
    from matplotlib.mathtext import MathTextParser

    parser = MathTextParser("path")
    for text in (unit_text("m/s^2"), psd_unit_text("m/s^2"), psd_unit_text("rad")):
        parser.parse(text)  # raises on bad mathtext


def test_outputs_fall_into_the_groups_of_the_case_points():
    points = {"bridge_midpoint": {"x": 100.0}, "pier_top": {"x": 40.0}, "locomotive": {"vehicle": 0, "body": "c"}}
    assert output_group("pier_top.lateral_acceleration", points, 3) == "bridge"  # by the point, not its name
    assert output_group("locomotive.vertical_acceleration", points, 3) == "vehicles"
    assert output_group("vehicle2.pitch_displacement", points, 3) == "vehicles"
    assert output_group("vehicle1.w11L.vertical_force", points, 3) == "wheel_forces"
    assert grouped(OUTPUTS) == {"vehicles": [OUTPUTS[0]], "bridge": [OUTPUTS[1]], "wheel_forces": list(OUTPUTS[2:])}
    assert grouped(["deck_a.lateral_displacement"], {"deck_a.lateral_displacement": "vehicles"}) == \
        {"vehicles": ["deck_a.lateral_displacement"]}


def test_sweep_axes_read_with_a_name_and_a_unit():
    assert axis_label("excitation.earthquake.apparent_velocity") == "apparent wave velocity $v_e$ (m/s)"
    assert axis_label("train.speed_kmh") == "train speed $V$ (km/h)"
    assert axis_label("bridge.deck.mystery_length_m") == "mystery length (m)"
    assert value_text("excitation.earthquake.apparent_velocity", 600.0) == "$v_e$ = 600 m/s"
    assert value_text("excitation.earthquake.apparent_velocity", math.inf) == "$v_e$ = ∞"
    assert value_text("excitation.sources", "earthquake+irregularity") == "earthquake + irregularity"


# ------------------------------------------------------------------ the figures of a run


def test_a_run_draws_one_figure_per_group_and_the_wheel_forces_by_kind(tmp_path, pem, drawn):
    notes = []
    write_result_files(synthetic_response("pem"), tmp_path, dataset=pem, notify=notes.append)
    names = sorted(path.name for path in tmp_path.iterdir() if path.suffix == ".png")
    # the wheel forces get their SD figure only; the case's outputs their PSD figures too
    assert names == ["psd_bridge.png", "psd_map_bridge.png", "psd_map_vehicles.png", "psd_vehicles.png",
                     "sd_bridge.png", "sd_vehicles.png", "sd_wheel_forces.png"]
    assert notes[0] == "drawing figures…" and notes[1].startswith("drew 7 figures in ")
    wheel = drawn["sd_wheel_forces.png"]
    panels = [axis for axis in wheel.axes if axis.get_visible()]
    assert [axis.get_title() for axis in panels] == ["vertical force P", "lateral force Q"]
    assert [len(axis.get_lines()) for axis in panels] == [2, 1]
    np.testing.assert_array_equal(panels[0].get_lines()[1].get_ydata(),
                                  pem["sd"].sel(source="combined", output=OUTPUTS[3]).values)
    for name, figure in drawn.items():
        assert min(every_font_size(figure), default=9) >= 9, name
        labels = [axis.get_ylabel() for axis in figure.axes] + [axis.get_xlabel() for axis in figure.axes]
        assert not any("^2" in label and "$" not in label for label in labels), name
    vehicles = drawn["sd_vehicles.png"].axes[0]
    assert vehicles.get_ylabel() == "SD (m/s$^{2}$)" and vehicles.get_title() == "locomotive: lateral acceleration"
    for source in ("combined", *SOURCES):
        label = figure_style.source_text(source)
        np.testing.assert_array_equal(lines_by_label(vehicles)[label].get_ydata(),
                                      pem["sd"].sel(source=source, output=OUTPUTS[0]).values)


def test_the_psd_map_is_the_stored_psd_up_to_the_content_limit(tmp_path, pem, drawn):
    psd_figures.plot_psd_map(pem, OUTPUTS[:2], tmp_path / "map.png")
    axis = drawn["map.png"].axes[0]
    [mesh] = axis.collections
    omega = pem["omega"].values
    limit = 5.0 * math.ceil(DECAY * math.log(1000.0) / 5.0)  # 27.6 rad/s rounded up: 30
    assert axis.get_ylim()[1] == limit
    kept = omega <= limit + 1e-9  # the grid point at 30 rad/s, to rounding
    expected = pem["psd"].sel(source="combined", output=OUTPUTS[0]).values[kept]
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(expected.shape), expected, rtol=1e-15)
    colour_bars = [axis.get_ylabel() for axis in drawn["map.png"].axes if axis.get_ylabel().startswith("S (")]
    assert colour_bars == ["S ((m/s$^{2}$)$^{2}$/(rad/s))", "S (m$^{2}$/(rad/s))"]


def test_the_psd_at_three_times_is_on_a_log_scale_from_the_time_of_the_largest_sd(tmp_path, pem, drawn):
    used = psd_figures.plot_psd(pem, OUTPUTS[:2], None, tmp_path / "psd.png")
    kept = pem["psd_time"].values
    for axis, output in zip(drawn["psd.png"].axes, OUTPUTS[:2]):
        assert axis.get_yscale() == "log"
        t_max = float(pem["t_max"].sel(source="combined", output=output))
        nearest = kept[int(np.argmin(np.abs(kept - t_max)))]
        times = psd_figures.psd_times(pem, output)
        assert times[0] == nearest and len(set(times)) == 3
        index = int(np.argmin(np.abs(kept - nearest)))
        line = lines_by_label(axis)[f"t = {nearest:.3g} s"]
        shown = pem["omega"].values <= axis.get_xlim()[1] + 1e-9
        np.testing.assert_array_equal(line.get_ydata(),
                                      pem["psd"].sel(source="combined", output=output).values[shown, index])
        # each source at the first time, dashed: their sum is the combined curve
        parts = [lines_by_label(axis)[source].get_ydata() for source in SOURCES]
        np.testing.assert_allclose(parts[0] + parts[1], line.get_ydata(), rtol=1e-12)
    assert used == psd_figures.psd_times(pem, OUTPUTS[0])[0]
    with pytest.raises(InputError, match="no PSD"):
        psd_figures.plot_psd(to_dataset(synthetic_response("monte_carlo")), OUTPUTS[:1], None, tmp_path / "x.png")


@pytest.mark.parametrize("suffix, start", [(".png", PNG_SIGNATURE), (".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_the_format_follows_the_file_name_and_the_bytes_are_the_same_twice(tmp_path, pem, suffix, start):
    first, second = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    figures.plot_sd(pem, OUTPUTS[:2], first)
    figures.plot_sd(pem, OUTPUTS[:2], second)
    content = first.read_bytes()
    assert content.startswith(start) and content == second.read_bytes()
    assert b"CreationDate" not in content and b"<dc:date>" not in content


@pytest.mark.skipif(not forked.can_fork(), reason="needs os.fork and two cores")
def test_figures_drawn_in_two_processes_are_the_bytes_of_figures_drawn_in_one(tmp_path, pem, monkeypatch):
    two, one = tmp_path / "two", tmp_path / "one"
    two.mkdir()
    one.mkdir()
    alongside = []
    figures.draw_result_figures(pem, two, alongside=lambda: alongside.append("written"))
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    figures.draw_result_figures(pem, one, alongside=lambda: None)
    names = sorted(path.name for path in one.iterdir())
    assert alongside == ["written"] and len(names) == 7 and sorted(path.name for path in two.iterdir()) == names
    for name in names:
        assert (two / name).read_bytes() == (one / name).read_bytes(), name


def test_monte_carlo_bands_are_one_hatched_legend_entry_per_source(tmp_path, monte_carlo, drawn):
    figures.plot_sd(monte_carlo, OUTPUTS[:2], tmp_path / "mc.png")
    figure = drawn["mc.png"]
    bands = [text for text in legend_texts(figure) if "band" in text]
    assert bands == ["all sources: 95 % band", "earthquake: 95 % band", "irregularity: 95 % band"]
    assert "95 % band (chi-square" in figure.get_suptitle()
    fills = figure.axes[0].collections
    assert len(fills) == 3 and len({fill.get_hatch() for fill in fills}) == 3
    assert all(fill.get_facecolor().size == 0 or fill.get_facecolor()[0][3] == 0 for fill in fills)  # no tinted fill
    edges = [line.get_ydata() for line in figure.axes[0].get_lines()]
    lower = monte_carlo["sd_lower"].sel(source="combined", output=OUTPUTS[0]).values
    assert any(np.array_equal(edge, lower) for edge in edges)


def test_pem_against_monte_carlo_is_drawn_in_the_papers_style(tmp_path, pem, monte_carlo, drawn):
    comparison = compare_datasets(pem, monte_carlo, OUTPUTS[:2], label_a="pem", label_b="mc")
    write_comparison(comparison, pem, monte_carlo, tmp_path / "cmp")
    [(name, figure)] = drawn.items()
    assert name.startswith(".compare.png.")  # written under a temporary name, then renamed
    assert (tmp_path / "cmp" / "compare.png").read_bytes().startswith(PNG_SIGNATURE)
    axis = figure.axes[0]
    lines = lines_by_label(axis)
    np.testing.assert_array_equal(lines["PEM"].get_ydata(), pem["sd"].sel(source="combined", output=OUTPUTS[0]).values)
    markers = lines["Monte Carlo, 50 samples"]
    assert markers.get_linestyle() == "None" and markers.get_marker() == "o"
    every = monte_carlo.sizes["time"] // 40
    np.testing.assert_array_equal(markers.get_ydata(),
                                  monte_carlo["sd"].sel(source="combined", output=OUTPUTS[0]).values[::every])
    assert [text.get_text() for text in figure.legends[0].get_texts()] == \
        ["PEM", "Monte Carlo, 50 samples", "95 % band of the Monte Carlo SD (chi-square)"]
    difference = comparison.rows[0].curve_difference
    assert axis.texts[0].get_text() == f"curve difference {100 * difference:.2f} %"
    drawn.clear()
    write_comparison(compare_datasets(pem, pem), pem, pem, tmp_path / "same")  # two PEM runs: overlaid
    [figure] = drawn.values()
    assert "PEM against Monte Carlo" not in figure.get_suptitle()
    # every output compared, the wheel-rail forces left out of the figure (they are in the table)
    assert [axis.get_title() for axis in figure.axes] == [output_title(name) for name in OUTPUTS[:2]]


def test_history_panels_name_quantity_and_unit_and_the_record_is_drawn_under_them(tmp_path, drawn):
    from tbsym.solve.excitation.records import GroundRecord
    from tbsym.solve.methods.history import HistoryResult, plot_history

    time = np.linspace(0.0, 2.0, 201)
    record = GroundRecord(0.01, np.vstack([np.sin(3.0 * np.arange(301) * 0.01), np.zeros(301)]), "quake.csv")
    result = HistoryResult(time, OUTPUTS[:2], UNITS[:2], np.vstack([np.sin(time), np.cos(time)]),
                           np.zeros((2, time.size)), record=record)
    plot_history(result, tmp_path / "history.png", outputs=[OUTPUTS[1]])
    figure = drawn["history.png"]
    history, below = figure.axes
    assert history.get_ylabel() == "vertical displacement (m)" and history.get_xlabel() == "time t (s)"
    np.testing.assert_array_equal(history.get_lines()[0].get_ydata(), np.cos(time))
    [lateral] = below.get_lines()  # the vertical component is zero: not drawn
    np.testing.assert_array_equal(lateral.get_ydata(), record.acceleration[0])
    assert below.get_xlim() == (0.0, 2.0) and "quake.csv" in below.get_title()
    assert below.get_ylabel() == "acceleration (m/s$^{2}$)"
    assert [text.get_text() for text in figure.legends[0].get_texts()] == \
        ["total: gravity + inputs", "gravity alone", "lateral ground acceleration"]
    with pytest.raises(InputError, match="not outputs of this history"):
        plot_history(result, tmp_path / "bad.png", outputs=["nowhere.x"])


# ------------------------------------------------------------------ --figures


def test_figure_outputs_choose_what_is_drawn(tmp_path, pem):
    write_result_files(synthetic_response("pem"), tmp_path, dataset=pem, figure_outputs=(OUTPUTS[2],),
                       psd_outputs=(OUTPUTS[2],))
    assert sorted(path.name for path in tmp_path.iterdir() if path.suffix == ".png") == \
        ["psd_map_wheel_forces.png", "psd_wheel_forces.png", "sd_wheel_forces.png"]


def test_writing_in_place_removes_the_figures_of_an_earlier_result(tmp_path):
    from tbsym.solve.io.results import write_results

    folder = tmp_path / "case"
    folder.mkdir()
    for name in ("sd.png", "psd.png", "psd_map_vehicles.png"):  # an earlier version's, an earlier PEM's
        (folder / name).write_bytes(b"old figure")
    (folder / "case.toml").write_text("# the caller's own file\n")
    monte_carlo = synthetic_response("monte_carlo")
    one = RandomResponse(time=monte_carlo.time, sources=SOURCES, outputs=OUTPUTS[:1], units=UNITS[:1],
                         variance=monte_carlo.variance[:, :1], mean=monte_carlo.mean[:1], method="monte_carlo",
                         n_samples=50, seed=3, sd_lower=monte_carlo.sd_lower[:, :1],
                         sd_upper=monte_carlo.sd_upper[:, :1], confidence_level=0.95, confidence_method="chi-square")
    write_results(one, folder)  # overwrite=None: file by file, as a sweep writes its cases
    assert sorted(path.name for path in folder.iterdir()) == ["case.toml", "results.nc", "sd_vehicles.png",
                                                              "summary.json"]


TINY_CASE = """[bridge]
n_modes = 4
[train]
vehicles = ["locomotive"]
[outputs]
names = ["locomotive.lateral_acceleration"]
[assessment]
enabled = false
"""


@pytest.mark.parametrize("command", [["run"], ["mc", "--samples", "2", "--seed", "1"],
                                     ["history", "--irregularity", "profile.csv"]])
def test_an_unknown_figures_output_fails_on_one_line_before_computing(tmp_path, capsys, monkeypatch, command):
    from tbsym.solve.methods import montecarlo_chunks, runner

    def refuse(*args, **kwargs):
        raise AssertionError("the model was built: --figures was not checked first")

    # every module holding the name, imported before the patch so that none keeps the refusal
    for module in (runner, montecarlo_chunks):
        monkeypatch.setattr(module, "build_model", refuse)
    case_file = tmp_path / "tiny.toml"
    case_file.write_text(TINY_CASE)
    out = tmp_path / "out"
    assert main([command[0], str(case_file), *command[1:], "--out", str(out),
                 "--figures", "locomotive.lateral_acceleration", "bridge_midpoint.roll"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "--figures bridge_midpoint.roll: not an output of the case" in err
    assert "allowed locomotive.lateral_acceleration" in err
    assert not out.exists()


# ------------------------------------------------------------------ sweeps


def test_a_sweep_figure_names_its_axis_and_draws_the_max_sd_of_each_case(tmp_path, drawn):
    from tbsym.solve.study.sweep_dataset import combine
    from tbsym.solve.study.sweep_figures import plot_sweep
    from tbsym.solve.study.sweep_spec import sweep_from_dict

    velocities = [600.0, 1200.0, 2400.0, "inf"]
    sweep = sweep_from_dict({"name": "ve", "base": "sect62",
                             "axes": {"excitation.earthquake.apparent_velocity": velocities}}, "ve.toml")
    time = np.linspace(0.0, 2.0, 41)
    directories, peaks = [], []
    for number, case in enumerate(sweep.cases):
        peak = 1.0 + number  # the case's max SD
        variance = np.tile((peak * np.sin(np.pi * time / 2.0)) ** 2, (1, 2, 1))
        response = RandomResponse(time=time, sources=("earthquake",), outputs=OUTPUTS[:2], units=UNITS[:2],
                                  variance=variance, mean=np.zeros((2, time.size)), method="pem",
                                  omega=np.linspace(0.5, 40.0, 80), psd_time=time[::10],
                                  psd=np.ones((1, 2, 80, 5)), case_text=case.text)
        directories.append(tmp_path / case.name)
        directories[-1].mkdir()
        to_dataset(response).to_netcdf(directories[-1] / "results.nc", engine="scipy")
        peaks.append(peak)
    written = plot_sweep(combine(sweep, directories), tmp_path / "figures")
    assert [path.name for path in written] == ["sd_by_apparent_velocity.png", "psd_by_apparent_velocity.png",
                                               "max_sd_vs_apparent_velocity.png"]
    # written through a temporary name: .max_sd_vs_apparent_velocity.png.<random>.partial
    by_name = {next(name for name in written_names if name in key): figure for key, figure in drawn.items()
               for written_names in [[path.name for path in written]]}
    axis = by_name["max_sd_vs_apparent_velocity.png"].axes[0]
    assert axis.get_xlabel() == "apparent wave velocity $v_e$ (m/s)" and axis.get_ylabel() == "max SD (m/s$^{2}$)"
    lines = lines_by_label(axis)
    np.testing.assert_array_equal(lines["all sources"].get_xdata(), [600.0, 1200.0, 2400.0])
    np.testing.assert_allclose(lines["all sources"].get_ydata(), peaks[:3], rtol=1e-12)
    np.testing.assert_allclose(lines["all sources, $v_e$ = ∞"].get_ydata(), [peaks[3]] * 2, rtol=1e-12)
    assert [text.get_text() for text in by_name["sd_by_apparent_velocity.png"].axes[0].get_legend().get_texts()] == \
        ["$v_e$ = 600 m/s", "$v_e$ = 1200 m/s", "$v_e$ = 2400 m/s", "$v_e$ = ∞"]
