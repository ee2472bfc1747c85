"""What the figures show, checked by value: band and axis limits, legend entries against the drawn
artists, label positions against what they label, and every text inside the figure after layout.

No pixel comparisons: each test draws a figure with the Agg renderer and reads back the artists'
data and their extents in display coordinates.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.lines import Line2D

from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import standard_genome
from hexsitl.models.plot import describe, draw_airframe
from hexsitl.plane import segments_distance
from hexsitl.reports import curves as C
from hexsitl.reports import figures as F
from hexsitl.reports.data import GenerationSeries
from hexsitl.reports.stats import t_band
from hexsitl.tracks import list_tracks, load_track
from hexsitl.tracks.plot import _gate_labels, _gate_order, plot_track

ROOT = Path(__file__).resolve().parents[1]


# ---- helpers -------------------------------------------------------------------------------------
def _draw(fig):
    """Lay out and render `fig` (Agg); returns the renderer."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _inside_figure(fig, tol: float = 1.0) -> None:
    """Every drawn artist (titles, tick labels, legends, annotations) lies inside the figure."""
    renderer = _draw(fig)
    box = fig.get_tightbbox(renderer).transformed(fig.dpi_scale_trans)  # inches -> pixels
    assert box.x0 >= -tol and box.y0 >= -tol, (box, fig.bbox)
    assert box.x1 <= fig.bbox.x1 + tol and box.y1 <= fig.bbox.y1 + tol, (box, fig.bbox)


def _has_data(artist) -> bool:
    """The artist a legend entry stands for draws something: a finite point, a filled path or a segment."""
    if isinstance(artist, Line2D):
        x, y = (np.asarray(v, dtype=float) for v in artist.get_data())
        ok = np.isfinite(x) & np.isfinite(y)
        if not ok.any():
            return False
        # a line through isolated points draws nothing unless it has markers
        joined = ok[1:] & ok[:-1]
        return bool(joined.any() or artist.get_marker() not in (None, "None", "", " "))
    if isinstance(artist, PolyCollection):
        return any(np.isfinite(p.vertices).all() and len(p.vertices) > 2 for p in artist.get_paths())
    if isinstance(artist, LineCollection):
        return any(len(s) > 1 and np.isfinite(s).all() for s in artist.get_segments())
    return True  # patches (bounds box) and the like


def _legends_match_data(fig) -> None:
    for ax in fig.axes:
        handles, labels = ax.get_legend_handles_labels()
        if ax.get_legend() is None:
            continue
        assert handles, f"legend without entries on {ax.get_title()!r}"
        for h, label in zip(handles, labels):
            assert _has_data(h), f"legend entry {label!r} on {ax.get_title()!r} has nothing drawn"


def _series(title, unit, values, across="individuals"):
    v = np.asarray(values, dtype=float)
    return GenerationSeries(title, unit, np.arange(v.shape[1]), v, tuple(f"r{i}" for i in range(len(v))), across,
                            t_band(v))


def _dynamics(t_b=None, speed=None):
    t_b = [[100.0, 9000.0, 400.0], [9000.0, 200.0, 300.0], [300.0, 150.0, 8000.0]] if t_b is None else t_b
    speed = [[np.nan] * 3] * 3 if speed is None else speed
    return {"max_reward": _series("maximum reward", "reward", [[-5.0, 1.0, 3.0], [-2.0, 2.0, 4.0], [-4, 0, 6]]),
            "learning_speed": _series("learning speed", "reward / episode", speed),
            "stability": _series("stability", "reward / episode", [[0.1, 0.2, 0.1], [0.3, 0.1, 0.2], [0, 0.1, 0]]),
            "t_b_steps": _series("time of fastest learning progress", "env steps", t_b)}


def _axes_titled(fig, start):
    return next(ax for ax in fig.axes if ax.get_title().startswith(start))


