"""`hexsitl demo`: the main job end to end on the embedded defaults (about 15 minutes on 2 cores).

The pipeline is hexsitl.demo's; this command parses, builds the DemoConfig, runs it and prints
each step as it finishes.
"""

from __future__ import annotations

from pathlib import Path

import click

from hexsitl.cli.options import force_option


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


def _rounded(values, digits: int) -> list:
    import numpy as np

    return np.round(np.asarray(values, dtype=float), digits).tolist()


class _Printer:
    """Prints the demo's steps as the CLI always has: a hexsitl.demo.DemoObserver (by its three hooks)."""

    def __init__(self, config, shown: Path):
        from hexsitl.demo import Step  # lazy, as run_demo below: hexsitl.demo imports CasADi and the trainer

        self.Step, self.config, self.shown = Step, config, shown
        self.display = None
        self.evaluation_gates = None

    def step_started(self, step, plan) -> None:
        Step, c = self.Step, self.config
        if step is Step.HEXACOPTER:
            _section("1. the standard hexacopter")
        elif step is Step.MODEL_FLIGHT:
            _section("2. model-based flight (hover allocation + LQR on the CasADi linearisation, realistic physics)")
        elif step is Step.EVOLUTION:
            _section(f"3. evolution on {c.track}: every body learns its controller with PPO")
            click.echo(f"mu={plan.mu} lambda={plan.lambda_} generations={plan.generations}, starting around the "
                       f"hexacopter, {plan.steps / 1e6:g} M PPO steps per new body, {plan.inherit_steps / 1e6:g} M "
                       f"for offspring that inherit their parent's controller; {plan.physics} physics; "
                       f"at most {plan.total_trainings} trainings")
            from hexsitl.cli.evolve_cmd import EvolutionDisplay  # a sibling command module, loaded when used

            self.display = EvolutionDisplay(True)
        elif step is Step.BEST_BODY:
            _section("4. the best body, with a final controller training (as the paper's final evaluations)")
        elif step is Step.FINAL_TRAINING:
            click.echo(f"training its controller on for {plan.steps / 1e6:g} M steps from the run's policy "
                       f"({plan.threads} thread{'s' if plan.threads != 1 else ''}, keeping the best evaluated "
                       f"policy)")
        elif step is Step.EXPORTS:
            _section("5. exports")
        elif step is Step.SITL_FLIGHT and c.sitl:
            _section("6. the result as a MAVLink vehicle (pymavlink ground station, fast mode)")
        elif step is Step.OPTIMAL_SITL and c.sitl and c.optimal:
            _section("7. the optimal pilot as the same MAVLink vehicle (hexsitl sitl --pilot optimal: it tracks the "
                     "body's time-optimal flight, no training)")

    def evolution_progress(self, progress) -> None:
        if self.display is not None:
            self.display(progress)

    def stop_display(self) -> None:
        if self.display is not None:
            self.display.stop()
            self.display = None

    def step_done(self, step, r) -> None:
        Step, shown = self.Step, self.shown
        if step is Step.HEXACOPTER:
            click.echo(f"mass {r.mass:.4f} kg, inertia diag {_rounded(r.inertia_diag, 5)} kg m^2")
            click.echo(f"hover feasible {r.hover_feasible}: U* = {_rounded(r.hover_u, 4)}, "
                       f"thrust-to-weight {r.thrust_to_weight:.2f}")
        elif step is Step.MODEL_FLIGHT:
            click.echo(f"1 m north, then 1 m east and 1 m up: final error {r.final_error * 100:.2f} cm, "
                       f"within 5 cm {r.settle_time} s after the last step")
        elif step is Step.EVOLUTION:
            self.stop_display()
            for g in r.generations:
                click.echo(f"generation {g.generation}: best {_gates(g.best_fitness)}, "
                           f"population mean {g.mean_fitness:.1f} gates, diversity {g.diversity:.2f}")
            click.echo(f"best body: individual {r.best_individual}, {_gates(r.best_fitness)} in its "
                       f"evaluation flight (the hexacopter at a cold budget: {_gates(r.baseline_fitness)})")
            if r.fresh_seeds:
                click.echo(f"both retrained from scratch with {len(r.fresh_seeds)} fresh seed(s): best body "
                           f"{_gate_list(r.fresh_best)}, standard hexacopter {_gate_list(r.fresh_baseline)}")
            click.secho("What this shows: the whole pipeline on one track in minutes. What it does not: one short "
                        "run with one retraining per body is no significance test, so it cannot say whether the "
                        "evolved body is better than the hexacopter; docs/lab/results.md has runs that test that.",
                        fg="yellow")
        elif step is Step.BEST_BODY:
            click.echo(f"mass {r.mass:.3f} kg, hover attitude (deg) {_rounded(r.hover_euler_deg, 1)}, "
                       f"thrust-to-weight {r.thrust_to_weight:.2f}; drawing -> {shown / r.drawing}")
        elif step is Step.FINAL_TRAINING:
            self.evaluation_gates = r.gates
            crash = "crashed (" + r.crash.replace("_", " ") + ")" if r.crashed else "no crash"
            click.echo(f"evaluation flight (12 s from the start): {_gates(r.gates)}, {_lap(r.lap_time)}, "
                       f"{crash}; trajectory -> {shown / r.flight_drawing}")
        elif step is Step.OPTIMUM and r is not None:
            if r.converged:
                laps = ", ".join(f"{t:.2f}" for t in r.lap_times)
                share = "" if r.ratio is None else f" ({100 * r.ratio:.0f} % of it)"
                click.echo(f"its time-optimal flight ({r.physics} physics, solved in {r.solve_seconds:.1f} s): optimal "
                           f"fitness {_gates(r.fitness)} in 12 s (laps {laps} s, the last one the periodic steady "
                           f"lap); the learned policy flies {_gates(r.policy_gates)}{share}")
            else:
                click.secho(f"no time-optimal flight: the solve did not converge ({r.status})", fg="yellow")
        elif step is Step.REPLAY:
            if r.path is not None:
                beside = " and its time-optimal trajectory" if r.optimal else ""
                click.echo(f"3-D replay of the race{beside} -> {shown / r.path} ({r.frames} frames over "
                           f"{r.duration:.2f} s of flight; opens in a browser, no network needed)")
            else:
                click.secho(f"no 3-D replay of the race: {r.skipped}", fg="yellow")
        elif step is Step.EXPORTS:
            click.echo(f"ONNX controller -> {shown / r.onnx} (flies {_gates(r.onnx_gates)} with onnxruntime)")
            if r.px4 is not None:
                click.echo(f"PX4 parameters -> {shown / r.px4}")
            click.echo(f"FMU -> {shown / r.fmu}")
        elif step is Step.SITL_FLIGHT and r is not None:
            hb = r.heartbeat
            from hexsitl.demo import FITNESS_SECONDS, policy_race  # loaded with Step in __init__

            c = self.config
            race = policy_race(r, c)
            assert race is not None
            mission = c.sitl_mission_s + c.sitl_approach_s
            click.echo(f"heartbeat {dict(type=hb.type, autopilot=hb.autopilot, sysid=hb.sysid, compid=hb.compid)}; "
                       f"takeoff to {r.takeoff_altitude:.2f} m; the model-based controller brings it to rest at the "
                       f"track's start, then the policy races; the mission runs {mission:g} s of simulated time, "
                       f"the approach included")
            if race.start is None:
                takeover = "no take-over heard"
            elif race.delay is None:
                takeover = f"the policy took over at {race.start:.2f} s"
            else:
                takeover = f"the policy took over {race.delay:.2f} s after the Mission command"
            click.echo(f"{takeover}; MISSION_ITEM_REACHED: {_gates(race.gates)} in {c.sitl_mission_s:g} s from its "
                       f"take-over (the {FITNESS_SECONDS:g} s evaluation flight: {self.evaluation_gates}), "
                       f"{_gates(race.mission_gates)} from the Mission command; landed {r.landed}, "
                       f"disarmed {r.disarmed}")
            if race.cut_short:
                click.secho(f"the policy took over too late for a {c.sitl_mission_s:g} s race in the mission: "
                            f"raise sitl_approach_s ({c.sitl_approach_s:g} s)", fg="yellow")
        elif step is Step.OPTIMAL_SITL and r is not None:
            if r.skipped is not None:
                click.secho(f"no optimal pilot flight: {r.skipped}", fg="yellow")
                return
            f = r.flight
            start = "no race start heard" if r.race_start is None else f"races from {r.race_start:.2f} s"
            approach = ("" if r.race_start is None or r.mission_start is None
                        else f", {r.race_start - r.mission_start:.2f} s after the Mission command")
            click.echo(f"the optimal pilot {start}{approach} (its STATUSTEXT; from the trajectory's start, where the "
                       f"takeoff left it or the model-based controller brought it); landed {f.landed}, "
                       f"disarmed {f.disarmed}")
            click.echo(f"gates by MISSION_ITEM_REACHED: optimal pilot {_gates(r.gates)} in {r.seconds:g} s from its "
                       f"race start, {_gates(r.mission_gates)} from the Mission command; learned policy "
                       f"{_gates(r.policy_gates)} in {r.seconds:g} s from its take-over; "
                       f"the optimum {_gates(r.optimum)} in {r.seconds:g} s")


