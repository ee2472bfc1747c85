"""Assembles a SITL `Server` from the command line's choices (policy, body, track, links, home, ...)."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

from hexsitl import __version__
from hexsitl.errors import SitlError
from hexsitl.models.airframe import Airframe
from hexsitl.models.control import PositionController
from hexsitl.policy.contract import PolicyMetadata
from hexsitl.simulator import Simulator
from hexsitl.sitl.flightlog import FlightLog
from hexsitl.sitl.geo import Home
from hexsitl.sitl.leg_plan import PilotMode
from hexsitl.sitl.link import Endpoint, Link, load_signing_key
from hexsitl.sitl.log_protocol import LogProtocol
from hexsitl.sitl.mission import MIN_GATE_ALTITUDE, Mission
from hexsitl.sitl.mission_protocol import MissionProtocol
from hexsitl.sitl.observer import FlightObserver, fan_out
from hexsitl.sitl.params import ParamProtocol, ParamStore
from hexsitl.sitl.policy_pilot import OnnxPilot
from hexsitl.sitl.recorder import UlogRecorder
from hexsitl.sitl.server import Server, ServerConfig
from hexsitl.sitl.telemetry import Telemetry
from hexsitl.sitl.vehicle import Vehicle
from hexsitl.tracks import load_track

DEFAULT_GCS = "udpout:127.0.0.1:14550"
DEFAULT_API = "udpout:127.0.0.1:14540"
#: the ULog folder of `hexsitl sitl`: PX4 SITL's own, `log/` in the directory it runs in
DEFAULT_LOG_DIR = "log"


def params_path_for(log) -> Path | None:
    """The persisted parameter file next to a flight log: FLIGHT.params.toml for FLIGHT.jsonl."""
    return None if log is None else Path(log).with_suffix(".params.toml")


def check_log_dir(log_dir) -> Path:
    """The ULog folder, refused early (SitlError) when it is a file or cannot be created/written."""
    path = Path(log_dir)
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise SitlError(f"--log-dir {log_dir}: {probe} is not a folder")
    if not os.access(probe if probe.exists() else Path.cwd(), os.W_OK):
        raise SitlError(f"--log-dir {log_dir}: {probe} is not writable")
    return path


def resolve_airframe(model, info: PolicyMetadata, path) -> Airframe:
    """The body to fly: MODEL (name or file) and/or the metadata `info` of the policy file at
    `path`; they must agree."""
    path = Path(path)
    meta = info.airframe
    if model is None:
        if meta is None:
            raise SitlError(f"{path}: the policy's metadata carries no airframe; pass --model")
        return meta
    body = Airframe.load(model, allow_collisions=True)
    if meta is not None and not body.same_body(meta):
        raise SitlError(f"--model {model} is not the body the policy {path.name} was trained for "
                        f"('{meta.name}' in its metadata)")
    if body.n_rotors != info.n_rotors:
        raise SitlError(f"--model {model} has {body.n_rotors} rotors, the policy commands {info.n_rotors}")
    return body


def resolve_mission(track, info: PolicyMetadata, home: Home):
    """The mission before any upload: --track, else the policy's training track, else none."""
    t = load_track(track) if track is not None else info.track
    if t is None:
        return None
    low = float(t.gate_positions[:, 2].max())
    if -low < MIN_GATE_ALTITUDE:
        raise SitlError(f"track {t.name!r}: every gate must be at least {MIN_GATE_ALTITUDE} m above home "
                        f"(z <= -{MIN_GATE_ALTITUDE} NED); lift it, e.g. Track.lift(1.5)")
    return Mission.from_track(t, home)


def build_server(policy, model=None, track=None, gcs: str | None = DEFAULT_GCS, api: str | None = DEFAULT_API,
                 home: Home | None = None, speed: float | None = None, signing_key=None, log=None,
                 status=None, config: ServerConfig | None = None, pilot_mode: str | None = None,
                 log_dir=None, ulog_rate: float = 50.0, observers: Sequence[FlightObserver] = ()) -> Server:
    """Load everything, check it early, and return a ready Server (sockets open, not running).

    Args:
        policy: ONNX policy file. model: airframe name or file (optional with metadata).
        track: track name or file for the mission before any upload.
        gcs, api: link endpoints (udpout:HOST:PORT / udpin:HOST:PORT) or None.
        home: Home (default 52.334 N, 4.865 E, 0 m). speed: real-time factor, 0 = max, None = the
            persisted HX_SIM_SPEED. signing_key: key file. log: flight log file (JSON lines); the
            parameters persist next to it. pilot_mode: "auto", "policy" or "model" (HX_PILOT), None =
            the persisted value. log_dir: the ULog folder (one PX4-style .ulg per armed flight,
            served by the log protocol); None: no ULog. ulog_rate: ULog samples per simulated second.
        observers: more FlightObservers of the vehicle's steps (after the recorder), e.g. a live view.
    """
    home = home if home is not None else Home()
    log_dir = None if log_dir is None else check_log_dir(log_dir)
    pilot = OnnxPilot(policy)
    airframe = resolve_airframe(model, pilot.contract, pilot.path)
    mission = resolve_mission(track, pilot.contract, home)
    endpoints = [Endpoint.parse(e) for e in (gcs, api) if e]
    if not endpoints:
        raise SitlError("at least one link (--gcs or --api) is needed")
    key = load_signing_key(signing_key) if signing_key is not None else None
    overrides = {} if speed is None else {"HX_SIM_SPEED": float(speed)}
    if pilot_mode is not None:
        overrides["HX_PILOT"] = int(PilotMode[pilot_mode.upper()])
    params = ParamStore(params_path_for(log), overrides=overrides)
    physics = pilot.contract.physics
    controller = PositionController(airframe, physics)
    vehicle = Vehicle(Simulator(airframe, physics), controller, params, pilot=pilot, mission=mission)
    if vehicle.pilot_mode is not PilotMode.MODEL:
        vehicle.preflight_check()  # now, so that arming answers at once (the verdict is cached)
    uid = int.from_bytes(hashlib.sha256(airframe.genome.tobytes()).digest()[:8], "little")
    version = tuple(int(x) for x in (__version__.split(".") + ["0", "0"])[:3] if x.isdigit())
    telemetry = Telemetry(vehicle, home, uid=uid, version=(version + (0, 0, 0))[:3])
    settings = lambda: (params["HX_MIS_LOOP"] == 1, params["HX_WORLD_RAD"])  # noqa: E731
    missions = MissionProtocol(home, lambda: vehicle.mission, settings)
    links = []
    try:
        for i, ep in enumerate(endpoints):
            links.append(Link(ep, link_id=i, signing_key=key))
    except Exception:
        for link in links:
            link.close()
        raise
    flight_log = FlightLog(log) if log is not None else None
    recorder = log_protocol = None
    if log_dir is not None:
        rec = UlogRecorder(vehicle, log_dir, home, rate_hz=ulog_rate, ver_sw=f"hexsitl {__version__}",
                           airframe=airframe)
        recorder = rec
        log_protocol = LogProtocol(log_dir, active=lambda: rec.path)
    vehicle.observer = fan_out(recorder, *observers)
    return Server(vehicle, links, telemetry, params, ParamProtocol(params), missions, home,
                  config=config, flight_log=flight_log, status=status, recorder=recorder, log_protocol=log_protocol)
