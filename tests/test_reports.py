"""Tests of `hexsitl report`: statistics on known samples, the exact data behind every figure of a
synthetic run store written through RunStore's API, the PNGs and the self-contained HTML page."""

from __future__ import annotations

import base64
import json
import math
from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import stats as sps

from hexsitl.cli.main import cli, main
from hexsitl.evolution.config import EvolutionConfig, ExecutionConfig
from hexsitl.evolution.population import Body
from hexsitl.evolution.records import GenerationRecord
from hexsitl.evolution.store import RunStore
from hexsitl.evolution.task import Finished, IndividualOutcome, IndividualTask
from hexsitl.metrics.learning import smooth
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import standard_genome
from hexsitl.reports import curves as C
from hexsitl.reports import data as D
from hexsitl.reports.report import write_report
from hexsitl.reports.stats import holm, mann_whitney, t_band, u_statistic

PNG = b"\x89PNG\r\n\x1a\n"
CONFIG = EvolutionConfig(track="circle", mu=2, lambda_=2, generations=1, steps=200, fresh_seeds=1,
                         dynamics_window=4, seed=1, evaluator="test_evolution_standin:evaluate",
                         hover_test="test_evolution_standin:hover")


# ---- statistics on known samples -----------------------------------------------------------------
def test_t_band_of_known_samples():
    band = t_band([1.0, 2.0, 3.0, 4.0, 5.0])
    half = sps.t.ppf(0.975, 4) * math.sqrt(2.5) / math.sqrt(5)  # s^2 = 2.5 (ddof 1)
    assert band.mean[0] == 3.0 and band.n[0] == 5
    assert band.high[0] - 3.0 == pytest.approx(half, rel=1e-12) and half == pytest.approx(1.963243, abs=1e-6)
    assert (band.low[0], band.high[0]) == pytest.approx(sps.t.interval(0.95, 4, loc=3.0, scale=math.sqrt(0.5)))
    # columns: missing values left out; one sample gives no band; none gives no mean
    m = np.array([[1.0, 7.0, np.nan], [3.0, np.nan, np.nan]])
    b = t_band(m)
    assert list(b.n) == [2, 1, 0] and b.mean[0] == 2.0 and b.mean[1] == 7.0 and np.isnan(b.mean[2])
    assert b.high[0] - 2.0 == pytest.approx(sps.t.ppf(0.975, 1) * 1.0)  # s = sqrt(2), /sqrt(2)
    assert np.isnan(b.low[1]) and np.isnan(b.high[2])
    assert t_band([[4.0], [4.0], [4.0]]).low[0] == 4.0  # no spread: a zero-width band
    assert t_band([1.0, 2.0, 3.0], level=0.9).high[0] == pytest.approx(2.0 + sps.t.ppf(0.95, 2) / math.sqrt(3))


def test_mann_whitney_matches_scipy_documented_example_and_hand_counts():
    males, females = [19, 22, 16, 29, 24], [20, 11, 17, 12]  # scipy.stats.mannwhitneyu docs
    r = mann_whitney(males, females)
    assert r.u == 17.0 and r.p == pytest.approx(0.11111, abs=1e-5) and r.n_x == 5 and r.n_y == 4
    assert r.effect == pytest.approx(17 / 20)
    assert mann_whitney(females, males).u == 20 - 17  # U_x + U_y = n_x n_y
    # hand counts: 1 beats nothing, each 2 ties one 2 (1/2), nothing beats 3
    assert u_statistic([1, 2, 2], [2, 3]) == 1.0
    low = mann_whitney([1, 2, 3], [4, 5, 6])
    assert low.u == 0.0 and low.p == pytest.approx(0.1) and low.effect == 0.0  # exact: 2 / C(6, 3)
    assert mann_whitney([1, 2, 3, 4], [5, 6, 7, 8]).p == pytest.approx(2 / 70)
    assert mann_whitney([1, 2, 3], [4, 5, 6], "less").p == pytest.approx(0.05)
    same = mann_whitney([2, 2, 2], [2, 2])
    assert same.p == 1.0 and same.u == 3.0 and same.effect == 0.5
    assert math.isnan(mann_whitney([np.nan], [1.0]).p)
    assert mann_whitney([1, np.nan, 3], [2]).n_x == 2


def test_holm_adjustment():
    assert list(holm([0.01, 0.04, 0.03])) == pytest.approx([0.03, 0.06, 0.06])
    out = holm([0.5, np.nan, 0.2])
    assert out[0] == pytest.approx(0.5) and np.isnan(out[1]) and out[2] == pytest.approx(0.4)
    assert list(holm([0.9, 0.8])) == [1.0, 1.0]


