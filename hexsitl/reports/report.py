"""`hexsitl report`: PNG figures, report.json and one self-contained HTML page for one or more evolution runs.

Runs are grouped by track; each group gets its fitness/diversity and learning-dynamics
figures (bands across runs when the group has several runs, else across the population's
bodies), and every run its best body (views, genome, hover solution) and the reward curves of
that body against the standard hexacopter.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.evolution.task import to_jsonable
from hexsitl.reports import curves as C
from hexsitl.reports import data as D
from hexsitl.reports import figures as F
from hexsitl.reports.html import Image, Page, Pre, Table, Text, write_page


@dataclass(frozen=True)
class ReportFiles:
    """What `write_report` wrote: the page, the PNG figures (in the order written) and the data file."""

    html: Path
    figures: tuple[Path, ...]
    data: Path


def slug(text: str) -> str:
    """A file-name-safe version of a run or track name."""
    s = re.sub(r"[^A-Za-z0-9_.-]+", "-", str(text)).strip("-.")
    return s or "x"


def _mean(values):
    return sum(values) / len(values) if values else None


def _run_row(run: D.RunData) -> tuple:
    best = D.best_body(run)
    seconds = sum(t.seconds or 0.0 for t in run.trainings.values())
    return (run.name, run.config.track, run.status, f"{max(0, len(run.generations) - 1)}/{run.config.generations}",
            len(run.trainings), None if best is None else best.individual,
            None if best is None else best.fitness,
            None if best is None else _mean(best.baseline_fitness),
            None if best is None else _mean(best.fresh_fitness),
            None if best is None else _mean(best.fresh_baseline_fitness), seconds / 3600.0)


_RUN_HEADER = ("run", "track", "status", "generations", "trainings", "best body", "best fitness",
               "baseline fitness", "best, fresh seeds (mean)", "baseline, fresh seeds (mean)",
               "training time [CPU-slot h]")


def _hover_table(h: dict) -> Table:
    att = h.get("attitude", {}).get("euler_deg", [None] * 3)
    margin = h.get("margin", {})
    rows = (("feasible", h.get("feasible")), ("mode", h.get("mode")),
            ("thrust-to-weight (torque-balanced)", h.get("thrust_to_weight")),
            ("hover command u", ", ".join(f"{v:.3f}" for v in h.get("u", []))),
            ("hover attitude roll, pitch, yaw [deg]", ", ".join("-" if v is None else f"{v:.1f}" for v in att)),
            ("force direction (body FRD)", ", ".join(f"{v:+.3f}" for v in h.get("force_direction", []))),
            ("moment margin roll/pitch/yaw [N m]", ", ".join(f"{margin.get(k, float('nan')):.4g}"
                                                            for k in ("roll", "pitch", "yaw"))),
            ("input cost u.u", h.get("input_cost")))
    return Table(("hover solution", "value"), rows, text_columns=(0, 1))


def _figure(fig, path: Path, dpi: int, written: list) -> bytes:
    png = F.png_bytes(fig, dpi)
    path.write_bytes(png)
    written.append(path)
    return png


def _p(v) -> str:
    return "-" if v is None or not v == v else f"{v:.3g}"


def _verdict_section(page, runs, out: Path, dpi: int, written: list, blob: dict) -> None:
    """Cold fresh-seed retrainings: best vs baseline (Holm over runs) and best vs generation 0's best."""
    from hexsitl.reports import verdict as V

    rows = V.verdicts(runs)
    blob["verdicts"] = [v.to_dict() for v in rows]
    if not rows:
        return
    sec = page.section("Verdicts (cold retrainings with fresh seeds)")
    sec.add(Text("One-sided Mann-Whitney U tests on the gates of K cold trainings from scratch with fresh "
                 "seeds at the run's cold budget; effect = P(a training of the first body beats one of "
                 "the second). Best vs baseline is Holm-corrected over the runs shown.", note=True))
    table = []
    for v in rows:
        b, i = v.vs_baseline, v.vs_initial
        table.append((v.run, v.track, len(v.best), f"{np.mean(v.best):.1f}", f"{np.mean(v.baseline):.1f}",
                      _p(b["effect"]), _p(b["p"]), _p(v.vs_baseline_holm),
                      "same body" if v.initial_is_best else ("-" if not v.initial else f"{np.mean(v.initial):.1f}"),
                      "-" if i is None else _p(i["effect"]), "-" if i is None else _p(i["p"]),
                      "-" if v.initial_vs_baseline is None else _p(v.initial_vs_baseline["effect"]),
                      "-" if v.initial_vs_baseline is None else _p(v.initial_vs_baseline_holm)))
    sec.add(Table(("run", "track", "K", "best mean", "baseline mean", "effect vs baseline", "p", "p (Holm)",
                   "gen-0 best mean", "effect vs gen 0", "p vs gen 0", "gen-0 best: effect vs baseline",
                   "p (Holm)"), tuple(table), text_columns=(0, 1, 8)))
    png = _figure(F.box_figure([v.run for v in rows], V.samples(rows),
                               _verdict_title(rows), "gates in 12 s"),
                  out / layout.VERDICTS_FIGURE, dpi, written)
    sec.add(Image(png, "Gates of the fresh-seed retrainings (every training a dot).", "verdicts"))


