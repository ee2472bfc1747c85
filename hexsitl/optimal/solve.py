"""The time-optimal solve of one body on one track: two free-time stages, then the simulator's grid.

1. fixed slow segment times (the straight-line guess's), minimum control effort; when it, or
   what follows from it (2 and 3), fails: again from the guess at the body's hover attitude
   (paper physics, a tilted hover: such a body starts level, as the fitness flight starts it,
   and a level guess is far from any flight it can fly), then from the guess at half its speed
   with twice the interval bound (GUESSES);
2. free per-segment times, minimum time (start-up laps + steady lap), warm-started from 1
   (or from a relative's solution, `warm=`: then the guesses of 1 are tried only when 2 or 3
   fails from it);
   resumed with a halved interval bound (twice at most) when it ends with a segment on that
   bound, a slow stationary point that realistic physics' long intervals admit (the fastest
   acceptable of these solves is kept);
3. (config.grid) the flight moved onto the simulator's dt grid, each gate crossing rounded up
   to a whole step, and re-solved with the simulator's own discrete step. When the rounding
   leaves it infeasible (or it does not converge within GRID_TRY_ITER iterations): with 2 % and
   5 % more time; then stage 2 is re-solved from its own solution with each crossing
   RECOVERY_MARGIN further inside its opening (room for the step past the plane that the grid
   flies; it costs time: 19 % on a slalom body) and the grid stage retried from that, at +0 %
   and then +5 % time (the last try with IPOPT's full limits).
Each stage is bounded by IPOPT's iteration and CPU-time limits. A flight is converged when its
final stage ends in Solve_Succeeded and the stages before it at least at IPOPT's acceptable
level; otherwise the result says which stage failed, with IPOPT's
status, and carries no fitness.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from hexsitl.errors import ConfigError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig, param_vector, state_names
from hexsitl.models.hover import hover
from hexsitl.optimal.config import FITNESS_SECONDS, OptimalConfig
from hexsitl.optimal.gates import gate_passes, tile_steady
from hexsitl.optimal.grid import GridProblem, crossing_steps
from hexsitl.optimal.guess import at_attitude, path_length, resample, segment_paths, straight_line
from hexsitl.optimal.plan import Plan, fitness_env, make_plan, start_state
from hexsitl.optimal.problem import free_time_problem
from hexsitl.optimal.result import OptimalResult, Stage, peaks
from hexsitl.optimal.step import from_command, to_command

#: the fastest (m/s) the slow first stage flies a segment: a segment gets enough intervals to be
#: flown this slowly with intervals of at most substeps * max_substep (a weak body cannot fly a
#: fast fixed-time guess: stage 1 is then infeasible)
GUESS_MAX_SPEED = 6.0
#: the guess stays this far (m) inside the track's bounds
GUESS_MARGIN = 0.3
#: the shortest interval (s) of the free-time stages
MIN_INTERVAL = 1e-3
#: weight of the flight's time relative to the guess's in stage 2's objective: large, so that IPOPT's
#: scaled stopping test (which divides by the multipliers' size) cannot pass at a slow point
TIME_WEIGHT = 100.0
#: how often stage 2 is resumed with a halved interval bound when it ends on that bound
SLOW_RETRIES = 2
#: IPOPT iterations of a grid-stage try that a retry follows (a feasible rounding converged in at most
#: 56 iterations over 32 benchmark solves; an infeasible one took 137-744 to be detected)
GRID_TRY_ITER = 100
#: extra time of the grid stage's first tries (2 % more converged in 17-46 iterations wherever the
#: rounding left the grid infeasible on circle, figure8 and shuttlerun; 5 % in 46 on a slalom body)
GRID_SLACK = (0.0, 0.02, 0.05)
#: (m) extra gate margin of the recovery's stage-2 re-solve
RECOVERY_MARGIN = 0.25
#: extra time of the grid stage's last try
GRID_LAST_SLACK = 0.05
#: the stage-1 guesses, tried in order until the solve from one converges (stages 1-3): (label, at
#: the hover attitude, speed and interval-bound factor); docs/optimal.md gives what each solved
#: over the benchmark's bodies
GUESSES = (("", False, 1.0), (" (hover attitude)", True, 1.0), (" (hover attitude, half speed)", True, 0.5))
#: paper physics: the most intervals of one segment (a long straight, such as slalom's 80 m back to
#: its first gate, otherwise gets hundreds, sized for the slow first stage rather than the flight)
LONG_SEGMENT_INTERVALS = 40
#: paper physics: (s) the longest interval of such a capped segment (Euler on the rigid body, no motor
#: lag: the slow first stage flies it accurately enough; the free-time stage shortens it as it speeds up)
LONG_SEGMENT_MAX_INTERVAL = 0.2


def intervals_for(paths, config: OptimalConfig, physics: Physics | None = None) -> tuple[int, ...]:
    """Intervals per segment: nodes_per_gate, or as many as flying the guess's path at
    GUESS_MAX_SPEED with the longest intervals needs, if more; in paper physics at most
    LONG_SEGMENT_INTERVALS (and never fewer than nodes_per_gate)."""
    longest = GUESS_MAX_SPEED * config.substeps * config.max_substep
    counts = [max(config.nodes_per_gate, math.ceil(path_length(p) / longest)) for p in paths]
    if physics is Physics.PAPER:
        counts = [max(config.nodes_per_gate, min(c, LONG_SEGMENT_INTERVALS)) for c in counts]
    return tuple(counts)


def interval_limits(paths, intervals: tuple[int, ...], config: OptimalConfig) -> np.ndarray:
    """(S,) s: the longest interval of each segment: substeps * max_substep, or on a segment that
    intervals_for capped, what flying it at GUESS_MAX_SPEED needs (at most LONG_SEGMENT_MAX_INTERVAL)."""
    h_max = config.substeps * config.max_substep
    need = np.array([path_length(p) / (GUESS_MAX_SPEED * n) for p, n in zip(paths, intervals)])
    return np.where(need > h_max, np.minimum(need, LONG_SEGMENT_MAX_INTERVAL), h_max)


def _run(solver, name, **kw) -> tuple[Stage, np.ndarray]:
    start, cpu = time.perf_counter(), time.process_time()
    sol = solver(**kw)
    stats = solver.stats()
    stage = Stage(name, str(stats.get("return_status", "unknown")), int(stats.get("iter_count", -1)),
                  time.perf_counter() - start, time.process_time() - cpu)
    return stage, np.asarray(sol["x"], dtype=float).ravel()


def solve_optimal(airframe: Airframe, track, physics: PhysicsConfig | str = "paper",
                  config: OptimalConfig = OptimalConfig(), warm: OptimalResult | None = None,
                  start=None, start_yaw: float | None = None) -> OptimalResult:
    """The minimum-time flight of `airframe` through `track` from the fitness flight's start.

    start: (3,) NED m, another start position (None: the track start): the body at rest there,
    level as the fitness flight starts it (rotors at hover), facing `start_yaw` rad (None: the
    track's start yaw); the fitness then counts the gates in 12 s from there.
    Raises HoverError for a body that cannot hover (the fitness flight starts in hover), and
    ConfigError for a start outside the track's bounds.
    """
    physics = physics if isinstance(physics, PhysicsConfig) else PhysicsConfig(Physics.parse(physics))
    hv = hover(airframe).require(airframe.name)
    n, wmax = airframe.n_rotors, airframe.propeller.omega_max
    plan = make_plan(track, config)
    x0 = start_state(airframe, track if start is None else _started_at(track, physics, start, start_yaw), physics)
    v_hover = from_command(physics.physics, hv.u)
    p_body = param_vector(airframe, physics)
    lo, hi = fitness_env(physics).bounds(track)
    paths = segment_paths(track, plan, x0[0:3], lo + GUESS_MARGIN, hi - GUESS_MARGIN)
    intervals = intervals_for(paths, config, physics.physics)
    h_max = interval_limits(paths, intervals, config)
    build_start = time.perf_counter()
    prob = free_time_problem(track, physics, n, wmax, plan, intervals, config)
    build = time.perf_counter() - build_start
    X, V, H = straight_line(paths, x0, v_hover, intervals, config.guess_speed, h_max)
    seg_counts = np.asarray(intervals, dtype=float)
    time_weights = np.full(plan.n_segments, TIME_WEIGHT / float((seg_counts * H).sum()))
    stages: list[Stage] = []
    common = {"lbg": prob.lbg, "ubg": prob.ubg}

    def minimum_time(w0, margin=None, label="minimum time", h_top=h_max):
        """Stage 2; a solve that ends with a segment at the interval's upper bound (a slow stationary
        point that long intervals admit, seen in realistic physics) is resumed with the bound halved."""
        h_hi, best = h_top, None
        for retry in range(1 + SLOW_RETRIES):
            lbx, ubx = prob.bounds(x0, MIN_INTERVAL, h_hi, margin)
            par = prob.parameters(p_body, 1.0, config.effort_weight, v_hover, time_weights)
            name = label if retry == 0 else f"{label} (intervals <= {0.5 ** retry:g} x)"
            stage, w = _run(prob.solver, name, x0=w0, p=par, lbx=lbx, ubx=ubx, **common)
            stages.append(stage)
            if not stage.acceptable:
                break
            if best is None or _time(w) < _time(best[1]) * (1 - 1e-6):
                best = (stage, w)
            if np.all(prob.scale_out(w)[2] < h_hi * (1 - 1e-3)):
                break
            w0, h_hi = w, h_hi / 2
        return best if best is not None else (stage, w)

    def _time(w) -> float:
        return float(seg_counts @ prob.scale_out(w)[2])

    base = dict(body=airframe.name, track=track.name, physics=physics.physics.value, laps=config.laps,
                steady=plan.steady_from is not None)
    grid_config = dataclasses.replace(config, max_iter=min(config.max_iter, GRID_TRY_ITER))

    def candidates():
        """(stage, w, interval bound) of each stage-2 solve, in the order tried: from the relative's
        solution (`warm`), then from each of GUESSES' stage-1 solves (a failed stage 1 is yielded
        as it is)."""
        if warm is not None and warm.warm is not None and warm.warm[3] == intervals:
            yield (*minimum_time(prob.scale_in(*warm.warm[:3])), h_max, "")
        for label, tilted, factor in GUESSES:
            # realistic physics starts at the hover attitude, and the guess keeps the start's; so does
            # a level hover in paper physics: for them the hover attitude's guess is the first one
            tilted = tilted and physics.physics is Physics.PAPER and not np.allclose(hv.euler[0:2], 0.0, atol=1e-9)
            if factor == 1.0 and label and not tilted:
                continue
            h_top = h_max / factor
            Xg, Vg, Hg = (X, V, H) if factor == 1.0 else straight_line(paths, x0, v_hover, intervals,
                                                                        factor * config.guess_speed, h_top)
            if tilted:
                Xg = at_attitude(Xg, x0, hv.euler)
            lbx, ubx = prob.bounds(x0, Hg, Hg)
            par = prob.parameters(p_body, 0.0, 1.0, v_hover, time_weights)
            stage, w = _run(prob.solver, f"fixed times, minimum effort{label}", x0=prob.scale_in(Xg, Vg, Hg),
                            p=par, lbx=lbx, ubx=ubx, **common)
            stages.append(stage)
            if stage.acceptable:
                stage, w = minimum_time(w, label=f"minimum time{label}", h_top=h_top)
            yield stage, w, h_top, label

    def on_grid(Xf, Vf, Hf, slack, cfg, label):
        steps = crossing_steps(seg_counts * Hf, physics.dt, slack)
        grid = GridProblem(track, physics, n, wmax, plan, steps, cfg)
        Xg, Vg, _ = resample(Xf, Vf, Hf, intervals, steps)
        ref = grid.scale_in(Xg, Vg)
        lbx, ubx = grid.bounds(x0)
        stage, wg = _run(grid.solver, f"simulator grid (+{100 * slack:.0f} % time{label})", x0=ref,
                         p=np.concatenate([p_body, ref]), lbx=lbx, ubx=ubx, lbg=grid.lbg, ubg=grid.ubg)
        stages.append(stage)
        return stage, grid, wg

    def finish(w, h_top, guess: str) -> tuple[Stage | None, OptimalResult | None]:
        """From stage 2's solution w: the result (the grid stage and its recovery, or the free-time
        flight without config.grid), or (the failed stage, None)."""
        nonlocal build
        tag = "" if not guess else ", " + guess.strip(" ()")  # which guess, in the later stages' names
        Xf, Vf, Hf = prob.scale_out(w)
        warm_data = (Xf, Vf, Hf, intervals)
        if not config.grid:
            return None, _free_result(base, stages, build, plan, physics, n, Xf, Vf, Hf, intervals, warm_data)
        for slack in GRID_SLACK:
            stage, grid, wg = on_grid(Xf, Vf, Hf, slack, grid_config, tag)
            build += grid.build_seconds
            if stage.succeeded:
                break
        if not stage.succeeded:
            margin = config.gate_margin + RECOVERY_MARGIN
            m_stage, wm = minimum_time(w, margin, f"minimum time (gate margin {margin:g} m{tag})", h_top=h_top)
            if m_stage.acceptable:
                Xf, Vf, Hf = prob.scale_out(wm)
                warm_data = (Xf, Vf, Hf, intervals)
                stage, grid, wg = on_grid(Xf, Vf, Hf, 0.0, grid_config, f", gate margin {margin:g} m{tag}")
                build += grid.build_seconds
                if not stage.succeeded:
                    stage, grid, wg = on_grid(Xf, Vf, Hf, GRID_LAST_SLACK, config,
                                              f", gate margin {margin:g} m{tag}")
                    build += grid.build_seconds
        if not stage.succeeded:
            return stage, None
        Xs, Vs = grid.scale_out(wg)
        t = np.arange(Xs.shape[1]) * physics.dt
        return None, _finish(base, stages, build, plan, physics, n, track, t, Xs.T,
                             to_command(physics.physics, Vs).T, grid.nodes.ends, grid.nodes.steady_start, warm_data)

    failed: Stage | None = None
    for stage, w, h_top, guess in candidates():
        if not stage.acceptable or (not config.grid and not stage.succeeded):
            failed = stage
            continue
        grid_failed, result = finish(w, h_top, guess)
        if result is not None:
            return result
        failed = grid_failed
    assert failed is not None
    return _failed(base, stages, build, failed)


def _started_at(track, physics: PhysicsConfig, start, yaw: float | None):
    """`track` with its start moved to `start` (3,) NED m facing `yaw` (None: the track's), checked
    inside the fitness flight's bounds."""
    p = np.asarray(start, dtype=float)
    yaw = float(track.start_yaw) if yaw is None else float(yaw)
    lo, hi = fitness_env(physics).bounds(track)
    if p.shape != (3,) or not np.all(np.isfinite(p)) or not math.isfinite(yaw):
        raise ConfigError(f"start must be a finite NED position (3,) and yaw, got {start!r}, {yaw!r}")
    if np.any(p < lo) or np.any(p > hi):
        raise ConfigError(f"start {p.tolist()} lies outside track {track.name!r}'s bounds "
                          f"{lo.tolist()} .. {hi.tolist()}")
    return dataclasses.replace(track, start_position=tuple(float(v) for v in p), start_yaw=yaw)


def _failed(base, stages, build, stage: Stage) -> OptimalResult:
    reason = f"{stage.name}: IPOPT returned {stage.status}"
    return OptimalResult(**base, converged=False, status=stage.status, reason=reason, stages=tuple(stages),
                         build_seconds=build, solve_seconds=sum(s.seconds for s in stages))


def _lap_times(plan: Plan, t_ends: np.ndarray, steady_start_time: float | None, total: float) -> tuple:
    g = plan.n_gates
    laps = [float(t_ends[(i + 1) * g - 1]) for i in range(plan.startup_segments // g)]
    laps = [laps[0]] + [b - a for a, b in zip(laps, laps[1:])] if laps else []
    if steady_start_time is not None:
        laps.append(total - steady_start_time)
    return tuple(laps)


def _finish(base, stages, build, plan, physics, n, track, t, states, commands, ends, steady_start,
            warm_data) -> OptimalResult:
    """The converged result on a uniform grid: lap times, fitness by the env's rule, peaks."""
    dt = float(t[1] - t[0])
    samples = int(round(FITNESS_SECONDS / dt)) + 1
    flight = tile_steady(states[:, 0:3], steady_start, samples)
    lo, hi = fitness_env(physics).bounds(track)
    passes, _ = gate_passes(track, flight, lo, hi)
    total = float(t[-1])
    steady_t = None if steady_start is None else float(t[steady_start])
    laps = _lap_times(plan, t[np.asarray(ends)], steady_t, total)
    speed, acc, tilt_max = peaks(physics.physics, t, states)
    return OptimalResult(**base, converged=True, status=stages[-1].status, reason=None, stages=tuple(stages),
                         build_seconds=build, solve_seconds=sum(s.seconds for s in stages), dt=dt,
                         state_names=state_names(physics.physics, n), t=t, states=states, commands=commands,
                         crossings=np.asarray(ends), steady_start=steady_start, lap_times=laps,
                         steady_lap_time=laps[-1] if steady_start is not None else None, total_time=total,
                         fitness=int(passes.size), peak_speed=speed, peak_acceleration=acc, peak_tilt=tilt_max,
                         warm=warm_data)


def _free_result(base, stages, build, plan, physics, n, X, V, H, intervals, warm_data) -> OptimalResult:
    """A converged free-time result (no grid stage): fitness from the crossing instants."""
    counts = np.asarray(intervals)
    dt_nodes = np.repeat(H, counts)
    t = np.concatenate([[0.0], np.cumsum(dt_nodes)])
    ends = np.cumsum(counts)
    steady = None if plan.steady_from is None else int(ends[plan.steady_from - 1])
    total = float(t[-1])
    crossing_t = list(t[ends])
    if steady is not None:
        lap = total - t[steady]
        extra = t[ends[plan.steady_from:]] - t[steady]
        k = 1
        while t[steady] + k * lap <= FITNESS_SECONDS:
            crossing_t += list(t[steady] + k * lap + extra)
            k += 1
    fitness = int(sum(1 for c in crossing_t if c <= FITNESS_SECONDS + 1e-12))
    laps = _lap_times(plan, t[ends], None if steady is None else float(t[steady]), total)
    speed, acc, tilt_max = peaks(physics.physics, t, X.T)
    return OptimalResult(**base, converged=True, status=stages[-1].status, reason=None, stages=tuple(stages),
                         build_seconds=build, solve_seconds=sum(s.seconds for s in stages), dt=None,
                         state_names=state_names(physics.physics, n), t=t, states=X.T,
                         commands=to_command(physics.physics, V).T, crossings=ends, steady_start=steady,
                         lap_times=laps,
                         steady_lap_time=laps[-1] if steady is not None else None, total_time=total,
                         fitness=fitness, peak_speed=speed, peak_acceleration=acc, peak_tilt=tilt_max,
                         warm=warm_data)
