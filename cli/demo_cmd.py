"""`hexsitl demo`: the main job end to end on the embedded defaults (about 15 minutes on 2 cores)."""

from __future__ import annotations

from pathlib import Path

import click

from hexsitl.cli.options import force_option

#: the final controller training of the best body (env steps, torch threads: one, because two OpenMP
#: threads collapse when another process holds a core)
FINAL_STEPS, FINAL_THREADS = 3_000_000, 1
#: simulated seconds the SITL vehicle races its mission (the evaluation flight's 12 s)
SITL_MISSION_S = 12.0
#: MISSION_ITEM_REACHED count at which the ground station would stop early (the time decides)
SITL_GATE_CAP = 10_000


def _section(title: str):
    click.secho(f"\n== {title}", bold=True)


def _gates(n) -> str:
    if n is None:
        return "- gates"
    n = float(n)
    return f"{n:.0f} gate{'s' if n != 1 else ''}" if n.is_integer() else f"{n:.1f} gates"


def _gate_list(values) -> str:
    return ", ".join(f"{v:.0f}" for v in values) + " gates" if values else "-"


def _lap(lap_time) -> str:
    return "no full lap" if lap_time is None else f"lap time {lap_time:.2f} s"


def demo_config(track: str, steps: int | None = None, generations: int | None = None):
    """The demo's evolution: a small run around the hexacopter with inheritance (docs/evolution.md).

    2 + 2 bodies, 2 generations, starting from one-gene mutants of the hexacopter; new bodies
    train 6 M steps, offspring 2 M from their parent's policy; one cold fresh-seed retraining of
    the best body and the baseline. Training starts and keep-best as the lab preset.
    """
    from hexsitl.evolution.config import EvolutionConfig

    lab = EvolutionConfig.preset_config("lab")
    config = EvolutionConfig.preset_config(
        "quick", track=track, mu=2, lambda_=2, generations=2, steps=6_000_000, inherit=True,
        inherit_steps=2_000_000, init="around:hexacopter", init_mutations=1, fresh_seeds=1,
        train_options=lab.train_options_dict)
    return config.replace(**{k: v for k, v in dict(steps=steps, generations=generations).items() if v is not None})


@click.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo-out", show_default=True)
@force_option("the --out folder (a previous demo's output)")
@click.option("--track", default="circle", show_default=True)
@click.option("--steps", type=click.IntRange(1), default=None, help="PPO steps per new body (default 6 M).")
@click.option("--generations", type=click.IntRange(0), default=None, help="Generations (default 2).")
@click.option("--workers", type=int, default=0, show_default=True, help="Concurrent trainings (0 = cores).")
@click.option("--sitl/--no-sitl", default=True, show_default=True, help="Fly the result as a MAVLink vehicle.")
def demo(out_dir, force, track, steps, generations, workers, sitl):
    """Hover and fly the standard hexacopter, evolve bodies on TRACK (a small run around the
    hexacopter), compare the best with the baseline, train its controller on, export it (ONNX,
    FMU, PX4) and race it as a MAVLink vehicle from a ground station."""
    from hexsitl.atomic import check_folder_target, output_folder

    check_folder_target(out_dir, force=force)
    with output_folder(out_dir, force=force) as out:
        _run(Path(out), Path(out_dir), track, steps, generations, workers, sitl)
    click.secho(f"\ndemo finished: everything is in {out_dir}", bold=True)