def _verdict_title(rows) -> str:
    """The verdict figure's title: what it shows, then its result, wrapped to fit the figure."""
    from hexsitl.reports import verdict as V

    width = max(60, 45 * len(rows))  # characters that fit above len(rows) panels
    return "cold retrainings with fresh seeds\n" + F._wrap(V.headline(rows), width)


def _limits_section(page, runs, mode, blob: dict) -> None:
    """Each body's policies' gates beside its optimal fitness (hexsitl.reports.limits)."""
    from hexsitl.reports.limits import run_limits

    rows = [r for run in runs for r in run_limits(run, mode)]
    blob["limits"] = [r.to_dict() for r in rows]
    if not rows:
        return
    sec = page.section("Learned vs limit (policies' gates against the body's optimal fitness)")
    sec.add(Text("Optimal fitness: gates of the body's time-optimal flight within the 12 s fitness flight "
                 "(hexsitl optimal; the fastest any controller could fly it in this physics). Ratio = a "
                 "policy's gates / the optimal fitness; a policy above 1 would be a bug in the optimum. "
                 "'-': not solved (hexsitl report --optimal solve computes it and caches it beside the run).",
                 note=True))
    table = []
    for r in rows:
        o = r.optimum
        source = "-" if o is None else (o.source if o.converged else f"none: {o.reason}")
        table.append((r.run, r.track, r.body, r.individual, None if o is None else o.fitness, source,
                      r.run_gates, r.ratio(r.run_gates), len(r.fresh), r.median, r.ratio(r.median), r.best,
                      r.ratio(r.best)))
    sec.add(Table(("run", "track", "body", "id", "optimal fitness", "optimum from", "gates in the run", "ratio",
                   "K fresh", "median gates (fresh)", "median ratio", "best gates (fresh)", "best ratio"),
                  tuple(table), text_columns=(0, 1, 2, 5)))


