"""`hexsitl demo`: the main job end to end on the embedded defaults, in a few minutes."""

from __future__ import annotations

from pathlib import Path

import click


def _section(title: str):
    click.secho(f"\n== {title}", bold=True)


@click.command()
@click.option("--out", "out_dir", type=click.Path(), default="demo-out", show_default=True)
@click.option("--train-minutes", type=float, default=1.5, show_default=True,
              help="Wall-clock budget of the demo's PPO training.")
def demo(out_dir, train_minutes):
    """Show the standard hexacopter, hover it, fly it under LQR, train it on circle, export it."""
    import numpy as np

    from hexsitl.flight import fly_setpoints
    from hexsitl.learning import TrainConfig, evaluate, train
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.hover import hover
    from hexsitl.models.plot import save_airframe_png
    from hexsitl.tracks import Track
    from hexsitl.tracks.plot import save_track_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    _section("1. the standard hexacopter")
    body = Airframe.load("hexacopter")
    res = hover(body)
    click.echo(f"mass {body.mass:.4f} kg, inertia diag {np.round(np.diag(body.inertia), 5).tolist()} kg m^2")
    click.echo(f"hover feasible {res.feasible}: U* = {np.round(res.u, 4).tolist()}, "
               f"thrust-to-weight {res.thrust_to_weight:.2f}")
    save_airframe_png(body, out / "hexacopter.png")
    click.echo(f"drawing -> {out / 'hexacopter.png'}")

    _section("2. model-based flight (hover allocation + LQR, realistic physics)")
    flight = fly_setpoints(body, [[0, 0, -1.0], [1.0, 0, -1.0], [1.0, 1.0, -2.0]], seconds_each=4.0)
    click.echo(f"setpoint steps 1 m north, then 1 m east and 1 m up: final error {flight.final_error * 100:.2f} cm, "
               f"settled within 5 cm after {flight.settle_time} s")

    _section(f"3. PPO from scratch on circle ({train_minutes} min, paper physics)")
    run_dir = out / "circle-policy"
    cfg = TrainConfig(steps=None, minutes=train_minutes, physics="paper", seed=0, threads=2)
    from hexsitl.cli.progress import training_progress

    with training_progress(True, None, "training") as cb:
        result = train(body, "circle", cfg, run_dir, progress=cb)
    click.echo(f"{result.steps:,} steps in {result.seconds:.0f} s ({result.steps / result.seconds:,.0f} steps/s)")
    ev = evaluate(run_dir)
    click.echo(f"evaluation (12 s from the start): {ev.gates} gates, lap time {ev.lap_time}, crashed {ev.crashed}")
    save_track_png(Track.load("circle"), out / "circle-flight.png", trajectory=ev.trajectory, speeds=ev.speeds)
    click.echo(f"trajectory -> {out / 'circle-flight.png'}")

    _section("4. exports")
    from hexsitl.exporters.onnx_export import export_onnx

    onnx_path = export_onnx(run_dir, out / "policy.onnx")
    click.echo(f"ONNX controller -> {onnx_path}")
    ev2 = evaluate(onnx_path)
    click.echo(f"the ONNX file flies the same: {ev2.gates} gates")
    try:
        from hexsitl.exporters.px4 import export_px4
        from hexsitl.exporters.fmu import export_fmu
    except ImportError:  # pragma: no cover - exporters ship with hexsitl
        raise
    click.echo(f"PX4 parameters -> {export_px4(body, out / 'hexacopter.params')}")
    click.echo(f"FMU -> {export_fmu(body, out / 'hexacopter.fmu')}")
    click.secho("\ndemo finished", bold=True)
