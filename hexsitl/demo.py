"""The demo pipeline (`hexsitl demo`): hover, fly, evolve, train on, export and race the result over MAVLink.

    result = run_demo(DemoConfig(), "demo-out")

runs the whole chain on the embedded defaults (about 15 minutes on 2 cores) and returns a
DemoResult: one typed result per step, file paths relative to the output folder. Every budget is
a field of DemoConfig (today's values are its defaults), so a test runs the same chain at a tiny
budget. The steps, in order (Step):

1. HEXACOPTER: the standard hexacopter's mass, inertia and hover (and its drawing);
2. MODEL_FLIGHT: model-based flight (hover allocation + LQR, realistic physics) to three setpoints;
3. EVOLUTION: a small run around the hexacopter with inheritance (docs/evolution.md), every body
   learning its controller with PPO, plus a fresh-seed retraining of the best body and baseline;
4. BEST_BODY then FINAL_TRAINING: the best body, its controller trained on (as the paper's final
   evaluations) and its 12 s evaluation flight; OPTIMUM: the best body's time-optimal flight
   through the track (hexsitl.optimal, the run's physics), the limit its policy is measured
   against; REPLAY: the evaluation flight's 3-D replay (best-race.html, hexsitl.view; the
   optimal flight drawn beside it; skipped, with the reason, where viser is not installed);
5. EXPORTS: ONNX controller (evaluated again with onnxruntime), PX4 parameters (when it
   hovers), FMU;
6. SITL_FLIGHT: the ONNX policy as a MAVLink vehicle, raced from hexsitl.sitl.ground_station;
7. OPTIMAL_SITL: the same vehicle with the optimal pilot (`hexsitl sitl --pilot optimal`: it
   tracks the body's optimal flight), raced the same way and timed from its race start.

A caller follows the run through a DemoObserver (the CLI prints each step from it). A new step
is a Step member in its place, a function in `_STEPS`, and a field of DemoResult.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from hexsitl.atomic import check_folder_target, output_folder
from hexsitl.errors import ConfigError, HexsitlError, SitlError
from hexsitl.evolution.config import PRESETS, EvolutionConfig, ExecutionConfig
from hexsitl.evolution.results import export_best, summarise
from hexsitl.evolution.runner import evolve
from hexsitl.exporters.fmu import export_fmu
from hexsitl.exporters.onnx_export import export_onnx
from hexsitl.exporters.px4 import export_px4
from hexsitl.flight import fly_setpoints
from hexsitl.layout import EVOLUTION_ORIGIN
from hexsitl.learning import EvalResult, TrainConfig, evaluate, train
from hexsitl.learning.artifacts import AIRFRAME
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.models.hover import hover
from hexsitl.models.plot import save_airframe_png
from hexsitl.optimal import OptimalConfig, OptimalResult, solve_optimal
from hexsitl.optimal.config import FITNESS_SECONDS
from hexsitl.optimal.gates import tile_steady
from hexsitl.sitl.gates import GateTracker
from hexsitl.sitl.ground_station import MissionFlight, fly_mission
from hexsitl.sitl.navigator import OPTIMAL_PLAN as MISSION_START
from hexsitl.sitl.navigator import PLAN, POLICY_TAKEOVER, RACE_START
from hexsitl.sitl.optimal_pilot import OptimalPilot
from hexsitl.tracks import Track
from hexsitl.tracks.plot import save_track_png
from hexsitl.view.deps import require_viser
from hexsitl.view.evaluation import flight_of, race_title, write_evaluation_replay
from hexsitl.view.flight import resample

#: the model-based flight's setpoints (NED, m): 1 m north, then 1 m east and 1 m up
SETPOINTS = ((0.0, 0.0, -1.0), (1.0, 0.0, -1.0), (1.0, 1.0, -2.0))
#: the 3-D replay of the best body's race, in the output folder
REPLAY_FILE = "best-race.html"
#: frames per second of flight time in that replay
REPLAY_FPS = 25.0


@dataclass(frozen=True)
class DemoConfig:
    """Every choice and budget of the demo; the defaults are `hexsitl demo`'s.

    Evolution (docs/evolution.md): mu + lambda_ bodies for `generations` generations starting
    from one-gene mutants (`init_mutations`) of the hexacopter; new bodies train `steps` PPO
    steps, offspring `inherit_steps` from their parent's policy; `fresh_seeds` cold retrainings
    of the best body and the baseline; `train_options`: TrainConfig fields of every training
    ((key, value) pairs; default the lab preset's training starts and keep-best); `workers`:
    concurrent trainings (0 = cores).
    Final training of the best body: `final_steps` env steps on `final_threads` torch threads
    (one: two OpenMP threads collapse when another process holds a core), keeping the best
    evaluated policy every `final_keep_best_every` steps (None: a sixth of final_steps).
    Model-based flight: `setpoint_seconds` s at each of SETPOINTS.
    SITL flight (`sitl`): the policy's race is timed over `sitl_mission_s` simulated s (the
    evaluation flight's 12 s) from its take-over at the track start; its mission runs
    `sitl_approach_s` s longer, the time the PositionController takes to bring the body there
    from the takeoff point (the gates in `sitl_mission_s` from the Mission command are counted
    too). The ground station would stop early at `sitl_gate_cap` gates (the time decides), and
    the whole flight has `sitl_timeout_s` wall-clock s. `sitl_log`: a file name
    in the output folder for the vehicle's JSON-lines flight log (None: none, as `hexsitl demo`).
    Optimum (`optimal`): the best body's time-optimal flight is solved (seconds) and, with
    `sitl`, raced by the optimal pilot over MAVLink; its mission runs `optimal_approach_s`
    simulated s longer than `sitl_mission_s`, the time the PositionController takes to bring the
    body to the trajectory's start at rest, so that its race is timed over `sitl_mission_s` from
    that start, as the optimal fitness is.
    """

    track: str = "circle"
    mu: int = 2
    lambda_: int = 2
    generations: int = 2
    steps: int = 6_000_000
    inherit_steps: int = 2_000_000
    init_mutations: int = 1
    fresh_seeds: int = 1
    train_options: tuple = PRESETS["lab"].train_options
    workers: int = 0
    final_steps: int = 3_000_000
    final_threads: int = 1
    final_keep_best_every: int | None = None
    setpoint_seconds: float = 4.0
    sitl: bool = True
    sitl_mission_s: float = 12.0
    sitl_approach_s: float = 6.0
    sitl_gate_cap: int = 10_000
    sitl_timeout_s: float = 90.0
    sitl_log: str | None = None
    optimal: bool = True
    optimal_approach_s: float = 6.0

    def __post_init__(self):
        if isinstance(self.train_options, dict):
            object.__setattr__(self, "train_options", tuple(sorted(self.train_options.items())))
        for name in ("final_steps", "final_threads", "sitl_gate_cap"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
        if self.final_keep_best_every is not None and not (
                isinstance(self.final_keep_best_every, int) and self.final_keep_best_every >= 1):
            raise ConfigError(f"final_keep_best_every must be an integer >= 1, got {self.final_keep_best_every!r}")
        if not (isinstance(self.workers, int) and self.workers >= 0):
            raise ConfigError(f"workers must be an integer >= 0, got {self.workers!r}")
        for name in ("setpoint_seconds", "sitl_mission_s", "sitl_timeout_s", "optimal_approach_s", "sitl_approach_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number of seconds, got {value!r}")
        if self.sitl_log is not None and (not isinstance(self.sitl_log, str) or Path(self.sitl_log).name
                                          != self.sitl_log or self.sitl_log in ("", ".", "..")):
            raise ConfigError(f"sitl_log must be a file name in the output folder, got {self.sitl_log!r}")
        self.evolution_config()  # the evolution's own checks

    def evolution_config(self) -> EvolutionConfig:
        """The demo's evolution: the quick preset with the demo's population, budgets and training options."""
        return EvolutionConfig.preset_config(
            "quick", track=self.track, mu=self.mu, lambda_=self.lambda_, generations=self.generations,
            steps=self.steps, inherit=True, inherit_steps=self.inherit_steps, init="around:hexacopter",
            init_mutations=self.init_mutations, fresh_seeds=self.fresh_seeds, train_options=self.train_options)

    def final_train_config(self, evolution: EvolutionConfig) -> TrainConfig:
        """The best body's final training: the run's seed, physics and training options, the demo's budget."""
        keep = self.final_keep_best_every if self.final_keep_best_every is not None else self.final_steps // 6
        options = {k: v for k, v in evolution.train_options_dict.items() if k != "keep_best_every"}
        return TrainConfig(steps=self.final_steps, seed=evolution.seed, physics=evolution.physics,
                           threads=self.final_threads, keep_best_every=max(1, keep), **options)


class Step(Enum):
    """The demo's steps in the order they run (a new one goes in its place here and in _STEPS)."""

    HEXACOPTER = "hexacopter"
    MODEL_FLIGHT = "model flight"
    EVOLUTION = "evolution"
    BEST_BODY = "best body"
    FINAL_TRAINING = "final training"
    OPTIMUM = "optimum"
    REPLAY = "replay"
    EXPORTS = "exports"
    SITL_FLIGHT = "sitl flight"
    OPTIMAL_SITL = "optimal sitl flight"


@dataclass(frozen=True)
class HexacopterResult:
    """The standard hexacopter: mass (kg), inertia diagonal (kg m^2), its hover and its drawing."""

    mass: float
    inertia_diag: tuple[float, float, float]
    hover_feasible: bool
    hover_u: tuple[float, ...]
    thrust_to_weight: float
    drawing: Path


@dataclass(frozen=True)
class ModelFlightResult:
    """The model-based setpoint flight: the last setpoint's final error (m) and settle time (s, or None)."""

    setpoints: tuple[tuple[float, float, float], ...]
    seconds_each: float
    final_error: float
    settle_time: float | None


@dataclass(frozen=True)
class GenerationStats:
    """One generation of the run: its best and mean fitness (gates) and its diversity."""

    generation: int
    best_fitness: float | None
    mean_fitness: float
    diversity: float


@dataclass(frozen=True)
class EvolutionResult:
    """The evolution run: its folder, per-generation stats, the best body and the fresh-seed retrainings.

    best_fitness / baseline_fitness: gates in their evaluation flights (the hexacopter at a cold
    budget); fresh_seeds: the retraining seeds; fresh_best / fresh_baseline: their gates.
    """

    run_dir: Path
    generations: tuple[GenerationStats, ...]
    best_individual: str | int | None
    best_fitness: float | None
    baseline_fitness: float | None
    fresh_seeds: tuple[int, ...]
    fresh_best: tuple[float, ...]
    fresh_baseline: tuple[float, ...]
    trainings: int


@dataclass(frozen=True)
class BestBodyResult:
    """The run's best body as exported (`selected`, a training folder), its hover and drawing."""

    selected: Path
    airframe: Airframe = field(repr=False)
    mass: float
    hover_feasible: bool
    hover_euler_deg: tuple[float, float, float]
    thrust_to_weight: float
    drawing: Path


@dataclass(frozen=True)
class FinalTrainingResult:
    """The best body's final training (`policy_dir`, a training folder) and its evaluation flight.

    gates, lap_time (s or None), crashed and crash: the evaluation flight's; flight_drawing: its
    trajectory on the track.
    """

    policy_dir: Path
    steps: int
    threads: int
    gates: float
    lap_time: float | None
    crashed: bool
    crash: str | None
    flight_drawing: Path


@dataclass(frozen=True)
class OptimumResult:
    """The best body's time-optimal flight through the track (hexsitl.optimal, the run's physics).

    converged and status: IPOPT's verdict (a flight that did not converge has no numbers);
    fitness: the optimal fitness, gates in the 12 s fitness flight; total_time, steady_lap_time
    (s) and lap_times; solve_seconds: the solve's wall time; policy_gates: the final training's
    evaluation gates, the learned flight measured against it; gate_times: when the optimal
    fitness flight passes each gate (s from its start), counted by the SITL's gate tracker
    (the env's rule) on its positions, so len(gate_times) == fitness.
    """

    physics: str
    converged: bool
    status: str
    fitness: int | None
    total_time: float | None
    steady_lap_time: float | None
    lap_times: tuple[float, ...]
    solve_seconds: float
    policy_gates: float
    gate_times: tuple[float, ...] = ()

    def gates_within(self, seconds: float) -> int:
        """Gates the optimal flight passes in its first `seconds` s."""
        return sum(t <= seconds + 1e-9 for t in self.gate_times)

    @property
    def ratio(self) -> float | None:
        """The learned policy's gates as a fraction of the optimal fitness (None without one)."""
        return None if not self.fitness else self.policy_gates / self.fitness


@dataclass(frozen=True)
class RaceCount:
    """A pilot's gates over MAVLink, counted two ways.

    start: the vehicle's time (s) of the pilot's race-start STATUSTEXT (the optimal pilot's "race
    start", the policy's take-over), None if not heard; gates: MISSION_ITEM_REACHED heard in
    `seconds` from it (what its fitness flight counts); mission_start: the time of the first
    leg-plan STATUSTEXT (Mission's first step); mission_gates: heard in `seconds` from that
    (the approach to the pilot's start included); cut_short: the race did not fit in the mission.
    """

    start: float | None
    gates: int | None
    mission_start: float | None
    mission_gates: int | None
    seconds: float
    cut_short: bool = False

    @property
    def delay(self) -> float | None:
        """s from the Mission command to the race start (the approach), None unless both were heard."""
        return None if self.start is None or self.mission_start is None else self.start - self.mission_start


def race_count(flight: MissionFlight, start_text: str, mission_text: str, seconds: float,
               mission_s: float | None = None) -> RaceCount:
    """The RaceCount of `flight` from its STATUSTEXTs starting with `start_text` and `mission_text`;
    with the mission's length `mission_s`, cut_short says that the race started too late to fit in it
    (its gates then count a shorter race)."""
    start, mission = flight.text_time(start_text), flight.text_time(mission_text)
    cut = (start is not None and mission is not None and mission_s is not None
           and start + seconds > mission + mission_s + 1e-6)
    return RaceCount(start, None if start is None else flight.gates_within(start, seconds),
                     mission, None if mission is None else flight.gates_within(mission, seconds), seconds, cut)


@dataclass(frozen=True)
class OptimalSitlResult:
    """The optimal pilot's race over MAVLink (`hexsitl sitl --pilot optimal` with the exported
    policy's body, physics and track), or why there is none.

    flight: what the ground station saw (None when skipped); race_start: the vehicle's time (s)
    of its hand-over STATUSTEXT ("optimal: race start"); gates: MISSION_ITEM_REACHED heard in
    `seconds` from it; mission_start: the vehicle's time (s) of its first STATUSTEXT in Mission
    (its leg plan: said in the step it took the Mission command, in the air; after the takeoff
    when Mission starts on the ground); mission_gates: MISSION_ITEM_REACHED heard in
    `seconds` from that (the approach to the trajectory's start included: none where the
    trajectory starts at the takeoff point); cut_short: the race started too late to fit in the
    mission (its gates are then a count over less than `seconds`, RaceCount.cut_short); optimum:
    the gates of the optimal flight in the same `seconds` (the optimal fitness for 12 s);
    policy_gates: the learned policy's SITL gates in `seconds` from its take-over (its RaceCount's
    gates); skipped: why there is no flight (no optimum, or the vehicle refused it), else None.
    """

    flight: MissionFlight | None
    race_start: float | None
    gates: int | None
    seconds: float
    optimum: int | None
    policy_gates: int | None
    skipped: str | None = None
    mission_start: float | None = None
    mission_gates: int | None = None
    cut_short: bool = False


@dataclass(frozen=True)
class ReplayResult:
    """The 3-D replay of the best body's evaluation flight (hexsitl.view), or why there is none.

    path: the .html file (None when skipped); frames: frames in it, at `fps` per second of flight
    time, over `duration` s; optimal: whether a second trajectory (the body's time-optimal one)
    is drawn beside the flight; skipped: the reason there is no replay (viser not installed), else None.
    """

    path: Path | None
    frames: int
    fps: float
    duration: float
    optimal: bool
    skipped: str | None = None


@dataclass(frozen=True)
class ExportsResult:
    """The exported files: ONNX controller (and the gates it flies with onnxruntime), PX4 params (or None), FMU."""

    onnx: Path
    onnx_gates: float
    px4: Path | None
    fmu: Path


@dataclass(frozen=True)
class DemoResult:
    """What the demo did, one result per step; paths are relative to the output folder.

    replay: the 3-D replay of the best body's race (its file `replay.path`, None when skipped);
    sitl: the SITL flight (hexsitl.sitl.ground_station.MissionFlight), None with `sitl` off;
    sitl_race: its gates from the policy's take-over and from the Mission command (RaceCount);
    sitl_log: the vehicle's flight log of that flight, None without one. optimum: the best
    body's time-optimal flight, optimal_sitl: the optimal pilot's race over MAVLink (None with
    `optimal` off; optimal_sitl also with `sitl` off).
    """

    config: DemoConfig
    hexacopter: HexacopterResult
    model_flight: ModelFlightResult
    evolution: EvolutionResult
    best: BestBodyResult
    final: FinalTrainingResult
    replay: ReplayResult
    exports: ExportsResult
    sitl: MissionFlight | None
    sitl_log: Path | None = None
    optimum: OptimumResult | None = None
    optimal_sitl: OptimalSitlResult | None = None
    sitl_race: RaceCount | None = None


class DemoObserver:
    """What a caller hears while the demo runs; every hook does nothing here (subclass to follow the run).

    step_started(step, plan): before a step; plan is the EvolutionConfig of EVOLUTION, the
    TrainConfig of FINAL_TRAINING, the DemoConfig of SITL_FLIGHT and OPTIMAL_SITL, else None.
    step_done(step, result): after it, with the step's result (None for a step that was skipped).
    evolution_progress(progress): the evolution runner's progress events (its on_progress).
    """

    def step_started(self, step: Step, plan) -> None:
        pass

    def step_done(self, step: Step, result) -> None:
        pass

    def evolution_progress(self, progress) -> None:
        pass


class _Run:
    """One run's state: config, output folder (`out`, written into), observer and the results so far.

    final_evaluation: the final training's evaluation (EvalResult, with its flight), which the
    replay draws without flying again; optimal: the best body's time-optimal trajectory over
    the 12 s fitness flight (times (K,), positions (K, 3) NED) for the replay to draw beside the
    race, set by OPTIMUM (None without a converged optimum).
    """

    def __init__(self, config: DemoConfig, out: Path, observer: DemoObserver):
        self.config, self.out, self.observer = config, out, observer
        self.track = Track.load(config.track)
        self.evolution_config = config.evolution_config()
        self.results: dict[Step, object] = {}
        self.final_evaluation: EvalResult | None = None
        self.optimal: tuple[np.ndarray, np.ndarray] | None = None

    def result(self, step: Step):
        return self.results[step]


def _hexacopter(run: _Run) -> HexacopterResult:
    base = Airframe.load("hexacopter")
    res = hover(base)
    save_airframe_png(base, run.out / "hexacopter.png")
    diag = np.diag(base.inertia)
    return HexacopterResult(mass=float(base.mass), inertia_diag=(float(diag[0]), float(diag[1]), float(diag[2])),
                            hover_feasible=bool(res.feasible), hover_u=tuple(float(u) for u in res.u),
                            thrust_to_weight=float(res.thrust_to_weight), drawing=Path("hexacopter.png"))


def _model_flight(run: _Run) -> ModelFlightResult:
    seconds = run.config.setpoint_seconds
    flight = fly_setpoints(Airframe.load("hexacopter"), [list(p) for p in SETPOINTS], seconds_each=seconds)
    return ModelFlightResult(setpoints=SETPOINTS, seconds_each=seconds, final_error=float(flight.final_error),
                             settle_time=flight.settle_time)


def _evolution(run: _Run) -> EvolutionResult:
    run_dir = run.out / "evolution"
    evolve(run.evolution_config, run_dir, ExecutionConfig(workers=run.config.workers),
           on_progress=run.observer.evolution_progress)
    summary = summarise(run_dir)
    gens = tuple(GenerationStats(generation=int(g["generation"]), best_fitness=g["best_fitness"],
                                 mean_fitness=float(g["mean_fitness"]), diversity=float(g["diversity"]))
                 for g in summary["generations"])
    fresh = summary["fresh"]
    seeds = tuple(fresh["seeds"] or ())
    return EvolutionResult(
        run_dir=Path("evolution"), generations=gens, best_individual=summary["best_individual"],
        best_fitness=summary["best_fitness"], baseline_fitness=summary["baseline_fitness"], fresh_seeds=seeds,
        fresh_best=tuple(fresh["best"]["fitness"]) if seeds else (),
        fresh_baseline=tuple(fresh["baseline"]["fitness"]) if seeds else (),
        trainings=summary["progress"]["trainings_done"])


def _best_body(run: _Run) -> BestBodyResult:
    selected = export_best(run.out / "evolution", run.out / "selected")
    best = Airframe.load(selected / AIRFRAME, allow_collisions=True)
    save_airframe_png(best, run.out / "best.png", title=f"best body on {run.config.track}")
    h = hover(best)
    euler = np.degrees(h.euler)
    return BestBodyResult(selected=Path("selected"), airframe=best, mass=float(best.mass),
                          hover_feasible=bool(h.feasible),
                          hover_euler_deg=(float(euler[0]), float(euler[1]), float(euler[2])),
                          thrust_to_weight=float(h.thrust_to_weight), drawing=Path("best.png"))


def _final_training(run: _Run) -> FinalTrainingResult:
    final = run.config.final_train_config(run.evolution_config)
    selected = run.out / "selected"
    best_dir = run.out / "best"
    train(run.result(Step.BEST_BODY).airframe, run.track, final, best_dir, init_from=selected)
    (best_dir / EVOLUTION_ORIGIN).write_bytes((selected / EVOLUTION_ORIGIN).read_bytes())
    ev = evaluate(best_dir)
    run.final_evaluation = ev
    save_track_png(run.track, run.out / "best-flight.png", trajectory=ev.trajectory, speeds=ev.speeds, dt=ev.dt)
    return FinalTrainingResult(policy_dir=Path("best"), steps=int(final.steps or 0), threads=int(final.threads),
                               gates=ev.gates, lap_time=ev.lap_time, crashed=bool(ev.crashed),
                               crash=ev.crash if ev.crashed else None, flight_drawing=Path("best-flight.png"))


def optimal_track(result: OptimalResult) -> tuple[np.ndarray, np.ndarray]:
    """(times (K,), positions (K, 3) NED) of a converged optimum's 12 s fitness flight: the solved
    flight with its steady lap repeated, sampled at its control period."""
    f = result.flight()
    dt = float(f.dt if f.dt is not None else result.dt or 0.01)
    samples = int(round(FITNESS_SECONDS / dt)) + 1
    states = tile_steady(f.states, f.steady_start, samples)
    return np.arange(states.shape[0]) * dt, states[:, 0:3].copy()


def _optimum(run: _Run) -> OptimumResult | None:
    if not run.config.optimal:
        return None
    body: BestBodyResult = run.result(Step.BEST_BODY)
    physics = run.evolution_config.physics
    final: FinalTrainingResult = run.result(Step.FINAL_TRAINING)
    try:
        r = solve_optimal(body.airframe, run.track, physics, OptimalConfig())
    except (HexsitlError, RuntimeError, ValueError, ArithmeticError) as exc:  # cannot hover, a numerical failure
        return OptimumResult(physics=str(physics), converged=False, status=str(exc), fitness=None,
                             total_time=None, steady_lap_time=None, lap_times=(), solve_seconds=0.0,
                             policy_gates=float(final.gates))
    times: tuple[float, ...] = ()
    if r.converged:
        # the optimal pilot's reference and gains, cached for the vehicle OPTIMAL_SITL starts (no second solve)
        OptimalPilot(body.airframe, run.track, PhysicsConfig(Physics.parse(physics))).adopt(r)
        run.optimal = optimal_track(r)
        tracker = GateTracker(run.track)
        t, p = run.optimal
        tracker.resync(p[0])
        times = tuple(float(t[i]) for i in range(1, len(t)) if tracker.update(p[i]) is not None)
    return OptimumResult(physics=str(physics), converged=bool(r.converged), status=r.status, fitness=r.fitness,
                         total_time=r.total_time, steady_lap_time=r.steady_lap_time,
                         lap_times=tuple(float(x) for x in r.lap_times), solve_seconds=float(r.solve_seconds),
                         policy_gates=float(final.gates), gate_times=times)


def race_replay(result: EvalResult, folder: Path, name: str = REPLAY_FILE, *, optimal=None,
                fps: float = REPLAY_FPS) -> ReplayResult:
    """Write the 3-D replay of an evaluation's flight to the .html file `name` in `folder`; skipped
    (nothing written, `skipped` says why) where viser, the view extra, is not installed.

    optimal: (times (K,), positions (K, 3) NED) drawn beside the flight, or None.
    """
    flight = flight_of(result).flight
    try:
        require_viser()
    except ConfigError as exc:
        return ReplayResult(None, 0, fps, flight.duration, False, skipped=str(exc))
    write_evaluation_replay(result, Path(folder) / name, optimal=optimal, fps=fps,
                            title=f"best body: {race_title(result)}")
    return ReplayResult(Path(name), len(resample(flight, fps)), fps, flight.duration, optimal is not None)


def _replay(run: _Run) -> ReplayResult:
    if run.final_evaluation is None:  # pragma: no cover - FINAL_TRAINING sets it
        raise ConfigError("the replay needs the final training's evaluation flight")
    return race_replay(run.final_evaluation, run.out, optimal=run.optimal)


def _exports(run: _Run) -> ExportsResult:
    onnx_path = export_onnx(run.out / "best", run.out / "best.onnx")
    onnx_gates = evaluate(onnx_path).gates
    body: BestBodyResult = run.result(Step.BEST_BODY)
    px4 = None
    if body.hover_feasible:
        export_px4(body.airframe, run.out / "best.params")
        px4 = Path("best.params")
    export_fmu(body.airframe, run.out / "best.fmu")
    return ExportsResult(onnx=Path("best.onnx"), onnx_gates=onnx_gates, px4=px4, fmu=Path("best.fmu"))


def _sitl_flight(run: _Run) -> MissionFlight | None:
    if not run.config.sitl:
        return None
    c = run.config
    return fly_mission(run.out / "best.onnx", gates=c.sitl_gate_cap, mission_s=c.sitl_mission_s + c.sitl_approach_s,
                       timeout_s=c.sitl_timeout_s, log=None if c.sitl_log is None else run.out / c.sitl_log)


def policy_race(flight: MissionFlight | None, config: DemoConfig) -> RaceCount | None:
    """The learned policy's RaceCount: from its take-over STATUSTEXT and from the Mission command."""
    return None if flight is None else race_count(flight, POLICY_TAKEOVER, PLAN, config.sitl_mission_s,
                                                  config.sitl_mission_s + config.sitl_approach_s)


def _optimal_sitl(run: _Run) -> OptimalSitlResult | None:
    c = run.config
    if not (c.sitl and c.optimal):
        return None
    optimum: OptimumResult | None = run.result(Step.OPTIMUM)
    policy = policy_race(run.result(Step.SITL_FLIGHT), c)
    fitness = None if optimum is None or optimum.fitness is None else optimum.gates_within(c.sitl_mission_s)
    policy_gates = None if policy is None else policy.gates
    if optimum is None or optimum.fitness is None:
        status = "not solved" if optimum is None else optimum.status
        return OptimalSitlResult(None, None, None, c.sitl_mission_s, None, policy_gates,
                                 skipped=f"no optimal flight to track ({status})")
    try:
        flight = fly_mission(run.out / "best.onnx", gates=c.sitl_gate_cap,
                             mission_s=c.sitl_mission_s + c.optimal_approach_s, timeout_s=c.sitl_timeout_s,
                             pilot="optimal")
    except SitlError as exc:  # e.g. its preflight failed: arming refused (the vehicle says why)
        return OptimalSitlResult(None, None, None, c.sitl_mission_s, fitness, policy_gates, skipped=str(exc))
    race = race_count(flight, RACE_START, MISSION_START, c.sitl_mission_s, c.sitl_mission_s + c.optimal_approach_s)
    return OptimalSitlResult(flight, race.start, race.gates, c.sitl_mission_s, fitness, policy_gates,
                             mission_start=race.mission_start, mission_gates=race.mission_gates,
                             cut_short=race.cut_short)


#: each step's function, in Step order
_STEPS: dict[Step, Callable[[_Run], object]] = {
    Step.HEXACOPTER: _hexacopter,
    Step.MODEL_FLIGHT: _model_flight,
    Step.EVOLUTION: _evolution,
    Step.BEST_BODY: _best_body,
    Step.FINAL_TRAINING: _final_training,
    Step.OPTIMUM: _optimum,
    Step.REPLAY: _replay,
    Step.EXPORTS: _exports,
    Step.SITL_FLIGHT: _sitl_flight,
    Step.OPTIMAL_SITL: _optimal_sitl,
}


def _plan(run: _Run, step: Step):
    if step is Step.EVOLUTION:
        return run.evolution_config
    if step is Step.FINAL_TRAINING:
        return run.config.final_train_config(run.evolution_config)
    if step in (Step.SITL_FLIGHT, Step.OPTIMAL_SITL):
        return run.config
    return None


def run_steps(config: DemoConfig, out, observer: DemoObserver | None = None) -> DemoResult:
    """Run every step writing into the existing folder `out` (no staging; see run_demo)."""
    observer = observer if observer is not None else DemoObserver()
    run = _Run(config, Path(out), observer)
    for step in Step:
        observer.step_started(step, _plan(run, step))
        run.results[step] = _STEPS[step](run)
        observer.step_done(step, run.results[step])
    r = run.results
    return DemoResult(config=config, hexacopter=r[Step.HEXACOPTER], model_flight=r[Step.MODEL_FLIGHT],  # type: ignore[arg-type]
                      evolution=r[Step.EVOLUTION], best=r[Step.BEST_BODY],  # type: ignore[arg-type]
                      final=r[Step.FINAL_TRAINING], replay=r[Step.REPLAY],  # type: ignore[arg-type]
                      exports=r[Step.EXPORTS],  # type: ignore[arg-type]
                      sitl=r[Step.SITL_FLIGHT],  # type: ignore[arg-type]
                      sitl_log=Path(config.sitl_log) if config.sitl and config.sitl_log is not None else None,
                      optimum=r[Step.OPTIMUM], optimal_sitl=r[Step.OPTIMAL_SITL],  # type: ignore[arg-type]
                      sitl_race=policy_race(r[Step.SITL_FLIGHT], config))  # type: ignore[arg-type]


def run_demo(config: DemoConfig, out_dir, *, force: bool = False, observer: DemoObserver | None = None) -> DemoResult:
    """Run the demo into the new folder `out_dir` (staged beside it and renamed into place when complete).

    force: replace a folder that holds something (a previous demo's output). Raises OutputError
    for a folder that may not be written, before anything runs.
    """
    check_folder_target(out_dir, force=force)
    with output_folder(out_dir, force=force) as out:
        return run_steps(config, Path(out), observer)