# ---- report: learning dynamics ---------------------------------------------------------------------
def test_time_of_fastest_progress_band_and_axis_never_go_below_zero_steps():
    series = _dynamics()
    assert np.nanmin(series["t_b_steps"].band.low) < 0  # the t-band itself would go negative here
    fig = F.dynamics_figure(series, "t")
    _draw(fig)
    ax = _axes_titled(fig, "time of fastest learning progress")
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert bands and all(p.vertices[:, 1].min() >= 0.0 for c in bands for p in c.get_paths())
    bottom, top = ax.get_ylim()
    assert -0.05 * top <= bottom <= 0.0  # just below 0, so points at 0 show, never a negative step range
    assert all(t >= 0 for t in ax.get_yticks() if bottom <= t <= top)
    assert any("(>= 0)" in label for label in ax.get_legend_handles_labels()[1])


def test_every_legend_entry_of_the_report_figures_has_data_and_empty_panels_have_no_legend():
    speed = [[0.5, np.nan, np.nan], [np.nan, np.nan, 0.7], [np.nan, np.nan, np.nan]]  # isolated values only
    fig = F.dynamics_figure(_dynamics(speed=speed), "t")
    _legends_match_data(fig)
    ax = _axes_titled(fig, "learning speed")
    (mean,), (label,) = ax.get_legend_handles_labels()
    assert label == "the one of 3 individuals with a value"  # not the name of one of the rows
    assert mean.get_marker() == "o"  # isolated points are drawn as markers
    assert any("no value in generation 1" in t.get_text() for t in ax.texts)

    empty = F.dynamics_figure(_dynamics(), "t")  # learning speed undefined everywhere
    ax = _axes_titled(empty, "learning speed")
    assert ax.get_legend() is None and list(ax.get_yticks()) == []
    assert any("no value in any generation" in t.get_text() for t in ax.texts)


def test_each_dynamics_panel_says_what_it_shows_and_all_text_fits():
    fig = F.dynamics_figure(_dynamics(), "circle: learning dynamics of the population")
    for name, note in F.DYNAMICS_NOTES.items():
        assert any(note in ax.get_title() for ax in fig.axes), name
    assert "t_c" in F.DYNAMICS_NOTES["learning_speed"] and "10 %" in F.DYNAMICS_NOTES["learning_speed"]
    _inside_figure(fig)


def test_fitness_title_states_the_result_and_gates_start_at_zero():
    zeros = _series("max fitness of the population", "gates", [[0.0, 0.0, 0.0]], "runs")
    fig = F.fitness_figure({"mean_fitness": zeros, "max_fitness": zeros},
                           _series("diversity", "edit distance", [[1.0, 0.5, 0.2]], "runs"), "circle: 1 run(s)")
    _draw(fig)
    assert fig.get_suptitle() == "circle: 1 run(s); max fitness 0 gates in generation 0, 0 in generation 2"
    for ax in fig.axes[:2]:
        bottom, top = ax.get_ylim()
        assert top == 1.0 and -0.05 <= bottom <= 0.0  # not a +-0.05 range around 0 gates
    grow = _series("max fitness of the population", "gates", [[2.0, 5.0], [4.0, 7.0]], "runs")
    fig = F.fitness_figure({"mean_fitness": grow, "max_fitness": grow}, grow, "figure8: 2 run(s)")
    assert "max fitness (mean of 2 runs) 3 gates in generation 0, 6 in generation 1" in fig.get_suptitle()
    _legends_match_data(fig)
    _inside_figure(fig)


# ---- report: reward curves -------------------------------------------------------------------------
def _curve(key, n, step, level, window=1000):
    steps = step * np.arange(1, n + 1)
    return C.make_curve(key, level + np.sin(np.arange(n)), steps, window)