# ---- a synthetic run store with known values -------------------------------------------------------
GENOMES = {0: standard_genome(), 1: standard_genome() * [0.9, 1, 1, 1, 1, 1],
           2: Airframe.load("tilted").genome, 3: standard_genome() * [1.1, 1, 1, 1, 1, 1]}
FITNESS = {0: 4.0, 1: 2.0, 2: 6.0}  # individual 3 failed the hover test: fitness 0 untrained
SPEED = {0: 1.0, 1: None, 2: 3.0}
CURVE_STEPS = 10 * np.arange(1, 21)


def _dynamics(i):
    return {"t_b": i, "t_c": None, "t_b_steps": 100 * (i + 1), "t_c_steps": None, "learning_speed": SPEED[i],
            "max_reward": 10 * FITNESS[i], "stability": 0.1 * (i + 1)}


def _task(key, kind, individual, genome):
    return IndividualTask(key, kind, individual, tuple(map(tuple, genome)), "5in", key, 1, 200, "realistic", 1,
                          "", "/nowhere")


def _finished(fitness, rewards, dynamics):
    outcome = IndividualOutcome(fitness, int(fitness), None, float(max(rewards)), False, 200, 1.0, 0.1,
                                np.asarray(rewards, dtype=float), CURVE_STEPS, None, None, {})
    return Finished(outcome, dynamics, "host", 1, 1800.0)


def _synthetic(run, generations=2, offset=0.0):
    """Run "A" (offset 0) or "B": gen 0 bodies 0, 1; gen 1 offspring 2, 3 (3 untrained)."""
    store = RunStore.create(run, CONFIG)
    store.set_meta("baseline", {"name": "hexacopter", "propeller": "5in", "genome": standard_genome().tolist()})
    store.set_meta("status", "finished" if generations == 2 else "running")
    hover = {"feasible": True}
    store.add_bodies(0, [(i, i, Body(GENOMES[i], None, 1, None, (), True, hover), 0.5) for i in (0, 1)])
    for i in (0, 1):
        store.add_training(_task(f"ind/{i:05d}", "individual", i, GENOMES[i]),
                           _finished(FITNESS[i] + offset, np.arange(20.0), _dynamics(i)), f"ind/{i:05d}")
    store.add_training(_task("baseline/0", "baseline", None, GENOMES[0]),
                       _finished(5.0, 3 * np.arange(20.0), None), "baseline/0")
    store.add_generation(GenerationRecord(0, (0, 1), (4.0 + offset, 2.0 + offset), 4.0 + offset, 3.0 + offset,
                                          0.5 + offset, 0.5, "t"))
    if generations == 2:
        store.add_bodies(1, [(2, 0, Body(GENOMES[2], 0, 1, None, (), True, hover), 0.7),
                             (3, 1, Body(GENOMES[3], 1, 1, None, (), False, {"feasible": False}), 0.9)])
        store.add_training(_task("ind/00002", "individual", 2, GENOMES[2]),
                           _finished(6.0, np.arange(20.0), _dynamics(2)), "ind/00002")
        store.add_training(_task("ind/00003", "individual", 3, GENOMES[3]), None)
        store.add_training(_task("fresh-best/0", "fresh-best", 2, GENOMES[2]),
                           _finished(5.0, 2 * np.arange(20.0), None), "fresh-best/0")
        store.add_training(_task("fresh-baseline/0", "fresh-baseline", None, GENOMES[0]),
                           _finished(7.0, 4 * np.arange(20.0), None), "fresh-baseline/0")
        store.add_generation(GenerationRecord(1, (2, 0), (6.0, 4.0), 6.0, 5.0, 0.25, 0.8, "t"))
    store.close()
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    return _synthetic(root / "A"), _synthetic(root / "B", generations=1, offset=2.0)


def test_fitness_and_diversity_series_are_the_generation_records(runs):
    data = D.load_runs(runs)
    assert [r.name for r in data] == ["A", "B"] and data[0].best_id == 2 and data[1].best_id == 0
    f = D.fitness_series(data)
    mean, best = f["mean_fitness"], f["max_fitness"]
    np.testing.assert_array_equal(mean.values, [[3.0, 5.0], [5.0, np.nan]])
    np.testing.assert_array_equal(best.values, [[4.0, 6.0], [6.0, np.nan]])
    assert list(mean.generations) == [0, 1] and mean.rows == ("A", "B") and mean.across == "runs"
    assert list(mean.band.mean) == [4.0, 5.0] and list(mean.band.n) == [2, 1]
    assert mean.band.high[0] == pytest.approx(4.0 + sps.t.ppf(0.975, 1))  # s = sqrt 2, n = 2
    assert np.isnan(mean.band.low[1])
    div = D.diversity_series(data)
    np.testing.assert_array_equal(div.values, [[0.5, 0.25], [2.5, np.nan]])


