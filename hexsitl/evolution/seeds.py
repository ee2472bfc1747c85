"""Keyed random streams: every draw of a run derives from (run seed, stream, keys...), never from a shared stream.

This is what makes a resumed run equal to an uninterrupted one: the random numbers used to
breed offspring j of generation g, or to train individual i, do not depend on how far an
earlier process got.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Stream(IntEnum):
    """The independent purposes random numbers serve in a run (the first key of every stream)."""

    INITIAL = 1  #: keys (slot, attempt): a random initial genome
    BREED = 2  #: keys (generation, slot, attempt): tournament and mutation of one offspring
    TRAIN = 3  #: keys (individual id,): the training seed of an individual
    BASELINE = 4  #: keys (replicate,): the training seed of a baseline training
    FRESH = 5  #: keys (replicate,): the fresh seeds of the final retrainings
    REPEAT = 6  #: first key the task's seed, then (repeat,): repeats 1.. of one training


def seed_sequence(run_seed: int, stream: Stream, *keys: int) -> np.random.SeedSequence:
    """The SeedSequence of one keyed stream."""
    return np.random.SeedSequence([int(run_seed), int(stream), *(int(k) for k in keys)])


def rng_for(run_seed: int, stream: Stream, *keys: int) -> np.random.Generator:
    """A fresh numpy Generator (PCG64) for one keyed stream."""
    return np.random.Generator(np.random.PCG64(seed_sequence(run_seed, stream, *keys)))


def derive_seed(run_seed: int, stream: Stream, *keys: int) -> int:
    """An integer seed in [0, 2^31) for one keyed stream (fits every library's seed argument)."""
    state = seed_sequence(run_seed, stream, *keys).generate_state(1, dtype=np.uint32)[0]
    return int(state) & 0x7FFF_FFFF


__all__ = ["Stream", "derive_seed", "rng_for", "seed_sequence"]