def test_a_short_training_is_left_out_of_the_mean_and_drawn_on_its_own():
    own = _curve("ind/00007", 200, 1000, 100.0)  # warm-started: 2e5 steps
    fresh = [_curve(f"fresh-best/{i}", 400, 2000, 10.0 * i) for i in range(3)]  # cold: 8e5 steps
    group = C.curve_group("best body", [own, *fresh])
    assert group.short == ("ind/00007",)
    assert np.isnan(group.values[0]).all() and group.band.n.max() == 3
    assert group.grid[0] == 2000 and group.grid[-1] == 800_000  # the full-length curves' overlap
    assert np.nanmean(group.band.mean) == pytest.approx(np.mean([np.mean(c.smoothed) for c in fresh]), abs=0.5)

    base = C.curve_group("baseline (hexacopter)", fresh)
    assert base.short == ()
    fig = F.reward_figure(C.RewardCurves("run", group, base, window=1000), "run: best body vs baseline")
    _draw(fig)
    ax = fig.axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert "best body, mean of 3 trainings" in labels
    assert any(lab.startswith("best body: its training in the run, 2e+05 env steps") and "not in the mean" in lab
               for lab in labels)
    title = ax.get_title()
    assert "sliding median over 20 to 40 episodes" in title
    assert "the 1000-episode window (dynamics_window or --window)" in title
    assert "best body ends at" in title and "baseline ends at" in title
    _legends_match_data(fig)
    _inside_figure(fig)


def test_smoothing_subtitle_explains_every_window():
    assert "(the run's dynamics_window, or the report's --window)" in F._smoothing([50], 50)
    text = F._smoothing([9, 12, 31], 1000)
    assert "9 to 31 episodes" in text and "1000-episode window" in text and "at most a tenth of each training" in text


# ---- comparison and verdict box plots, radar --------------------------------------------------------
def test_box_labels_sit_under_their_boxes_inside_the_figure_with_counts_and_medians():
    tasks = ["circle", "slalom", "shuttlerun", "figure8"]
    designs = ["hexacopter", "circle-best", "figure8-best", "a rather long design label"]
    samples = {t: {d: np.array([1.30, 1.36]) if (t, d) == ("circle", "hexacopter") else np.full(6, np.nan)
                   for d in designs} for t in tasks}
    samples["figure8"] = {d: np.array([-6.913, -4.4, -5.2]) for d in designs}  # the longest medians
    fig = F.box_figure(tasks, samples, "average lap time", "s")
    renderer = _draw(fig)
    for ax in fig.axes:
        ticks = ax.get_xticks()
        labels = ax.get_xticklabels()
        assert len(labels) == len(designs)
        boxes = [lab.get_window_extent(renderer) for lab in labels]
        for x, box in zip(ticks, boxes):  # centred on the tick, not offset from it
            tick_x = ax.transData.transform((x, 0.0))[0]
            assert abs(0.5 * (box.x0 + box.x1) - tick_x) < 1.0
        for a, b in zip(boxes, boxes[1:]):  # neighbours do not overlap
            assert a.x1 <= b.x0
        expected = {"circle": "n = 2\nmedian 1.33", "figure8": "n = 3\nmedian -5.2"}.get(ax.get_title(), "n = 0")
        assert labels[0].get_text().endswith(expected)
        assert ax.get_ylabel() == "average lap time [s]"
    circle = fig.axes[0]
    assert circle.get_ylim()[0] > 1.0  # lap times near 1.3 s keep their range (no squashing to 0)
    _inside_figure(fig)

    gates = {"run": {"final best": [0.0, 0.0, 0.0], "baseline": [0.0, 0.0, 0.0]}}
    fig = F.box_figure(["run"], gates, "cold retrainings with fresh seeds", "gates in 12 s")
    _draw(fig)
    bottom, top = fig.axes[0].get_ylim()
    assert top == 1.0 and -0.05 <= bottom <= 0.0 and fig.axes[0].get_ylabel() == "gates in 12 s"


def test_radar_starts_at_zero_and_reaches_at_least_one_gate():
    fig = F.radar_figure(["circle", "figure8", "slalom"], {"a": [0.0, 0.0, 0.0], "b": [0.0, np.nan, 0.0]}, "max")
    ax = fig.axes[0]
    assert ax.get_ylim() == (0.0, 1.0)
    _legends_match_data(fig)
    _inside_figure(fig)
    assert F.radar_figure(["c"], {"a": [10.0]}, "m").axes[0].get_ylim()[1] == pytest.approx(11.5)