def test_dynamics_series_of_population_newborns_and_individuals(runs):
    data = D.load_runs(runs)
    mr = D.dynamics_series(data, "max_reward")  # population means: A g0 (0, 1), g1 (2, 0); B g0 (0, 1)
    np.testing.assert_array_equal(mr.values, [[30.0, 50.0], [30.0, np.nan]])
    speed = D.dynamics_series(data, "learning_speed")  # individual 1's speed is undefined: left out
    np.testing.assert_array_equal(speed.values, [[1.0, 2.0], [1.0, np.nan]])
    tb = D.dynamics_series(data[:1], "t_b_steps")
    np.testing.assert_array_equal(tb.values, [[150.0, 200.0]])
    newborn = D.dynamics_series(data[:1], "stability", members="newborn")  # g1: 2 trained, 3 untrained
    np.testing.assert_allclose(newborn.values, [[0.15, 0.3]])
    ind = D.dynamics_series(data[:1], "max_reward", across="individuals")
    assert ind.rows == ("A#0", "A#1") and ind.across == "individuals"
    np.testing.assert_array_equal(ind.values, [[40.0, 60.0], [20.0, 40.0]])
    assert list(ind.band.mean) == [30.0, 50.0]
    with pytest.raises(KeyError):
        D.dynamics_series(data, "gates")


def test_best_body_and_genome_table(runs):
    a, b = D.load_runs(runs)
    best = D.best_body(a)
    assert (best.individual, best.generation, best.fitness) == (2, 1, 6.0)
    np.testing.assert_array_equal(best.genome, GENOMES[2])
    assert best.fresh_fitness == (5.0,) and best.baseline_fitness == (5.0,) and best.fresh_baseline_fitness == (7.0,)
    assert best.airframe().same_body(Airframe.load("tilted"))
    assert D.best_body(b).individual == 0 and D.best_body(b).fresh_fitness == ()
    rows = D.genome_table(standard_genome())
    assert len(rows) == 6 and rows[1]["l_mm"] == pytest.approx(240.0) and rows[1]["psi_a_deg"] == pytest.approx(60.0)
    assert [r["spin"] for r in rows[:2]] == ["cw", "ccw"]
    hover = D.hover_summary(Airframe.load("hexacopter"))
    assert hover["feasible"] and hover["u"] == pytest.approx([hover["u"][0]] * 6)


def test_reward_curves_known_values(runs):
    a = D.load_runs(runs)[0]
    assert C.curve_window(20, 4) == 2 and C.curve_window(100000, 1000) == 1000 and C.curve_window(5, 1000) == 1
    curves = C.reward_curves(a, points=20)
    assert [c.key for c in curves.best.curves] == ["fresh-best/0", "ind/00002"]
    assert [c.key for c in curves.baseline.curves] == ["baseline/0", "fresh-baseline/0"]
    s = smooth(np.arange(20.0), 2)
    np.testing.assert_array_equal(s[:3], [0.0, 0.5, 1.5])  # centred median of 2: mean of r[t-1], r[t]
    np.testing.assert_array_equal(curves.best.grid, CURVE_STEPS)
    np.testing.assert_allclose(curves.best.band.mean, 1.5 * s)  # mean of 1x and 2x the rewards
    np.testing.assert_allclose(curves.baseline.band.mean, 3.5 * s)
    assert curves.baseline.label == "baseline (hexacopter)"
    np.testing.assert_array_equal(curves.best.curves[1].rewards, np.arange(20.0))


def _check_page(html: str, out):
    class Images(HTMLParser):
        def __init__(self):
            super().__init__()
            self.sources, self.tags = [], set()

        def handle_starttag(self, tag, attrs):
            self.tags.add(tag)
            if tag == "img":
                self.sources.append(dict(attrs)["src"])

    parser = Images()
    parser.feed(html)
    assert not {"script", "link", "iframe", "object", "embed"} & parser.tags
    assert "http://" not in html and "https://" not in html and "url(" not in html
    pngs = [base64.b64decode(s.split(",", 1)[1]) for s in parser.sources]
    assert all(s.startswith("data:image/png;base64,") for s in parser.sources)
    return pngs