def _run(out: Path, shown: Path, track, steps, generations, workers, sitl) -> None:
    """The demo's steps, writing into `out` (a staging folder) and naming files by `shown`."""
    import numpy as np

    from hexsitl.evolution.config import ExecutionConfig
    from hexsitl.evolution.results import export_best, summarise
    from hexsitl.evolution.runner import evolve
    from hexsitl.exporters.fmu import export_fmu
    from hexsitl.exporters.onnx_export import export_onnx
    from hexsitl.exporters.px4 import export_px4
    from hexsitl.flight import fly_setpoints
    from hexsitl.learning import TrainConfig, evaluate, train
    from hexsitl.learning.artifacts import AIRFRAME
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.hover import hover
    from hexsitl.models.plot import save_airframe_png
    from hexsitl.tracks import Track
    from hexsitl.tracks.plot import save_track_png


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

    _section(f"3. evolution on {track}: every body learns its controller with PPO")
    config = demo_config(track, steps, generations)
    run_dir = out / "evolution"
    click.echo(f"mu={config.mu} lambda={config.lambda_} generations={config.generations}, starting around the "
               f"hexacopter, {config.steps / 1e6:g} M PPO steps per new body, {config.inherit_steps / 1e6:g} M for "
               f"offspring that inherit their parent's controller; {config.physics} physics; "
               f"at most {config.total_trainings} trainings")
    from hexsitl.cli.evolve_cmd import EvolutionDisplay

    display = EvolutionDisplay(True)
    try:
        evolve(config, run_dir, ExecutionConfig(workers=workers), on_progress=display)
    finally:
        display.stop()
    summary = summarise(run_dir)
    for g in summary["generations"]:
        click.echo(f"generation {g['generation']}: best {_gates(g['best_fitness'])}, "
                   f"population mean {g['mean_fitness']:.1f} gates, diversity {g['diversity']:.2f}")
    fresh = summary["fresh"]
    click.echo(f"best body: individual {summary['best_individual']}, {_gates(summary['best_fitness'])} in its "
               f"evaluation flight (the hexacopter at a cold budget: {_gates(summary['baseline_fitness'])})")
    if fresh["seeds"]:
        click.echo(f"both retrained from scratch with {len(fresh['seeds'])} fresh seed(s): best body "
                   f"{_gate_list(fresh['best']['fitness'])}, "
                   f"standard hexacopter {_gate_list(fresh['baseline']['fitness'])}")
    click.secho("What this shows: the whole pipeline on one track in minutes. What it does not: one short run "
                "with one retraining per body is no significance test, so it cannot say whether the evolved "
                "body is better than the hexacopter; docs/results.md has runs that test that.", fg="yellow")

    _section("4. the best body, with a final controller training (as the paper's final evaluations)")
    selected = export_best(run_dir, out / "selected")
    best = Airframe.load(selected / AIRFRAME, allow_collisions=True)
    save_airframe_png(best, out / "best.png", title=f"best body on {track}")
    h = hover(best)
    click.echo(f"mass {best.mass:.3f} kg, hover attitude (deg) {np.round(np.degrees(h.euler), 1).tolist()}, "
               f"thrust-to-weight {h.thrust_to_weight:.2f}; drawing -> {shown / 'best.png'}")
    final = TrainConfig(steps=FINAL_STEPS, seed=config.seed, physics=config.physics, threads=FINAL_THREADS,
                        keep_best_every=FINAL_STEPS // 6, **{k: v for k, v in config.train_options_dict.items()
                                                            if k != "keep_best_every"})
    click.echo(f"training its controller on for {FINAL_STEPS / 1e6:g} M steps from the run's policy "
               f"({FINAL_THREADS} thread{'s' if FINAL_THREADS != 1 else ''}, keeping the best evaluated policy)")
    train(best, Track.load(track), final, out / "best", init_from=selected)
    best_dir = out / "best"
    (best_dir / "evolution.json").write_bytes((selected / "evolution.json").read_bytes())
    ev = evaluate(best_dir)
    save_track_png(Track.load(track), out / "best-flight.png", trajectory=ev.trajectory, speeds=ev.speeds,
                   dt=ev.dt)
    click.echo(f"evaluation flight (12 s from the start): {_gates(ev.gates)}, {_lap(ev.lap_time)}, "
               f"{'crashed (' + ev.crash.replace('_', ' ') + ')' if ev.crashed else 'no crash'}; "
               f"trajectory -> {shown / 'best-flight.png'}")

    _section("5. exports")
    onnx_path = export_onnx(best_dir, out / "best.onnx")
    click.echo(f"ONNX controller -> {shown / 'best.onnx'} (flies {_gates(evaluate(onnx_path).gates)} with "
               "onnxruntime)")
    if h.feasible:
        export_px4(best, out / "best.params")
        click.echo(f"PX4 parameters -> {shown / 'best.params'}")
    export_fmu(best, out / "best.fmu")
    click.echo(f"FMU -> {shown / 'best.fmu'}")

    if sitl:
        _section("6. the result as a MAVLink vehicle (pymavlink ground station, fast mode)")
        from hexsitl.sitl.demo_flight import fly_mission

        r = fly_mission(onnx_path, gates=SITL_GATE_CAP, mission_s=SITL_MISSION_S)
        click.echo(f"heartbeat {r['heartbeat']}; takeoff to {r['takeoff_altitude']:.2f} m; the model-based "
                   f"controller brings it to rest at the track's start, then the policy races; the mission "
                   f"runs {SITL_MISSION_S:g} s of simulated time, the approach included")
        click.echo(f"{r['gates_reached']} gates reported by MISSION_ITEM_REACHED (the 12 s evaluation flight: "
                   f"{ev.gates}); landed {r['landed']}, disarmed {r['disarmed']}")