# ---- tracks and evaluate --png ---------------------------------------------------------------------
@pytest.mark.parametrize("name", list_tracks())
def test_gate_numbers_sit_next_to_their_gate_and_off_the_path(name):
    track = load_track(name)
    labels = _gate_labels(track)
    labelled = sorted(i for indices in labels.values() for i in indices)
    assert labelled == list(range(track.n_gates))  # every gate once
    order = _gate_order(track)
    path = np.stack([order[:-1], order[1:]], axis=1)
    positions = np.array(list(labels))
    for (e, n), indices in labels.items():
        centre = track.gate_positions[indices[0], [1, 0]]
        assert all(np.allclose(track.gate_positions[i, :2], track.gate_positions[indices[0], :2]) for i in indices)
        size = float(track.gate_sizes[indices[0]])
        assert np.hypot(e - centre[0], n - centre[1]) <= 0.3 * size + 1e-5  # by its own gate (keys rounded to 1e-6)
        # nearer its own gate than any other gate's centre
        others = [np.hypot(e - p[1], n - p[0]) for j, p in enumerate(track.gate_positions) if j not in indices]
        assert not others or np.hypot(e - centre[0], n - centre[1]) < min(others) + 1e-9
    assert segments_distance(positions, path).min() >= 0.15  # not on the dotted path
    if name == "shuttlerun":  # the same gate flown both ways: one label
        assert sorted(map(tuple, labels.values())) == [(0, 3), (1, 2)]


def test_track_figure_texts_are_the_labels_and_everything_fits():
    for name in list_tracks():
        ax = plot_track(load_track(name))
        texts = [t.get_text() for t in ax.texts]
        assert sorted(int(i) for t in texts for i in t.split(",")) == list(range(load_track(name).n_gates))
        _legends_match_data(ax.figure)
        _inside_figure(ax.figure)


def test_flown_path_that_climbs_out_at_the_start_is_visible_in_the_height_strip():
    track = load_track("circle")
    x0, y0, z0 = track.start_position
    t = np.arange(24)
    path = np.stack([np.full(24, x0), np.full(24, y0) + 1e-4 * t, z0 - 0.0018 * t**2], axis=1)  # straight up
    ax = plot_track(track, trajectory=path, speeds=0.44 * t, subtitle="0 gates in 0.24 s; crashed (out of bounds)",
                    dt=0.01)
    fig = ax.figure
    assert len([a for a in fig.axes if a.get_label() != "<colorbar>"]) == 2
    height = next(a for a in fig.axes if a.get_ylabel() == "height -z [m]")
    assert height.get_xlabel() == "time [s]"
    line = height.get_lines()[0]
    assert np.allclose(line.get_xdata(), 0.01 * t) and np.allclose(line.get_ydata(), -path[:, 2])
    lo, hi = height.get_ylim()
    assert lo <= -track.bounds_max[2] and hi >= max(-track.bounds_min[2], -path[:, 2].max())  # bounds and path shown
    assert "crashed (out of bounds)" in ax.get_title()
    start = next(h for h, lab in zip(*ax.get_legend_handles_labels()) if lab == "start")
    assert start.get_markerfacecolor() == "none"  # hollow: the path under it shows
    assert any(lab.startswith("trajectory (0.00 m across)") for lab in ax.get_legend_handles_labels()[1])
    _legends_match_data(fig)
    _inside_figure(fig)


def test_evaluate_png_title_states_the_result(tmp_path, monkeypatch):
    import hexsitl.learning as learning
    from hexsitl.cli.main import cli
    from hexsitl.learning.evaluate import EvalResult

    track = load_track("circle")
    path = np.repeat(np.array([track.start_position]), 19, axis=0)
    path[:, 2] -= np.linspace(0.0, 1.1, 19)
    result = EvalResult(0, None, -10.0, True, "out_of_bounds", -10.0, 19, path, np.linspace(0, 5, 19))
    monkeypatch.setattr(learning, "evaluate", lambda *a, **k: result)
    captured = {}
    import hexsitl.tracks.plot as tplot

    real = tplot.save_track_png

    def spy(trk, target, **kwargs):
        captured.update(kwargs)
        return real(trk, target, **kwargs)

    monkeypatch.setattr(tplot, "save_track_png", spy)
    png = tmp_path / "flight.png"
    out = CliRunner().invoke(cli, ["evaluate", str(tmp_path), "--track", "circle", "--png", str(png), "--json"])
    assert out.exit_code == 0, out.output
    assert png.read_bytes().startswith(b"\x89PNG")
    assert captured["subtitle"] == "0 gates in 0.19 s; crashed (out of bounds)"
    assert captured["dt"] == pytest.approx(0.01)


