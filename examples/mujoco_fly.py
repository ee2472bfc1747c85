"""Fly an exported hexsitl policy in MuJoCo: body.xml (hexsitl export mjcf) + policy.onnx (onnxruntime).

    hexsitl export mjcf policy.onnx --out body.xml --track circle
    python examples/mujoco_fly.py body.xml policy.onnx [--seconds 12] [--json]
    MUJOCO_GL=egl python examples/mujoco_fly.py body.xml --screenshot body.png [--camera closeup]

Each control step (the policy's rate, 100 Hz) reads the MuJoCo state back into hexsitl's frames
(hexsitl.exporters.mjcf.get_state: NWU/FLU -> NED/FRD), builds the 16 racing observations with
hexsitl's observation builder (hexsitl.observation.observe), runs the policy and writes its
motor commands U in [0, 1] into data.ctrl, then steps MuJoCo. The flight starts at the model's
`start` keyframe (the track start, as `hexsitl evaluate` starts). Gates count by hexsitl's rule
(hexsitl.sitl.gates.GateTracker); leaving the track's bounds, or passing the last gate of a track
that does not loop, ends the flight, as in `hexsitl evaluate`.
"""

from __future__ import annotations

import argparse
import json
import sys

import mujoco
import numpy as np
import onnxruntime as ort

from hexsitl.exporters.mjcf import get_state, read_body
from hexsitl.observation import observe
from hexsitl.sitl.gates import GateTracker
from hexsitl.tracks import Track, list_tracks, load_track


def policy_track(meta) -> Track:
    """The track an exported policy was trained on (its `hexsitl.track` metadata)."""
    if "hexsitl.track" not in meta:
        raise SystemExit("the policy carries no hexsitl.track metadata (not exported by hexsitl?)")
    text = meta["hexsitl.track"]
    return load_track(text) if text in list_tracks() else Track.from_dict(json.loads(text))


def fly(body_xml: str, policy_onnx: str, seconds: float = 12.0) -> dict:
    """Fly `seconds`; returns gates passed, lap time (s, None without a lap), crash, steps and positions."""
    model = mujoco.MjModel.from_xml_path(body_xml)
    data = mujoco.MjData(model)
    body = read_body(model)  # the Airframe and PhysicsConfig the file was exported from
    airframe, physics = body
    session = ort.InferenceSession(policy_onnx, providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    track = policy_track(meta)
    substeps = round(1.0 / float(meta.get("hexsitl.control_rate_hz", 100)) / model.opt.timestep)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "start")
    if key < 0:
        raise SystemExit(f"{body_xml} has no 'start' keyframe: export it with --track {track.name}")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)

    gates = GateTracker(track)
    gates.update(get_state(model, data, body)[0:3])
    lo, hi = np.asarray(track.bounds_min), np.asarray(track.bounds_max)
    dt = substeps * model.opt.timestep
    steps, crash, lap_end, positions = round(seconds / dt), "timeout", None, []
    for step in range(1, steps + 1):
        state = get_state(model, data, body)
        obs = observe(state[None], physics.physics, track.gate_positions, track.gate_yaws,
                      np.array([gates.target]), track.loop).astype(np.float32)
        u = session.run(["motor_commands"], {"obs": obs})[0][0]
        data.ctrl[0:airframe.n_rotors] = np.clip(u, 0.0, 1.0)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        position = get_state(model, data, body)[0:3]
        positions.append(position)
        if gates.update(position) is not None and gates.passed % track.n_gates == 0:
            lap_end = step  # a lap ends when the gate count is a multiple of the gate count
        if np.any(position < lo) or np.any(position > hi) or not np.all(np.isfinite(position)):
            crash = "out_of_bounds"
            break
        if gates.done:  # the last gate of a track that does not loop
            crash = "finished"
            break
    laps = gates.passed // track.n_gates
    lap_time = lap_end * dt / laps if laps else None
    return {"gates": gates.passed, "lap_time": lap_time, "crash": crash, "steps": step,
            "positions": np.array(positions)}


def screenshot(body_xml: str, out: str, camera: str = "closeup", size=(960, 720)) -> None:
    """Render the model at its `start` (else first) keyframe offscreen into a PNG (run with
    MUJOCO_GL=egl, or osmesa, where no display is available)."""
    import matplotlib.pyplot as plt

    model = mujoco.MjModel.from_xml_path(body_xml)
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, max(0, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "start")))
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height=size[1], width=size[0]) as renderer:
        renderer.update_scene(data, camera=camera)
        plt.imsave(out, renderer.render())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("body_xml")
    parser.add_argument("policy_onnx", nargs="?", help="the policy to fly (omit to only take a screenshot)")
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    parser.add_argument("--screenshot", metavar="PNG", help="also render the body offscreen into PNG")
    parser.add_argument("--camera", default="closeup", help="camera of the screenshot (closeup, chase, overview)")
    args = parser.parse_args(argv)
    if args.screenshot:
        screenshot(args.body_xml, args.screenshot, args.camera)
    if args.policy_onnx is None:
        return 0
    result = fly(args.body_xml, args.policy_onnx, args.seconds)
    summary = {k: v for k, v in result.items() if k != "positions"}
    if args.json:
        print(json.dumps(summary))
    else:
        lap = "no full lap" if summary["lap_time"] is None else f"lap time {summary['lap_time']:.2f} s"
        print(f"MuJoCo flight of {args.seconds:g} s: {summary['gates']} gates, {lap}, "
              f"ended by {summary['crash']} after {summary['steps']} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
