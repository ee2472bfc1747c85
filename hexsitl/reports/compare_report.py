"""The comparison's report: radar and box-plot PNGs, comparison.json/.csv and one self-contained HTML page."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from hexsitl import layout
from hexsitl.atomic import output_folder
from hexsitl.evolution.task import to_jsonable
from hexsitl.reports import figures as F
from hexsitl.reports.compare_data import METRICS, comparison_table, load_comparison, radar_values
from hexsitl.reports.html import Image, Page, Pre, Table, Text, write_page
from hexsitl.reports.report import ReportFiles

_HEADER = ("task", "design", "n", "median", "baseline median", "max", "baseline max", "lap time [s]",
           "baseline lap time [s]", "max reward (median)", "baseline max reward (median)", "U", "effect",
           "p", "p (Holm)", "verdict")


def _cells(r) -> tuple:
    return (r.task, r.design, r.n, r.median, r.baseline_median, r.max, r.baseline_max, r.lap_time,
            r.baseline_lap_time, r.max_reward, r.baseline_max_reward, r.test.u, r.test.effect, r.test.p,
            r.p_holm, r.verdict)


def _design_rows(config) -> tuple:
    from hexsitl.reports.data import hover_summary

    rows = []
    for d in config.designs:
        a = d.airframe()
        h = hover_summary(a)
        rows.append((d.label, d.source, a.n_rotors, a.propeller.name, a.mass, h["feasible"], h["thrust_to_weight"]))
    return tuple(rows)


def limit_rows(out: Path, comp, mode) -> list[dict]:
    """Every (task, design): its trainings' gates (n, median, max) beside the design's optimal fitness
    on that task, and the ratios (optimum from the optimal cache, or solved with mode solve)."""
    from hexsitl.reports.compare import task_dir
    from hexsitl.reports.optimum import OptimumCache, OptimumMode, body_optimum, gates_summary
    from hexsitl.tracks import Track

    mode = OptimumMode.parse(mode)
    if mode is OptimumMode.OFF:
        return []
    cfg, cache, rows = comp.config, OptimumCache(), []
    designs = {d.label: d for d in cfg.designs}
    for task in comp.tasks:
        track = task_dir(out, cfg, task) / layout.TRACK
        if not track.is_file():
            continue
        toml = Track.load(track).to_toml()  # canonical text: the cache key
        for label in comp.designs:
            d = designs[label]
            o = body_optimum(d.genome, d.propeller, toml, cfg.physics, cache, mode, label)
            n, median, best = gates_summary(comp.samples["fitness"][task][label])
            rows.append({"task": task, "design": label, "optimum": None if o is None else o.to_dict(),
                         "optimal_fitness": None if o is None else o.fitness, "n": n, "median": median,
                         "max": best, "median_ratio": math.nan if o is None else o.ratio(median),
                         "max_ratio": math.nan if o is None else o.ratio(best)})
    return rows


def write_compare_report(out, report_dir=None, *, dpi: int = 100, alpha: float = 0.05,
                         optimal: str = "cached") -> ReportFiles:
    """Write the comparison report of the folder `out` (default into OUT/report); works mid-run.

    The report folder is written beside its place and renamed into it when complete. `optimal`
    (`OptimumMode`): each design's optimal fitness per task beside its gates, "cached" (default:
    only what the optimal cache holds, never slow), "solve" (solve the missing ones, D x T
    solves, and cache them) or "off".

    Files: radar_max.png, radar_median.png, box_fitness.png, box_lap_time.png,
    box_max_reward.png, comparison.csv, comparison.json and index.html.
    """
    out = Path(out)
    comp = load_comparison(out)
    folder = Path(report_dir) if report_dir is not None else out / layout.REPORT_DIR
    rows = comparison_table(comp, alpha)
    limits = limit_rows(out, comp, optimal)
    # OUT/report is the comparison's own, replaced whole; another folder must be new or empty
    with output_folder(folder, force=report_dir is None) as tmp:
        names = _write(out, comp, rows, tmp, dpi, alpha, limits)
    return ReportFiles(folder / layout.REPORT_HTML, tuple(folder / n for n in names), folder / layout.COMPARE_JSON)


def _write(out: Path, comp, rows, tmp: Path, dpi: int, alpha: float, limits: list[dict]) -> list[str]:
    """The report's files, written into `tmp` (renamed into place afterwards); returns the figure names."""
    cfg = comp.config
    images, names = [], []

    def figure(fig, name, caption):
        png = F.png_bytes(fig, dpi)
        (tmp / name).write_bytes(png)
        names.append(name)
        images.append(Image(png, caption, name))

    for stat in ("max", "median"):
        figure(F.radar_figure(comp.tasks, radar_values(comp, stat), f"{stat} fitness over {cfg.repeats} trainings"),
               f"radar_{stat}.png", f"The {stat} fitness (gates) of each design on each task.")
    for metric, (title, unit) in METRICS.items():
        figure(F.box_figure(comp.tasks, comp.samples[metric], title, unit), f"box_{metric}.png",
               f"{title} of every training, per task and design (boxes: quartiles; dots: trainings"
               + ("; only trainings that completed a lap)." if metric == "lap_time" else ")."))

    with open(tmp / layout.COMPARE_CSV, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(_HEADER)
        w.writerows(["" if v is None else v for v in _cells(r)] for r in rows)
    data = {"format": "hexsitl-comparison", "config": cfg.to_dict(), "done": comp.done, "total": comp.total,
            "training_seconds": comp.seconds, "alpha": alpha, "rows": [r.to_dict() for r in rows],
            "limits": limits,
            "samples": {m: {t: {d: v.tolist() for d, v in per.items()} for t, per in tasks.items()}
                        for m, tasks in comp.samples.items()}}
    (tmp / layout.COMPARE_JSON).write_text(json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n")

    page = Page("hexsitl cross-task comparison")
    page.intro += [
        Text(f"{len(comp.designs)} designs x {len(comp.tasks)} tasks x {cfg.repeats} trainings of "
             f"{cfg.steps:,} env steps ({cfg.physics} physics): {comp.done} of {comp.total} trainings recorded, "
             f"{comp.seconds / 3600.0:.2f} h of training wall time summed over workers."),
        Text(f"Every design is tested against {cfg.baseline} with a two-sided Mann-Whitney U test of the "
             f"fitness per task; 'effect' is U / (n n_baseline), the chance that a training of the design "
             f"beats one of the baseline. Verdicts use Holm-adjusted p < {alpha:g} over the whole table. "
             "With K trainings per design, the smallest two-sided p-value the exact test can give is "
             "2 / C(2K, K): K = 3 can never reach 0.05, K = 4 can.", note=True)]
    page.section("Designs").add(Table(("design", "source", "rotors", "propeller", "mass [kg]", "hover-feasible",
                                       "thrust-to-weight"), _design_rows(cfg), text_columns=(0, 1, 3)))
    page.section("Fitness radar plots").add(*images[:2])
    page.section("Distributions").add(*images[2:])
    page.section(f"Each design against {cfg.baseline}").add(Table(_HEADER, tuple(_cells(r) for r in rows),
                                                                  text_columns=(0, 1, 15)))
    if limits:
        page.section("Learned vs limit (gates against the design's optimal fitness)").add(
            Text("Optimal fitness: gates of the design's time-optimal flight within the 12 s fitness flight "
                 "(hexsitl optimal). Ratio = gates / optimal fitness. '-': not in the optimal cache "
                 "(hexsitl compare --resume OUT --optimal solve computes and caches them).", note=True),
            Table(("task", "design", "optimal fitness", "n", "median gates", "median ratio", "max gates",
                   "max ratio"), tuple((r["task"], r["design"], r["optimal_fitness"], r["n"], r["median"],
                                        r["median_ratio"], r["max"], r["max_ratio"]) for r in limits),
                  text_columns=(0, 1)))
    page.section("Configuration").add(Text(f"{out / layout.COMPARE_CONFIG} (design genomes left out here)"),
                                      Pre(_toml(cfg)))
    write_page(page, tmp / layout.REPORT_HTML)
    return names


def _toml(cfg) -> str:
    import tomli_w

    d = cfg.to_dict()
    d["designs"] = [{k: v for k, v in x.items() if k != "genome"} for x in d["designs"]]
    return tomli_w.dumps(d)


__all__ = ["write_compare_report"]
