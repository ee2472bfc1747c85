"""Making bodies: the hover-filtered initial population and the offspring of a generation.

Every body is a pure function of (run seed, slot, attempt): initial slot k draws random
genomes from the stream (INITIAL, k, attempt) until one is repairable and hover-feasible;
offspring slot j of generation g draws its tournament and mutation from (BREED, g, j,
attempt) and is redrawn while the mutated genome cannot be repaired.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl import layout
from hexsitl.errors import AirframeError, HoverError
from hexsitl.evolution.config import EvolutionConfig
from hexsitl.evolution.operators import mutate, tournament
from hexsitl.evolution.repair import repair
from hexsitl.evolution.seeds import Stream, rng_for
from hexsitl.evolution.task import to_jsonable
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import random_genome
from hexsitl.models.propellers import get_propeller


@dataclass(frozen=True)
class Body:
    """A new individual before training.

    Attributes:
        genome: (n, 6) repaired canonical genome.
        parent: id of the parent (None for the initial population).
        attempts: draws used (1 = the first draw was accepted).
        mutation: the mutation record (dict) of an offspring, else None.
        repair_moves: the repair moves (dicts).
        feasible: the hover test's verdict.
        hover: the hover test's result as JSON-ready data.
    """

    genome: np.ndarray
    parent: int | None
    attempts: int
    mutation: dict | None
    repair_moves: tuple
    feasible: bool
    hover: dict


def hover_check(airframe: Airframe, hover_fn, mode: str) -> tuple[bool, dict]:
    """(feasible, JSON result) of the hover test; a HoverError counts as infeasible."""
    try:
        result = hover_fn(airframe, mode=mode)
    except HoverError as exc:
        return False, {"feasible": False, "mode": mode, "error": str(exc)}
    to_dict = getattr(result, "to_dict", None)
    data = to_dict() if callable(to_dict) else {}
    data = to_jsonable(data)
    feasible = bool(result.feasible)
    data["feasible"] = feasible
    return feasible, data


#: the copy of init around:AIRFRAME's airframe kept in the run folder


def init_genome(config: EvolutionConfig, run_dir=None) -> np.ndarray | None:
    """The genome (n, 6) that init around:AIRFRAME starts from, else None.

    With `run_dir`, the run's own copy (RUN/init.toml, written by start_run) is read when it
    exists, so a resume does not depend on the original file.

    Raises:
        ConfigError: its arm count or propeller differs from the run's.
    """
    name = config.init_airframe
    if name is None:
        return None
    from pathlib import Path

    from hexsitl.errors import ConfigError

    copy = None if run_dir is None else Path(run_dir) / layout.INIT_AIRFRAME
    airframe = Airframe.load(copy if copy is not None and copy.is_file() else name)
    if airframe.genome.shape[0] != config.n_arms:
        raise ConfigError(f"init {config.init}: the airframe has {airframe.genome.shape[0]} arms, "
                          f"the run n_arms = {config.n_arms}")
    if airframe.propeller.name != config.propeller:
        raise ConfigError(f"init {config.init}: the airframe's propeller is {airframe.propeller.name!r}, "
                          f"the run's {config.propeller!r}")
    return np.array(airframe.genome, dtype=float)


def _initial_candidate(config: EvolutionConfig, rng: np.random.Generator, start) -> tuple[np.ndarray, list]:
    """A random genome, or `start` after config.init_mutations one-gene mutations (and their records)."""
    if start is None:
        return random_genome(rng, config.n_arms), []
    g, changes = np.array(start, dtype=float), []
    for _ in range(config.init_mutations):
        g, m = mutate(g, rng, config.mutation_sigma)
        changes.append(m.to_dict())
    return g, changes


def draw_initial(config: EvolutionConfig, slot: int, hover_fn, start=None) -> Body:
    """Initial individual `slot`: candidates, repaired, until one passes the hover test.

    A candidate is a uniformly random genome (init "random", the paper), or with init
    around:AIRFRAME the airframe's genome `start` after `config.init_mutations` one-gene
    mutations (their records are the Body's mutation, as {"mutations": [...]}).

    Raises:
        HoverError: no feasible body within config.max_redraws draws.
    """
    diameter = get_propeller(config.propeller).diameter
    for attempt in range(config.max_redraws):
        rng = rng_for(config.seed, Stream.INITIAL, slot, attempt)
        candidate, changes = _initial_candidate(config, rng, start)
        fixed = repair(candidate, diameter, config.repair_max_moves)
        if fixed is None:
            continue
        airframe = Airframe.from_genome(fixed.genome, config.propeller)
        feasible, hover = hover_check(airframe, hover_fn, config.hover_mode)
        if feasible:
            return Body(np.array(fixed.genome), None, attempt + 1,
                        {"mutations": changes} if start is not None else None,
                        tuple(m.to_dict() for m in fixed.moves), True, hover)
    what = "random body" if start is None else f"mutant of {config.init_airframe}"
    raise HoverError(f"no hover-feasible {what} among {config.max_redraws} draws for "
                     f"initial slot {slot} (raise max_redraws or change hover_mode)")


def breed(config: EvolutionConfig, generation: int, slot: int, parent_ids, parent_genomes,
          parent_fitness, hover_fn, parent_secondary=None) -> Body:
    """Offspring `slot` of `generation`: tournament, one-gene mutation, repair, hover test.

    Args:
        parent_ids: (mu,) ids of the parent population.
        parent_genomes: (mu, n, 6) their genomes.
        parent_fitness: (mu,) their fitness.
        parent_secondary: (mu,) their tie-break scores (None: ties go to the first drawn).
    Raises:
        AirframeError: no repairable mutation within config.max_redraws draws.
    """
    ids = np.asarray(parent_ids)
    genomes = np.asarray(parent_genomes, dtype=float)
    diameter = get_propeller(config.propeller).diameter
    for attempt in range(config.max_redraws):
        rng = rng_for(config.seed, Stream.BREED, generation, slot, attempt)
        winner = tournament(parent_fitness, rng, config.tournament_size, parent_secondary)
        child, mutation = mutate(genomes[winner], rng, config.mutation_sigma)
        fixed = repair(child, diameter, config.repair_max_moves)
        if fixed is None:
            continue
        try:
            airframe = Airframe.from_genome(fixed.genome, config.propeller)
        except AirframeError:  # pragma: no cover - repair keeps genomes in range
            continue
        feasible, hover = hover_check(airframe, hover_fn, config.hover_mode)
        return Body(np.array(fixed.genome), int(ids[winner]), attempt + 1, mutation.to_dict(),
                    tuple(m.to_dict() for m in fixed.moves), feasible, hover)
    raise AirframeError(f"generation {generation} offspring {slot}: no repairable mutation "
                        f"among {config.max_redraws} draws")


def individual_id(config: EvolutionConfig, generation: int, slot: int) -> int:
    """The id of slot `slot` of `generation`: 0..mu-1 initially, then lambda per generation."""
    if generation == 0:
        return slot
    return config.mu + (generation - 1) * config.lambda_ + slot


__all__ = ["Body", "breed", "draw_initial", "hover_check", "individual_id", "init_genome"]