def test_report_writes_non_empty_pngs_and_a_self_contained_page(runs, tmp_path):
    files = write_report(runs, tmp_path / "report", dpi=50)
    names = sorted(p.name for p in files.figures)
    assert names == ["best_0_A.png", "best_1_B.png", "dynamics_circle.png", "fitness_circle.png",
                     "rewards_0_A.png", "rewards_1_B.png", "verdicts.png"]
    for p in files.figures:
        assert p.stat().st_size > 1000 and p.read_bytes().startswith(PNG)
    html = files.html.read_text()
    embedded = _check_page(html, tmp_path)
    assert sorted(embedded) == sorted(p.read_bytes() for p in files.figures)  # every figure, each once
    for text in ("Track circle", "Best bodies", "mu = 2", "hover solution", "thrust-to-weight", "genome"):
        assert text in html
    import json

    blob = json.loads(files.data.read_text())
    assert blob["tracks"]["circle"]["fitness"]["mean_fitness"]["values"] == [[3.0, 5.0], [5.0, None]]
    assert blob["runs"][0]["best"]["individual"] == 2


def test_report_of_a_run_without_closed_generations(tmp_path):
    RunStore.create(tmp_path / "new", CONFIG).close()
    files = write_report([tmp_path / "new"], tmp_path / "out", dpi=40)
    assert files.figures == ()
    assert "No generation has closed yet" in files.html.read_text()


def test_report_cli_on_runs_made_by_the_evolution_runner(tmp_path):
    from hexsitl.evolution.runner import evolve

    for seed in (3, 4):
        evolve(CONFIG.replace(seed=seed, fresh_seeds=1), tmp_path / f"run{seed}", ExecutionConfig(backend="inline"))
    result = CliRunner().invoke(cli, ["report", str(tmp_path / "run3"), str(tmp_path / "run4"),
                                      "--out", str(tmp_path / "out"), "--dpi", "40", "--optimal", "cached"],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "7 figures" in result.output and (tmp_path / "out" / "index.html").is_file()
    data = D.load_runs([tmp_path / "run3", tmp_path / "run4"])
    with RunStore.open(tmp_path / "run3") as store:  # the plotted max fitness is the store's record
        assert list(D.fitness_series(data)["max_fitness"].values[0]) == [g.best_fitness for g in store.generations()]


def test_report_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as exc:
        main(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert "no run store" in capsys.readouterr().err
    (tmp_path / "cmp").mkdir()
    (tmp_path / "cmp" / "compare.toml").write_text("")
    with pytest.raises(SystemExit):
        main(["report", str(tmp_path / "cmp"), "--out", str(tmp_path / "out")])
    assert "is a comparison" in capsys.readouterr().err


def test_verdicts_test_the_cold_retrainings_by_value(tmp_path):
    from scipy import stats

    from hexsitl.evolution.runner import evolve
    from hexsitl.reports.data import load_runs
    from hexsitl.reports.stats import holm
    from hexsitl.reports.verdict import verdicts

    dirs = [evolve(CONFIG.replace(seed=seed, fresh_seeds=4, fresh_initial_best=True, generations=2),
                   tmp_path / f"run{seed}", ExecutionConfig(backend="inline")) for seed in (3, 8)]
    rows = verdicts(load_runs(dirs))
    assert len(rows) == 2
    with RunStore.open(dirs[0]) as store:
        fresh = {t.key: t.fitness for t in store.trainings() if t.key.startswith("fresh")}
    v = rows[0]
    assert list(v.best) == [fresh[f"fresh-best/{r}"] for r in range(4)]
    assert list(v.baseline) == [fresh[f"fresh-baseline/{r}"] for r in range(4)]
    raw = []
    for row in rows:
        expected = stats.mannwhitneyu(row.best, row.baseline, alternative="greater").pvalue
        if len(set(row.best) | set(row.baseline)) == 1:
            expected = 1.0
        assert row.vs_baseline["p"] == pytest.approx(expected)
        raw.append(row.vs_baseline["p"])
        if row.initial_is_best:
            assert row.vs_initial is None and row.initial == ()
        else:
            assert len(row.initial) == 4
            assert row.vs_initial["p"] == pytest.approx(
                stats.mannwhitneyu(row.best, row.initial, alternative="greater").pvalue)
            assert row.initial_vs_baseline["p"] == pytest.approx(
                stats.mannwhitneyu(row.initial, row.baseline, alternative="greater").pvalue)
    assert [r.vs_baseline_holm for r in rows] == pytest.approx(list(holm(raw)))
    files = write_report(dirs, tmp_path / "report", dpi=40)
    assert "Verdicts (cold retrainings with fresh seeds)" in files.html.read_text()
    from hexsitl.reports.verdict import headline

    wins = sum(r.vs_baseline_holm < 0.05 for r in rows)
    assert headline(rows).startswith(f"final best beats the baseline in {wins} of {len(rows)} runs")


# ---- learned vs limit: the bodies' optimal fitness beside their policies' gates ---------------------
def test_learned_vs_limit_solves_once_caches_and_reads_the_cache(tmp_path, monkeypatch):
    from hexsitl.optimal import solve_optimal
    from hexsitl.reports.limits import run_limits
    from hexsitl.tracks import Track

    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path / "cache"))  # an empty cache of optima
    cached = tmp_path / "cache" / "optimal"

    run = D.load_run(_synthetic(tmp_path / "A"))
    assert run_limits(run, "off") == []
    cold = run_limits(run, "cached")  # nothing cached yet: no optimum, gates still shown
    assert [r.body for r in cold] == ["final best", "generation-0 best", "hexacopter"]
    assert all(r.optimum is None for r in cold) and not cached.exists()
    assert [r.run_gates for r in cold] == [6.0, 4.0, 5.0] and cold[0].fresh == (5.0,) and cold[2].fresh == (7.0,)
    solved = run_limits(run, "solve")
    track = Track.load("circle")
    for r, genome in zip(solved, (GENOMES[2], GENOMES[0], standard_genome())):
        truth = solve_optimal(Airframe.from_genome(genome, "5in"), track, "paper")
        assert r.optimum.converged and r.optimum.fitness == truth.fitness and r.optimum.total_time == truth.total_time
        assert r.ratio(r.run_gates) == r.run_gates / truth.fitness and 0 < r.ratio(r.run_gates) <= 1
        assert r.ratio(r.median) == r.median / truth.fitness if r.fresh else math.isnan(r.ratio(r.median))
    # generation 0's best is the hexacopter's genome: solved once, the baseline's is the cached value
    assert [r.optimum.source for r in solved] == ["solved", "solved", "cache"]
    assert len(list(cached.glob("*.json"))) == 2  # one record per distinct body
    again = run_limits(run, "cached")  # from the cache's records, no solve
    assert [r.optimum.source for r in again] == ["cache"] * 3
    assert [r.optimum.fitness for r in again] == [r.optimum.fitness for r in solved]
    d = again[0].to_dict()
    assert d["median_ratio"] == 5.0 / solved[0].optimum.fitness and d["run_ratio"] == 6.0 / solved[0].optimum.fitness
    files = write_report([tmp_path / "A"], tmp_path / "report", dpi=40)  # the library default: cached
    blob = json.loads(files.data.read_text())
    assert [r["optimum"]["fitness"] for r in blob["limits"]] == [r.optimum.fitness for r in solved]
    assert "Learned vs limit" in files.html.read_text()