# ---- airframe drawings -----------------------------------------------------------------------------
def _crowded_body():
    g = standard_genome()
    g[1, 0] = 0.09  # arm 1 short: its rotor sits over the core, beside rotors 0 and 2
    g[4, 0] = 0.10
    return Airframe.from_genome(g, "5in", name="crowded")


def test_rotor_labels_are_off_the_other_discs_and_the_figure_fits():
    body = _crowded_body()
    top, iso = draw_airframe(body)
    radius = body.propeller.diameter / 2
    for ax, view in ((top, "top"), (iso, "iso")):
        from hexsitl.models.plot import ISO_VIEW, TOP_VIEW, _Projector

        proj = _Projector(TOP_VIEW if view == "top" else ISO_VIEW)
        centres = proj(body.motor_positions)
        labels = [t for t in ax.texts if t.get_text().endswith("cw")]
        assert len(labels) == body.n_rotors
        for t in labels:
            i = int(t.get_text().split()[0])
            at = np.array(t.get_position())
            assert np.linalg.norm(at - centres[i]) == pytest.approx(1.45 * radius)  # by its own rotor
            others = np.delete(centres, i, axis=0)
            assert np.linalg.norm(others - at, axis=1).min() > 0.9 * radius, (view, t.get_text())
    _inside_figure(top.figure)
    labels = [t.get_text() for t in top.figure.legends[0].get_texts()]
    assert any("line of sight" in lab for lab in labels)  # the top view draws upward thrust as a dot
    tilted = draw_airframe(Airframe.load("tilted"))[0].figure
    assert not any("line of sight" in t.get_text() for t in tilted.legends[0].get_texts())


def test_describe_never_prints_minus_zero():
    text = describe(Airframe.load("quadcopter"))
    assert "-0.0" not in text and "CG (+0.0, +0.0, +0.0) mm" in text


# ---- learning-curve benchmark plots ----------------------------------------------------------------
def test_learning_plot_draws_the_public_code_only_where_its_data_is():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import plot_learning
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    data = json.loads((ROOT / "docs/learning/data/circle_paper_hexacopter.json").read_text())
    fig = plot_learning.learning_figure(data)
    try:
        ax_t, ax_s = fig.axes
        _draw(fig)
        for ax in (ax_t, ax_s):
            lo, hi = ax.get_xlim()
            for h, lab in zip(*ax.get_legend_handles_labels()):
                x = np.asarray(h.get_xdata(), dtype=float)
                assert ((x >= lo) & (x <= hi)).any(), lab  # a legend entry's data is inside its panel
        assert "public code (docs/conventions.md)" in ax_s.get_legend_handles_labels()[1]
        assert "public code (docs/conventions.md)" not in ax_t.get_legend_handles_labels()[1]
        assert ax_t.get_ylim()[0] >= -1.0
        assert fig.get_suptitle().endswith("4 of 5 seeds reach 54 gates")
        _inside_figure(fig)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)



def test_evaluate_outcome_in_words():
    from types import SimpleNamespace

    from hexsitl.cli.evaluate_cmd import _outcome

    flight = SimpleNamespace(gates=6, lap_time=7.47, crashed=False, crash="timeout", steps=1200, dt=0.01)
    assert _outcome(flight) == "6 gates in 12.00 s, lap 7.47 s; no crash (the 12 s flight ran out)"
    crash = SimpleNamespace(gates=0, lap_time=None, crashed=True, crash="out_of_bounds", steps=19, dt=0.01)
    assert _outcome(crash) == "0 gates in 0.19 s; crashed (out of bounds)"
