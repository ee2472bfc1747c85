"""`hexsitl demo`: the main job end to end on the embedded defaults (about 15 minutes on 2 cores)."""

from __future__ import annotations

from pathlib import Path

import click


def _section(title: str):
    click.secho(f"\n== {title}", bold=True)


@click.command()
@click.option("--out", "out_dir", type=click.Path(), default="demo-out", show_default=True)
@click.option("--track", default="circle", show_default=True)
@click.option("--steps", type=int, default=None, help="PPO steps per body (default: the quick preset's).")
@click.option("--generations", type=int, default=None, help="Generations (default: the quick preset's).")
@click.option("--workers", type=int, default=0, show_default=True, help="Concurrent trainings (0 = cores).")
@click.option("--sitl/--no-sitl", default=True, show_default=True, help="Fly the result as a MAVLink vehicle.")
def demo(out_dir, track, steps, generations, workers, sitl):
    """Hover and fly the standard hexacopter, evolve bodies on TRACK (quick preset), compare the
    best with the baseline, export it (ONNX, FMU, PX4) and fly it from a MAVLink ground station."""
    import numpy as np

    from hexsitl.evolution.config import EvolutionConfig, ExecutionConfig
    from hexsitl.evolution.results import export_best, summarise
    from hexsitl.evolution.runner import evolve
    from hexsitl.exporters.fmu import export_fmu
    from hexsitl.exporters.onnx_export import export_onnx
    from hexsitl.exporters.px4 import export_px4
    from hexsitl.flight import fly_setpoints
    from hexsitl.learning import evaluate
    from hexsitl.learning.artifacts import AIRFRAME
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.hover import hover
    from hexsitl.models.plot import save_airframe_png
    from hexsitl.tracks import Track
    from hexsitl.tracks.plot import save_track_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    _section("1. the standard hexacopter")
    base = Airframe.load("hexacopter")
    res = hover(base)
    click.echo(f"mass {base.mass:.4f} kg, inertia diag {np.round(np.diag(base.inertia), 5).tolist()} kg m^2")
    click.echo(f"hover feasible {res.feasible}: U* = {np.round(res.u, 4).tolist()}, "
               f"thrust-to-weight {res.thrust_to_weight:.2f}")
    save_airframe_png(base, out / "hexacopter.png")

    _section("2. model-based flight (hover allocation + LQR on the CasADi linearisation, realistic physics)")
    flight = fly_setpoints(base, [[0, 0, -1.0], [1.0, 0, -1.0], [1.0, 1.0, -2.0]], seconds_each=4.0)
    click.echo(f"1 m north, then 1 m east and 1 m up: final error {flight.final_error * 100:.2f} cm, "
               f"within 5 cm {flight.settle_time} s after the last step")

    _section(f"3. evolution on {track} (quick preset: every body learns its controller with PPO)")
    overrides = {"track": track}
    if steps:
        overrides["steps"] = steps
    if generations is not None:
        overrides["generations"] = generations
    config = EvolutionConfig.preset_config("quick", **overrides)
    run_dir = out / "evolution"
    if run_dir.exists():
        import shutil

        shutil.rmtree(run_dir)
    click.echo(f"mu={config.mu} lambda={config.lambda_} generations={config.generations} steps={config.steps:,} "
               f"physics={config.physics}: {config.total_trainings} trainings")
    from hexsitl.cli.evolve_cmd import EvolutionDisplay

    display = EvolutionDisplay(True)
    try:
        evolve(config, run_dir, ExecutionConfig(workers=workers), on_progress=display)
    finally:
        display.stop()
    summary = summarise(run_dir)
    for g in summary["generations"]:
        click.echo(f"generation {g['generation']}: best {g['best_fitness']}, mean {g['mean_fitness']:.1f}, "
                   f"diversity {g['diversity']:.2f}")
    fresh = summary["fresh"]
    click.echo(f"best body: {summary['best_fitness']} gates (baseline {summary['baseline_fitness']})")
    click.echo(f"retrained from scratch with {len(fresh['seeds'])} fresh seeds: best body {fresh['best']['fitness']} "
               f"(mean {fresh['best']['mean']}), standard hexacopter {fresh['baseline']['fitness']} "
               f"(mean {fresh['baseline']['mean']})")

    _section("4. the best body")
    best_dir = export_best(run_dir, out / "best")
    best = Airframe.load(best_dir / AIRFRAME, allow_collisions=True)
    save_airframe_png(best, out / "best.png", title=f"best body on {track}")
    h = hover(best)
    click.echo(f"mass {best.mass:.3f} kg, hover attitude (deg) {np.round(np.degrees(h.euler), 1).tolist()}, "
               f"thrust-to-weight {h.thrust_to_weight:.2f}; drawing -> {out / 'best.png'}")
    ev = evaluate(best_dir)
    save_track_png(Track.load(track), out / "best-flight.png", trajectory=ev.trajectory, speeds=ev.speeds)
    click.echo(f"evaluation: {ev.gates} gates in 12 s, lap time {ev.lap_time}; trajectory -> {out / 'best-flight.png'}")

    _section("5. exports")
    onnx_path = export_onnx(best_dir, out / "best.onnx")
    click.echo(f"ONNX controller -> {onnx_path} (flies {evaluate(onnx_path).gates} gates with onnxruntime)")
    if h.feasible:
        click.echo(f"PX4 parameters -> {export_px4(best, out / 'best.params').path}")
    click.echo(f"FMU -> {export_fmu(best, out / 'best.fmu').path}")

    if sitl:
        _section("6. the result as a MAVLink vehicle (pymavlink ground station, fast mode)")
        from hexsitl.sitl.demo_flight import fly_mission

        r = fly_mission(onnx_path, gates=4, mission_s=20.0)
        click.echo(f"heartbeat {r['heartbeat']}; takeoff to {r['takeoff_altitude']:.2f} m; "
                   f"{r['gates_reached']} gates reported by MISSION_ITEM_REACHED; landed {r['landed']}, "
                   f"disarmed {r['disarmed']}")
    click.secho(f"\ndemo finished: everything is in {out}", bold=True)