def test_an_optimal_fitness_runs_report_reads_the_optima_from_its_store(tmp_path):
    from hexsitl.evolution.runner import evolve
    from hexsitl.reports.limits import run_limits

    cfg = CONFIG.replace(fitness="optimal", mu=2, lambda_=1, generations=1, fresh_seeds=2, init="around:hexacopter",
                         hover_test="hexsitl.models.hover:hover")
    run = evolve(cfg, tmp_path / "run", ExecutionConfig(backend="inline"))
    data = D.load_run(run)
    rows = run_limits(data, "cached")
    assert rows and all(r.optimum.source == "run store" and r.run_gates is None for r in rows)
    best = data.training_of(data.best_id)
    assert rows[0].optimum.fitness == best.extra["optimal"]["fitness"] == best.fitness
    assert rows[-1].optimum.fitness == data.trainings["baseline/0"].fitness
    assert rows[0].fresh == tuple(t.fitness for k, t in sorted(data.trainings.items()) if k.startswith("fresh-best"))
    result = CliRunner().invoke(cli, ["report", str(run), "--out", str(tmp_path / "rep"), "--dpi", "30",
                                      "--optimal", "cached"])
    assert result.exit_code == 0, result.output
    blob = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert blob["limits"][0]["optimum"]["source"] == "run store"
    assert not list((tmp_path / "rep").glob("dynamics_*.png"))  # nothing was trained in the search
    assert (tmp_path / "rep" / "fitness_circle.png").is_file()