def write_report(run_dirs, out_dir, *, dpi: int = 100, window: int | None = None,
                 optimal: str = "cached") -> ReportFiles:
    """Write the report of the given runs into `out_dir` (created; existing report files replaced).

    Args:
        run_dirs: evolution run folders (RUN with RUN/run.sqlite).
        dpi: resolution of the PNG figures.
        window: smoothing window of the reward curves (default: each run's dynamics_window).
        optimal: the bodies' optimal fitness beside their policies' gates (`OptimumMode`): "off",
            "cached" (stored in an optimal-fitness run or in the optimal cache; default) or
            "solve" (solve the missing ones and cache them: `hexsitl.optimal.cache`).
    """
    from hexsitl.reports.optimum import OptimumMode

    mode = OptimumMode.parse(optimal)
    from hexsitl import __version__

    runs = D.load_runs(run_dirs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    blob: dict = {"format": "hexsitl-report", "hexsitl_version": __version__, "runs": [], "tracks": {}}
    page = Page("hexsitl evolution report")
    page.intro.append(Text(f"{len(runs)} run(s): " + ", ".join(f"{r.name} ({r.path})" for r in runs)))
    page.intro.append(Text("Bands are 95 % t-intervals of the mean. Fitness is gates passed in the 12 s "
                           "evaluation flight" + ("; in runs with fitness optimal (" + ", ".join(
                               r.name for r in runs if r.config.optimal) + ") it is the gates of the body's "
                               "time-optimal flight, no training" if any(r.config.optimal for r in runs)
                               else "") + ".", note=True))
    page.section("Runs").add(Table(_RUN_HEADER, tuple(_run_row(r) for r in runs)))

    for track, group in D.group_by_track(runs).items():
        sec = page.section(f"Track {track}")
        fitness, diversity = D.fitness_series(group), D.diversity_series(group)
        across = D.Across.RUNS if len(group) > 1 else D.Across.INDIVIDUALS
        dynamics = {m: D.dynamics_series(group, m, across) for m in D.DYNAMICS_METRICS}
        blob["tracks"][track] = {"runs": [r.name for r in group],
                                 "fitness": {k: v.to_dict() for k, v in fitness.items()},
                                 "diversity": diversity.to_dict(),
                                 "dynamics": {k: v.to_dict() for k, v in dynamics.items()}}
        if not any(r.generations for r in group):
            sec.add(Text("No generation has closed yet.", note=True))
            continue
        name = slug(track)
        png = _figure(F.fitness_figure(fitness, diversity, f"{track}: {len(group)} run(s)"),
                      out / f"fitness_{name}.png", dpi, written)
        sec.add(Image(png, f"Mean and max fitness and diversity of the population after each generation "
                           f"({len(group)} run(s); band across runs).", "fitness and diversity"))
        if all(r.config.optimal for r in group):  # the search trained nothing: no learning dynamics
            sec.add(Text("No learning-dynamics figure: the runs' bodies were solved (fitness optimal), "
                         "not trained.", note=True))
            continue
        png = _figure(F.dynamics_figure(dynamics, f"{track}: learning dynamics of the population"),
                      out / f"dynamics_{name}.png", dpi, written)
        sec.add(Image(png, "Learning-dynamics metrics of the population's trainings after each generation; "
                           f"band across {across.value}" + (" (a single run: its bodies)" if len(group) == 1
                                                            else " (each run: mean over its population)") + ".",
                      "learning dynamics"))

    _verdict_section(page, runs, out, dpi, written, blob)
    _limits_section(page, runs, mode, blob)
    best_sec = page.section("Best bodies")
    curve_sec = page.section("Episodic reward: best body vs baseline")
    for i, run in enumerate(runs):
        best = D.best_body(run)
        record = {"name": run.name, "path": str(run.path), "status": run.status,
                  "config": run.config.to_dict(), "summary": dict(zip(_RUN_HEADER, _run_row(run)))}
        blob["runs"].append(record)
        if best is None:
            best_sec.add(Text(f"{run.name}: no generation closed yet, so no best body.", note=True))
            continue
        airframe = best.airframe()
        hover = D.hover_summary(airframe, run.config.hover_mode)
        record["best"] = {"individual": best.individual, "generation": best.generation,
                          "genome": best.genome.tolist(), "fitness": best.fitness,
                          "fresh_fitness": list(best.fresh_fitness), "hover": hover,
                          "stored_hover": best.hover}
        tag = f"{i}_{slug(run.name)}"
        title = f"{run.name}: individual {best.individual} (generation {best.generation}), {best.fitness:g} gates"
        png = _figure(F.body_figure(airframe, title), out / f"best_{tag}.png", dpi, written)
        best_sec.add(Text(f"{title}; mass {airframe.mass:.3f} kg, {airframe.n_rotors} rotors, "
                          f"{airframe.propeller.name} propellers."),
                     Image(png, "Top and isometric views (red cw, blue ccw, green thrust axes).", "best body"),
                     Table(("arm", "l [mm]", "psi_a [deg]", "theta_a [deg]", "psi_m [deg]", "theta_m [deg]",
                            "spin"), tuple(tuple(r.values()) for r in D.genome_table(best.genome)),
                           "genome", text_columns=(6,)),
                     _hover_table(hover))
        curves = C.reward_curves(run, window)
        assert curves is not None  # None only before a generation closes, and this run has a best body
        record["reward_curves"] = {
            g.label: {"keys": [c.key for c in g.curves], "windows": [c.window for c in g.curves],
                      "grid": g.grid.tolist(), "band": g.band.to_dict()} for g in (curves.best, curves.baseline)}
        if not curves.best.curves and not curves.baseline.curves:
            curve_sec.add(Text(f"{run.name}: no recorded learning curves.", note=True))
            continue
        png = _figure(F.reward_figure(curves, f"{run.name}: best body vs baseline"),
                      out / f"rewards_{tag}.png", dpi, written)
        curve_sec.add(Image(png, f"{run.name}: episode returns during training of the best body "
                                 f"({len(curves.best.curves)} training(s): its own and fresh seeds) and of the "
                                 f"baseline ({len(curves.baseline.curves)}), same budget.", "reward curves"))

    conf = page.section("Configurations")
    for run in runs:
        conf.add(Text(f"{run.name} ({run.path / 'config.toml'})"), Pre(run.config.to_toml()))
    html_path = write_page(page, out / layout.REPORT_HTML)
    data_path = out / layout.REPORT_DATA
    data_path.write_text(json.dumps(to_jsonable(blob), indent=2, allow_nan=False) + "\n")
    return ReportFiles(html_path, tuple(written), data_path)


__all__ = ["ReportFiles", "slug", "write_report"]
