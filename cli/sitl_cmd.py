"""`hexsitl sitl`: fly an ONNX policy on the simulated body as a MAVLink vehicle for ground stations."""

from __future__ import annotations

import signal
from pathlib import Path

import click

from hexsitl.atomic import check_file_target
from hexsitl.cli.options import Finite, force_option
from hexsitl.errors import ConfigError


def _speed(value: str | None) -> float | None:
    if value is None:
        return None
    if value.strip().lower() == "max":
        return 0.0
    try:
        speed = float(value)
    except ValueError:
        raise ConfigError(f"--speed must be a positive factor or 'max', got {value!r}") from None
    if not 0 < speed <= 1000:
        raise ConfigError(f"--speed must be in (0, 1000] or 'max', got {value!r}")
    return speed


@click.command()
@click.option("--model", default=None,
              help="Airframe name or TOML file (optional when the policy's metadata carries it).")
@click.option("--policy", required=True, type=click.Path(dir_okay=False, path_type=Path), help="ONNX policy file.")
@click.option("--track", default=None,
              help="Track name or file: the mission until one is uploaded (default: the policy's track).")
@click.option("--gcs", default="udpout:127.0.0.1:14550", show_default=True,
              help="Ground-station link (udpout:/udpin:HOST:PORT, 'none' to disable).")
@click.option("--api", default="udpout:127.0.0.1:14540", show_default=True,
              help="Offboard-API link, e.g. MAVSDK ('none' to disable).")
@click.option("--home", default="52.334,4.865,0", show_default=True, help="Home LAT,LON,ALT (deg, deg, m AMSL).")
@click.option("--speed", default=None,
              help="Real-time factor, or 'max' (as fast as possible, for tests). "
                   "Default: 1 (or the persisted HX_SIM_SPEED).")
@click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="MAVLink 2 signing key file: unsigned commands and writes are then ignored.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="New flight log (JSON lines, written live); parameters persist next to it.")
@force_option("the --log file")
@click.option("--log-dir", default="log", show_default=True,
              help="ULog folder: one PX4-style flight log per arming, DIR/YYYY-MM-DD/HH_MM_SS.ulg (UTC), served "
                   "to ground stations' log download. '' disables it, as --no-ulog does.")
@click.option("--no-ulog", is_flag=True, default=False, help="Write no ULog flight logs.")
@click.option("--ulog-rate", type=Finite(min=1, max=1000), default=50.0, show_default=True,
              help="ULog samples per second of simulated time (the control rate caps it).")
@click.option("--duration", type=Finite(min=0), default=None, help="Stop after this many simulated seconds.")
@click.option("--pilot", type=click.Choice(["auto", "policy", "model", "optimal"]), default=None,
              help="Who flies missions (sets HX_PILOT): auto = the policy where it was trained, the model-based "
                   "controller elsewhere; optimal = track the body's time-optimal flight through its own track "
                   "(solved at start). Default: auto (or the persisted HX_PILOT).")
@click.option("--view", "view_port", type=click.IntRange(0, 65535), is_flag=False, flag_value=8080, default=None,
              help="Serve a live 3-D view of the flight on 127.0.0.1:PORT (default 8080; 0: a free port); "
                   "needs the view extra.")
def sitl(model, policy, track, gcs, api, home, speed, signing_key, log_path, force, log_dir, no_ulog, ulog_rate,
         duration, pilot, view_port):
    """Run the SITL vehicle until interrupted (Ctrl-C)."""
    from hexsitl.sitl.builder import build_server
    from hexsitl.sitl.geo import Home
    from hexsitl.sitl.status import StatusLine, summary_text

    if log_path is not None:  # written live (tail -f), so refused before anything starts
        log_path = check_file_target(log_path, force=force)
    links = {k: (None if v is None or v.lower() == "none" else v) for k, v in (("gcs", gcs), ("api", api))}
    server = build_server(policy, model=model, track=track, gcs=links["gcs"], api=links["api"],
                          home=Home.parse(home), speed=_speed(speed), signing_key=signing_key,
                          log=log_path, status=StatusLine(), pilot_mode=pilot,
                          log_dir=None if no_ulog or not log_dir else Path(log_dir), ulog_rate=ulog_rate)
    previous = signal.signal(signal.SIGTERM, lambda *_: server.stop())
    v = server.vehicle
    click.echo(f"hexsitl sitl: {v.sim.airframes[0].name} ({v.n} rotors, {v.physics.value} physics, "
               f"{1 / v.dt:g} Hz), links {', '.join(str(link.endpoint) for link in server.links)}", err=True)
    check = v.preflight
    if check is not None:
        gates = f"{check.gates} gate" + ("" if check.gates == 1 else "s")
        verdict = (f"passed ({gates} in {check.flown:g} s)" if check.ok else
                   f"FAILED, {check.reason} (auto: the model-based controller flies; policy: arming refused)")
        click.echo(f"policy preflight check: {verdict}", err=True)
    optimal = v.navigator.optimal_check
    if optimal is not None:
        start = v.navigator.optimal.start_position if v.navigator.optimal is not None else None
        where = "the track start" if start is None else f"the takeoff point {list(start)}"
        click.echo("optimal pilot preflight check: " + (
            f"passed ({optimal.gates} of the trajectory's {optimal.trajectory} gates in {optimal.flown:g} s from "
            f"{where}; optimal fitness {optimal.optimum})" if optimal.ok else
            f"FAILED, {optimal.reason} (arming refused)"), err=True)
    if server.recorder is not None:
        click.echo(f"flight logs (ULog, one per arming): {server.recorder.log_dir}/", err=True)
    view = None
    if view_port is not None:
        try:
            view = _live_view(v, view_port)
        except BaseException:
            server.close()
            raise
        click.echo(f"live 3-D view: {view.url}", err=True)
    try:
        server.run(duration)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.close()
        if view is not None:
            view.stop()
        click.echo("\n" + summary_text(server), err=True)


def _live_view(vehicle, port: int):
    """Start a live view of `vehicle` on 127.0.0.1:port and hook it to the vehicle's steps (viser loads only here)."""
    from hexsitl.sitl.observer import fan_out
    from hexsitl.view.live import LiveView  # lazy: viser, the view extra, is heavy and optional
    from hexsitl.view.sitl_feed import LiveFeed

    mission = vehicle.mission
    box = None if mission is None else (mission.track.bounds_min, mission.track.bounds_max)
    view = LiveView(vehicle.sim.airframes[0], port=port, box=box)
    view.start()
    vehicle.observer = fan_out(vehicle.observer, LiveFeed(vehicle, view))
    return view
