"""The paper's analysis metrics as pure functions over arrays: morphology and learning dynamics."""

from hexsitl.metrics.learning import (
    PAPER_WINDOW,
    LearningDynamics,
    convergence_index,
    learning_dynamics,
    smooth,
)
from hexsitl.metrics.morphology import (
    GENOME_HIGH,
    GENOME_LOW,
    distance_matrix,
    diversity,
    edit_distance,
    normalise_genome,
    novelty,
)

__all__ = [
    "GENOME_HIGH",
    "GENOME_LOW",
    "PAPER_WINDOW",
    "LearningDynamics",
    "convergence_index",
    "distance_matrix",
    "diversity",
    "edit_distance",
    "learning_dynamics",
    "normalise_genome",
    "novelty",
    "smooth",
]