@click.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="demo-out", show_default=True)
@force_option("the --out folder (a previous demo's output)")
@click.option("--track", default="circle", show_default=True)
@click.option("--steps", type=click.IntRange(1), default=None, help="PPO steps per new body (default 6 M).")
@click.option("--generations", type=click.IntRange(0), default=None, help="Generations (default 2).")
@click.option("--workers", type=int, default=0, show_default=True, help="Concurrent trainings (0 = cores).")
@click.option("--sitl/--no-sitl", default=True, show_default=True, help="Fly the result as a MAVLink vehicle.")
@click.option("--optimal/--no-optimal", default=True, show_default=True,
              help="Solve the best body's time-optimal flight (drawn in the replay), race it with the optimal pilot.")
def demo(out_dir, force, track, steps, generations, workers, sitl, optimal):
    """Hover and fly the standard hexacopter, evolve bodies on TRACK (a small run around the
    hexacopter), compare the best with the baseline, train its controller on, export it (ONNX,
    FMU, PX4) and race it as a MAVLink vehicle from a ground station."""
    from hexsitl.demo import DemoConfig, run_demo  # lazy: `hexsitl --help` imports every command module

    given = dict(track=track, steps=steps, generations=generations, workers=workers, sitl=sitl, optimal=optimal)
    config = DemoConfig(**{k: v for k, v in given.items() if v is not None})
    printer = _Printer(config, Path(out_dir))
    try:
        run_demo(config, out_dir, force=force, observer=printer)
    finally:
        printer.stop_display()
    click.secho(f"\ndemo finished: everything is in {out_dir}", bold=True)
