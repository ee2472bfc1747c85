"""Export a body to MuJoCo as an MJCF (XML) model: one free body, one thrust actuator per rotor.

The model (frames and states: `hexsitl.exporters.mjcf_frames`; NWU world, FLU body):

- body `drone`, a free joint, frame origin at the CG; `<inertial>` holds hexsitl's mass and
  full inertia tensor about the CG (the physics' inertia: with the 0.01 kg m^2 clamp under
  paper physics by default, as `PhysicsConfig` does). Core box, arms and motors are collision
  geoms at their real places (they carry no mass: `inertiafromgeom="false"`); propeller discs
  (red clockwise, blue counter-clockwise) are visual only. Site `core` marks the core centre
  (hexsitl's geometry origin), site `rotor<i>` each motor, its z axis the thrust axis.
- actuator `rotor<i>` (`general`, site transmission on `rotor<i>`), ctrl in [0, 1] = hexsitl's
  command U_i. Its scalar force is the rotor's thrust in N, gain k_f omega_max^2; the gear
  (0, 0, 1, 0, 0, s_i k_m / k_f) turns it into thrust along the axis plus the reaction torque of
  the spin direction (s_i = +1 clockwise). Paper physics: force = k_f omega_max^2 U (thrust linear
  in U, no lag): exactly hexsitl. Realistic physics: `dyntype="filter"`, act_dot = (U - act) / tau,
  force = k_f omega_max^2 act, act the normalised thrust (omega / omega_max)^2; in steady state
  this is hexsitl's thrust for the same U exactly, in transients it lags the thrust where hexsitl
  lags the rotor speed (equal to first order about every steady state, see `LIMITATIONS`).
- realistic physics: actuators `drag_x`, `drag_y` (after the rotors, no control: gain 0, bias
  -c velocity) on site `cg` give the rotor drag along the body x and y axes with the rotor-speed
  sum frozen at its hover value (MJCF cannot multiply a velocity by other actuators' states).
- optional: a track's gates as static visual geoms, a floor, and keyframes `hover` (1 m above the
  origin, hover attitude and commands) and `start` (the track's start exactly as `hexsitl evaluate`
  starts: position, yaw, hover attitude and rotor speeds).

Timestep dt / substeps of the physics (0.01 s by default); one hexsitl control step is
`substeps` calls of mj_step. Integrator: RK4 (realistic: the same as hexsitl; paper: hexsitl
integrates with explicit Euler, see docs/exporters.md for the measured difference).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexsitl import __version__
from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.env.starts import start_states
from hexsitl.errors import ConfigError, ExportError, FileFormatError, require
from hexsitl.exporters import mjcf_frames as frames
from hexsitl.learning import artifacts as art
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig, body_inertia, initial_state, state_size
from hexsitl.models.hover import hover
from hexsitl.models.massmodel import CORE_SIZE
from hexsitl.policy.onnx import read_metadata
from hexsitl.tomlio import read_toml
from hexsitl.tracks import Track

#: what the MJCF cannot express of realistic physics (also written into the file's header)
LIMITATIONS = (
    "motor lag: MuJoCo filters the normalised thrust, act_dot = (U - act) / tau; hexsitl filters "
    "the rotor speed, omega_dot = (omega_max sqrt(U) - omega) / tau, thrust ~ omega^2. Same steady "
    "state and same linearisation about it; from rest MuJoCo's thrust rises at once, hexsitl's with "
    "zero slope",
    "rotor drag: hexsitl's drag is proportional to the body velocity times the sum of the rotor "
    "speeds; here the sum is frozen at its hover value (linear body x/y drag)",
    "wind: not modelled (hexsitl's FMU has wind inputs; MuJoCo's wind acts on fluid forces only)",
)
#: drawing sizes (m): arm radius, motor radius and half height, propeller disc half thickness
ARM_RADIUS, MOTOR_RADIUS, MOTOR_HALF, PROP_HALF = 0.005, 0.014, 0.012, 0.002
#: gate drawing: bar thickness (m)
GATE_BAR = 0.05
#: names of the <custom> entries: the body (JSON name, propeller, genome), the physics (JSON
#: PhysicsConfig.to_dict()) and the hover command (n numbers, zeros when infeasible)
TEXT_AIRFRAME, TEXT_PHYSICS, NUMERIC_HOVER = "hexsitl_airframe", "hexsitl_physics", "hexsitl_hover_u"
#: height (m) above hexsitl's origin (home, the floor) of the `hover` keyframe
HOVER_HEIGHT = 1.0


@dataclass(frozen=True)
class MjcfConfig:
    """What MJCF model to write.

    Attributes:
        physics: hexsitl's physics the model reproduces (paper or realistic, dt, substeps,
            inertia clamp, motor tau, drag). MuJoCo's timestep is dt / substeps.
        track: a Track, or a bundled name / TOML path, whose gates are added as static visual
            geoms (plus a `start` keyframe); None for the body alone.
        floor: add a ground plane at z = 0 (hexsitl's home level); None = with a track only.
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    track: Track | str | None = None  # a Track after construction
    floor: bool | None = None

    def __post_init__(self):
        if isinstance(self.physics, (str, Physics)):
            object.__setattr__(self, "physics", PhysicsConfig(physics=Physics.parse(self.physics)))
        if not isinstance(self.physics, PhysicsConfig):
            raise ConfigError(f"physics must be a PhysicsConfig or 'paper'/'realistic', got "
                              f"{type(self.physics).__name__}")
        if self.track is not None:
            if not isinstance(self.track, Track):
                object.__setattr__(self, "track", Track.load(str(self.track)))

    @property
    def timestep(self) -> float:
        """MuJoCo's timestep (s): dt / substeps."""
        return self.physics.dt / self.physics.substeps

    @property
    def with_floor(self) -> bool:
        return self.track is not None if self.floor is None else bool(self.floor)


@dataclass(frozen=True)
class MjcfExport:
    """What `export_mjcf` wrote.

    Attributes:
        path: the .xml file. xml: its text.
        feasible: whether the body passed the free-attitude hover test.
        hover_u: (n,) hover command (zeros when infeasible).
        drag: (c_x, c_y) N/(m/s) of the drag actuators (realistic), else None.
        warnings: messages for the user (an infeasible body is exported with a warning).
    """

    path: Path
    xml: str
    feasible: bool
    hover_u: np.ndarray = field(repr=False)
    drag: tuple | None
    warnings: tuple = ()


# ---- numbers of the model -------------------------------------------------------------------
def rotor_table(airframe: Airframe) -> dict:
    """Per-rotor MuJoCo geometry (body frame FLU, origin at the CG).

    Returns:
        dict with position (n, 3) m, axis (n, 3) unit thrust axes, quat (n, 4) site orientations
        (z axis = thrust axis), thrust (scalar, N at U = 1: k_f omega_max^2) and torque_ratio (n,)
        m: s_i k_m / k_f, the reaction torque per N of thrust along the axis.
    """
    prop = airframe.propeller
    position = frames.vector(np.asarray(airframe.motor_positions) - np.asarray(airframe.cg))
    axis = frames.vector(airframe.motor_axes)
    return {"position": position, "axis": axis,
            "quat": np.array([frames.z_to_axis_quat(a) for a in axis]),
            "thrust": prop.k_f * prop.omega_max**2,
            "torque_ratio": np.asarray(airframe.spin, dtype=float) * prop.k_m / prop.k_f}


def reference_rotor_speed_sum(airframe: Airframe, hover_result) -> float:
    """sum(omega) (rad/s) the drag is frozen at: the hover command's, omega_i = omega_max sqrt(u_i).

    A body that cannot hover uses the equal command that would carry its weight along the
    summed thrust axes (clipped to [0, 1]).
    """
    wmax = airframe.propeller.omega_max
    if hover_result.feasible:
        return float(wmax * np.sqrt(np.clip(hover_result.u, 0.0, 1.0)).sum())
    lift = np.linalg.norm(np.asarray(airframe.allocation)[0:3].sum(axis=1))
    u = min(1.0, airframe.mass * GRAVITY / lift) if lift > 0 else 1.0
    return float(airframe.n_rotors * wmax * math.sqrt(u))


def drag_coefficients(airframe: Airframe, physics: PhysicsConfig, hover_result) -> tuple[float, float]:
    """(c_x, c_y) N/(m/s): force = -c v_body along body x and y; c = m k sum(omega_hover)."""
    total = reference_rotor_speed_sum(airframe, hover_result)
    c_x, c_y = (float(airframe.mass * k * total) for k in physics.drag)
    return c_x, c_y


def start_state(airframe: Airframe, physics: PhysicsConfig, track, hover_result) -> np.ndarray:
    """hexsitl's state (nx,) at the start of `hexsitl evaluate` on `track` (its env start rule)."""
    env = EnvConfig(physics=physics, start=StartConfig(enabled=False))
    if hover_result.feasible:
        quat = np.asarray(hover_result.attitude, float)
        omega = airframe.propeller.omega_max * np.sqrt(np.clip(hover_result.u, 0, 1))
    else:
        quat, omega = np.array([1.0, 0, 0, 0]), np.zeros(airframe.n_rotors)
    x, _ = start_states(env, track, np.zeros(1, np.int64), np.zeros(1, np.int64), 0,
                        quat[None], omega[None], state_size(physics.physics, airframe.n_rotors))
    return x[0]


def hover_state(airframe: Airframe, physics: PhysicsConfig, hover_result) -> np.ndarray:
    """hexsitl's state (nx,) hovering `HOVER_HEIGHT` above the origin: hover attitude (yaw 0),
    rotors at the hover speed, at rest."""
    x = initial_state(physics.physics, airframe.n_rotors)
    x[2] = -HOVER_HEIGHT
    if physics.physics is Physics.PAPER:
        x[6:9] = hover_result.euler
    else:
        x[6:10] = hover_result.attitude
        x[13:] = airframe.propeller.omega_max * np.sqrt(np.clip(hover_result.u, 0, 1))
    return x


# ---- XML ------------------------------------------------------------------------------------
def _num(x) -> str:
    """Shortest text that reads back as the same double."""
    x = float(x)
    return "0" if x == 0 else repr(x)


def _vec(v) -> str:
    return " ".join(_num(x) for x in np.ravel(v))


def _sub(parent, tag, **attrs):
    return ET.SubElement(parent, tag, {k.rstrip("_"): str(v) for k, v in attrs.items()})


def _header(airframe, config, hover_result, drag) -> str:
    phys = config.physics
    lines = [
        f"hexsitl {__version__} MJCF export of body '{airframe.name}': {airframe.n_rotors} rotors, "
        f"propeller {airframe.propeller.name}, mass {airframe.mass:.6f} kg, {phys.physics.value} physics.",
        f"Hover test (free attitude): {'feasible' if hover_result.feasible else 'NOT FEASIBLE'}, "
        f"torque-balanced thrust-to-weight {hover_result.thrust_to_weight:.3f}.",
        "Frames: world NWU (x north, y west, z up), body FLU (x forward, y left, z up): hexsitl's "
        "NED world and FRD body turned 180 deg about x; v_mj = (x, -y, -z), q_mj = (w, x, -y, -z).",
        "Body frame origin = the CG; site 'core' = the core centre (hexsitl's geometry origin).",
        f"Controls: ctrl[0..{airframe.n_rotors - 1}] in [0, 1] = hexsitl's rotor commands U "
        "(normalised thrust, (omega / omega_max)^2 in steady state).",
        "Actuator rotor<i>: scalar force = thrust (N) = k_f omega_max^2 * "
        + ("ctrl (paper: linear in U, no lag)" if phys.physics is Physics.PAPER else
           f"act, act_dot = (ctrl - act) / {_num(phys.motor_tau)} s (filter)")
        + "; gear (0 0 1 0 0 s k_m/k_f): along the site z axis (the thrust axis) with the "
          "reaction torque of the spin (s = +1 clockwise).",
        f"Timestep {_num(config.timestep)} s: one hexsitl control step of {_num(phys.dt)} s is "
        f"{int(phys.substeps)} mj_step call(s); integrator RK4.",
    ]
    if phys.physics is Physics.PAPER:
        lines.append("Paper physics is reproduced exactly up to the integrator (hexsitl: explicit "
                     "Euler on Euler angles; here RK4 on the quaternion)."
                     + (" Inertia includes the 0.01 kg m^2 clamp of the paper's code." if phys.clamp else ""))
    else:
        lines.append(f"Actuators drag_x, drag_y (no control): force = -c v along body x/y, "
                     f"c = {_num(drag[0])}, {_num(drag[1])} N/(m/s).")
        lines.append("Not expressible in MJCF (approximated or left out):")
        lines += [f"  - {text}." for text in LIMITATIONS]
    text = "\n  ".join(lines)
    return "<!--\n  " + text.replace("--", "- -") + "\n-->\n"


def _add_assets(root):
    asset = _sub(root, "asset")
    _sub(asset, "texture", name="sky", type="skybox", builtin="gradient", rgb1="0.55 0.7 0.9",
         rgb2="0.1 0.15 0.25", width="512", height="512")
    _sub(asset, "texture", name="grid", type="2d", builtin="checker", rgb1="0.32 0.36 0.4",
         rgb2="0.26 0.3 0.34", width="512", height="512", mark="edge", markrgb="0.6 0.6 0.6")
    _sub(asset, "material", name="grid", texture="grid", texrepeat="1 1", texuniform="true",
         reflectance="0.05")
    _sub(asset, "material", name="frame", rgba="0.15 0.15 0.17 1")
    _sub(asset, "material", name="core", rgba="0.25 0.25 0.3 1")
    _sub(asset, "material", name="motor", rgba="0.7 0.7 0.72 1")
    _sub(asset, "material", name="cw", rgba="0.85 0.2 0.15 0.55")
    _sub(asset, "material", name="ccw", rgba="0.15 0.35 0.85 0.55")
    _sub(asset, "material", name="gate", rgba="1 0.55 0.1 1")
    _sub(asset, "material", name="gate_first", rgba="0.2 0.8 0.3 1")


def _add_body(world, airframe, config, table, pos, quat):
    body = _sub(world, "body", name="drone", pos=_vec(pos), quat=_vec(quat))
    _sub(body, "freejoint", name="root")
    inertia = frames.tensor(body_inertia(airframe, config.physics))  # paper: the public inertia model
    _sub(body, "inertial", pos="0 0 0", mass=_num(airframe.mass),
         fullinertia=_vec([inertia[0, 0], inertia[1, 1], inertia[2, 2],
                           inertia[0, 1], inertia[0, 2], inertia[1, 2]]))
    core = frames.vector(-np.asarray(airframe.cg))
    _sub(body, "site", name="cg", pos="0 0 0", size="0.006", rgba="1 1 0 1", group="3")
    _sub(body, "site", name="core", pos=_vec(core), size="0.006", rgba="0 1 1 1", group="3")
    _sub(body, "geom", name="core", type="box", pos=_vec(core), size=_vec(np.asarray(CORE_SIZE) / 2),
         material="core")
    for i in range(airframe.n_rotors):
        tip, axis = table["position"][i], table["axis"][i]
        if np.linalg.norm(tip - core) > 1e-9:
            _sub(body, "geom", name=f"arm{i}", type="capsule", fromto=_vec(np.concatenate([core, tip])),
                 size=_num(ARM_RADIUS), material="frame")
        _sub(body, "geom", name=f"motor{i}", type="cylinder", pos=_vec(tip), quat=_vec(table["quat"][i]),
             size=_vec([MOTOR_RADIUS, MOTOR_HALF]), material="motor")
        _sub(body, "geom", name=f"prop{i}", type="cylinder", class_="visual",
             pos=_vec(tip + (MOTOR_HALF + PROP_HALF) * axis), quat=_vec(table["quat"][i]),
             size=_vec([airframe.propeller.diameter / 2, PROP_HALF]),
             material="cw" if airframe.spin[i] > 0 else "ccw")
        _sub(body, "site", name=f"rotor{i}", pos=_vec(tip), quat=_vec(table["quat"][i]),
             size="0.004", group="3")
    # world-aligned cameras following the CG: chase (behind and above, looking north and down), a
    # close-up for pictures
    _sub(body, "camera", name="chase", mode="trackcom", pos="-1.2 0 0.6", xyaxes="0 -1 0 0.447 0 0.894")
    _sub(body, "camera", name="closeup", mode="trackcom", pos="-0.7 -0.7 0.55",
         xyaxes="0.7071 -0.7071 0 0.354 0.354 0.866")


def _add_track(world, track):
    for k in range(track.n_gates):
        g = frames.vector(track.gate_positions[k])
        yaw = -float(track.gate_yaws[k])
        quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        half = float(track.gate_sizes[k]) / 2
        gate = _sub(world, "body", name=f"gate{k}", pos=_vec(g), quat=_vec(quat))
        mat = "gate_first" if k == 0 else "gate"
        side = half + GATE_BAR / 2
        for name, p, size in (("left", (0, side, 0), (GATE_BAR / 2, GATE_BAR / 2, half + GATE_BAR)),
                              ("right", (0, -side, 0), (GATE_BAR / 2, GATE_BAR / 2, half + GATE_BAR)),
                              ("top", (0, 0, side), (GATE_BAR / 2, half, GATE_BAR / 2)),
                              ("bottom", (0, 0, -side), (GATE_BAR / 2, half, GATE_BAR / 2))):
            _sub(gate, "geom", name=f"gate{k}_{name}", type="box", class_="visual", pos=_vec(p),
                 size=_vec(size), material=mat)
        _sub(gate, "site", name=f"gate{k}", pos="0 0 0", size="0.03", rgba="1 1 1 0.6", group="3")
    start = frames.vector(track.start_position)
    _sub(world, "site", name="start", pos=_vec(start), size="0.05", rgba="0.2 0.8 0.3 0.6", group="3")


def _extent(track) -> float:
    if track is None:
        return 5.0
    return float(np.abs(np.asarray(track.bounds)[:, 0:2]).max()) + 3.0


def mjcf_text(airframe: Airframe, config: MjcfConfig = MjcfConfig(), hover_result=None) -> str:
    """The MJCF text of `airframe` under `config` (see the module docstring for the model).

    hover_result: a precomputed free-attitude HoverResult (computed when None).
    """
    if hover_result is None:
        hover_result = hover(airframe, mode="free")
    phys = config.physics
    realistic = phys.physics is Physics.REALISTIC
    table = rotor_table(airframe)
    drag = drag_coefficients(airframe, phys, hover_result) if realistic else None

    root = ET.Element("mujoco", model=f"hexsitl_{airframe.name}")
    _sub(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    _sub(root, "option", timestep=_num(config.timestep), integrator="RK4",
         gravity=_vec([0.0, 0.0, -GRAVITY]), density="0", viscosity="0")
    visual = _sub(root, "visual")
    _sub(visual, "global", offwidth="1280", offheight="960")
    _sub(visual, "quality", shadowsize="4096")
    _sub(visual, "map", shadowclip="3")
    _add_assets(root)
    default = _sub(root, "default")
    _sub(_sub(default, "default", class_="visual"), "geom", contype="0", conaffinity="0", group="1")

    world = _sub(root, "worldbody")
    _sub(world, "light", name="sun", pos="0 0 8", dir="0.2 0.3 -1", directional="true",
         diffuse="0.8 0.8 0.8", castshadow="true")
    if config.with_floor:
        ext = _extent(config.track)
        _sub(world, "geom", name="floor", type="plane", size=_vec([ext, ext, 0.05]), material="grid")
    track = config.track
    if track is not None:
        assert isinstance(track, Track)  # MjcfConfig loads a name or path
        _add_track(world, track)
        _sub(world, "camera", name="overview", mode="targetbody", target="drone",
             pos=_vec(frames.vector(np.asarray(track.bounds_min)) + np.array([-2.0, 2.0, 4.0])))
    x0 = (start_state(airframe, phys, track, hover_result) if track is not None
          else hover_state(airframe, phys, hover_result))
    qpos0 = frames.to_mujoco(x0, phys.physics, airframe.propeller.omega_max)[0]
    # default pose: the keyframe's position, level (world-aligned cameras take their orientation
    # from it); the keyframes hold the hover attitude
    _add_body(world, airframe, config, table, qpos0[0:3], [1.0, 0.0, 0.0, 0.0])

    actuator = _sub(root, "actuator")
    for i in range(airframe.n_rotors):
        attrs = dict(name=f"rotor{i}", site=f"rotor{i}", ctrlrange="0 1", gainprm=_num(table["thrust"]),
                     gear=_vec([0, 0, 1, 0, 0, table["torque_ratio"][i]]))
        if realistic:
            attrs.update(dyntype="filter", dynprm=_num(phys.motor_tau))
        _sub(actuator, "general", **attrs)
    if realistic:
        assert drag is not None  # computed for realistic physics
        for name, gear, c in (("drag_x", "1 0 0 0 0 0", drag[0]), ("drag_y", "0 1 0 0 0 0", drag[1])):
            _sub(actuator, "general", name=name, site="cg", gear=gear, gainprm="0", biastype="affine",
                 biasprm=_vec([0, 0, -c]), group="3")

    if hover_result.feasible:
        extra = np.zeros(2) if realistic else np.zeros(0)
        u = np.clip(np.asarray(hover_result.u, float), 0, 1)
        keyframe = _sub(root, "keyframe")
        states = [("hover", hover_state(airframe, phys, hover_result))]
        if track is not None:
            states.append(("start", x0))
        for name, x in states:
            qpos, qvel, act = frames.to_mujoco(x, phys.physics, airframe.propeller.omega_max)
            attrs = dict(name=name, qpos=_vec(qpos), qvel=_vec(qvel), ctrl=_vec(np.concatenate([u, extra])))
            if realistic:
                attrs["act"] = _vec(act)
            _sub(keyframe, "key", **attrs)

    custom = _sub(root, "custom")
    _sub(custom, "text", name=TEXT_AIRFRAME, data=json.dumps(
        {"name": airframe.name, "propeller": airframe.propeller.name, "genome": airframe.genome.tolist()}))
    _sub(custom, "text", name=TEXT_PHYSICS, data=json.dumps(phys.to_dict()))
    _sub(custom, "numeric", name=NUMERIC_HOVER, data=_vec(np.asarray(hover_result.u, float)))

    ET.indent(root, space="  ")
    return _header(airframe, config, hover_result, drag) + ET.tostring(root, encoding="unicode") + "\n"


def export_mjcf(airframe: Airframe, path, config: MjcfConfig = MjcfConfig(), *,
                hover_result=None) -> MjcfExport:
    """Write the MJCF model of `airframe` to `path` (.xml).

    Args:
        airframe: the body.
        path: output file.
        config: physics, optional track and floor.
        hover_result: a precomputed free-attitude HoverResult (computed when None). A body that
            cannot hover is still exported (without keyframes), with a warning in the result.
    Raises:
        ExportError: an unwritable path.
    """
    if hover_result is None:
        hover_result = hover(airframe, mode="free")
    warnings: tuple[str, ...] = ()
    if not hover_result.feasible:
        warnings = (f"body '{airframe.name}' cannot hover (torque-balanced thrust-to-weight "
                    f"{hover_result.thrust_to_weight:.3f}); the MJCF model is written anyway, "
                    "without hover keyframes",)
    text = mjcf_text(airframe, config, hover_result)
    path = Path(path)
    try:
        path.write_text(text)
    except OSError as exc:
        raise ExportError(f"cannot write {path}: {exc.strerror}") from None
    realistic = config.physics.physics is Physics.REALISTIC
    drag = drag_coefficients(airframe, config.physics, hover_result) if realistic else None
    return MjcfExport(path, text, bool(hover_result.feasible), np.asarray(hover_result.u, float), drag,
                      warnings)


# ---- reading ---------------------------------------------------------------------------------
def load_model(path_or_text):
    """A `mujoco.MjModel` from an exported file (path) or MJCF text; needs the `export` extra."""
    mujoco = require("mujoco", "export")
    text = str(path_or_text)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjModel.from_xml_string(text)
        return mujoco.MjModel.from_xml_path(text)
    except ValueError as exc:  # MuJoCo reports parse and compile errors as ValueError
        raise FileFormatError(text if not text.lstrip().startswith("<") else None, None,
                              f"MuJoCo cannot load it: {str(exc).splitlines()[0]}") from None


def _custom_text(model, name: str) -> str:
    mujoco = require("mujoco", "export")
    k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, name)
    if k < 0:
        raise FileFormatError(None, f"custom text {name}", "missing: not a model exported by hexsitl")
    start, size = int(model.text_adr[k]), int(model.text_size[k])
    return bytes(model.text_data[start:start + size]).rstrip(b"\0").decode()


def read_body(model) -> tuple[Airframe, PhysicsConfig]:
    """(Airframe, PhysicsConfig) a model exported by hexsitl says it was made from (its <custom> texts)."""
    body = json.loads(_custom_text(model, TEXT_AIRFRAME))
    phys = json.loads(_custom_text(model, TEXT_PHYSICS))
    phys["drag"] = tuple(phys["drag"])
    airframe = Airframe.from_genome(np.asarray(body["genome"], float), body["propeller"], name=body["name"])
    return airframe, PhysicsConfig(**phys)


def get_state(model, data, body=None) -> np.ndarray:
    """hexsitl's state (nx,) of the exported body in MuJoCo's `data` (see mjcf_frames.from_mujoco).

    body: (Airframe, PhysicsConfig) from `read_body` (read from the model when None).
    """
    airframe, phys = body or read_body(model)
    n = airframe.n_rotors if phys.physics is Physics.REALISTIC else 0
    return frames.from_mujoco(data.qpos[0:7], data.qvel[0:6], data.act[0:n], phys.physics,
                              airframe.propeller.omega_max)


def set_state(model, data, state, body=None) -> None:
    """Put hexsitl's state (nx,) into MuJoCo's `data` (qpos, qvel and, realistic, act); call
    mj_forward afterwards for derived quantities."""
    airframe, phys = body or read_body(model)
    qpos, qvel, act = frames.to_mujoco(state, phys.physics, airframe.propeller.omega_max)
    data.qpos[0:7], data.qvel[0:6] = qpos, qvel
    data.act[0:act.size] = act


def body_source(model):
    """(Airframe, PhysicsConfig or None) named by MODEL: an airframe name or TOML file, a training
    folder (its airframe.toml and config.toml's physics) or an exported .onnx policy (its
    metadata's body and physics)."""
    path = Path(str(model))
    if path.suffix == ".onnx":
        meta = read_metadata(path)
        if meta.airframe is None:
            raise FileFormatError(path, "metadata hexsitl.airframe", "the policy does not say its body")
        return meta.airframe, meta.physics
    if path.is_dir():
        body_file, config_file = path / art.AIRFRAME, path / art.CONFIG
        if not body_file.is_file():
            raise ExportError(f"{path}: not a training folder (no airframe.toml)")
        airframe = Airframe.load(body_file)
        physics = None
        if config_file.is_file():
            physics = PhysicsConfig(physics=Physics.parse(read_toml(config_file).get("physics", "realistic")))
        return airframe, physics
    return Airframe.load(model), None


__all__ = ["HOVER_HEIGHT", "LIMITATIONS", "MjcfConfig", "MjcfExport", "body_source", "drag_coefficients",
           "export_mjcf", "get_state", "hover_state", "load_model", "mjcf_text", "read_body",
           "reference_rotor_speed_sum", "rotor_table", "set_state", "start_state"]
