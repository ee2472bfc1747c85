"""The file names inside hexsitl's folders: an evolution run, a comparison, a report, a training folder.

Every module that writes or reads one of these folders names its files from here, so a folder's
layout is written down once. An evolution run folder (`hexsitl evolve`)::

    RUN/run.sqlite       the run store (every individual, training, generation)
    RUN/config.toml      the EvolutionConfig (fixed on resume)
    RUN/track.toml       the track, copied in (the run resumes without the original)
    RUN/baseline.toml    the baseline body, copied in
    RUN/init.toml        the start body of init around:AIRFRAME, copied in

A comparison folder (`hexsitl compare`) holds compare.toml and one run store per task under
tasks/<task>/ (each with its own config.toml and track.toml), and its report under report/.
A training folder (`hexsitl train`, `hexsitl runs best`) is described in
`hexsitl.learning.artifacts`, which names its files from here too; one selected from a run
also holds evolution.json (where it came from).
"""

from __future__ import annotations

# ---- evolution run folder ------------------------------------------------------------------
#: the run store (SQLite)
RUN_STORE = "run.sqlite"
#: the run's EvolutionConfig; a comparison task's store has one too
RUN_CONFIG = "config.toml"
#: the track the run trains on, copied into the folder
TRACK = "track.toml"
#: the baseline body, copied into the folder
BASELINE = "baseline.toml"
#: the start body of init around:AIRFRAME, copied into the folder
INIT_AIRFRAME = "init.toml"

# ---- comparison folder ---------------------------------------------------------------------
#: the CompareConfig
COMPARE_CONFIG = "compare.toml"
#: the folder holding one run folder per task
TASKS = "tasks"
#: the comparison's table, as CSV and as JSON (in its report folder)
COMPARE_CSV = "comparison.csv"
COMPARE_JSON = "comparison.json"

# ---- report folder (of a run or of a comparison) -------------------------------------------
#: the report folder's default name inside a comparison folder
REPORT_DIR = "report"
REPORT_HTML = "index.html"
#: every figure's data, machine-readable
REPORT_DATA = "report.json"
VERDICTS_FIGURE = "verdicts.png"

# ---- training folder -----------------------------------------------------------------------
MODEL = "model.zip"
NORMALISATION = "normalisation.npz"
#: the TrainConfig
TRAIN_CONFIG = "config.toml"
#: the trained body
AIRFRAME = "airframe.toml"
EPISODES = "episodes.csv"
SUMMARY = "summary.json"
#: where a training folder selected from a run came from (`hexsitl runs best`)
EVOLUTION_ORIGIN = "evolution.json"

__all__ = ["AIRFRAME", "BASELINE", "COMPARE_CONFIG", "COMPARE_CSV", "COMPARE_JSON", "EPISODES",
           "EVOLUTION_ORIGIN", "INIT_AIRFRAME", "MODEL", "NORMALISATION", "REPORT_DATA", "REPORT_DIR",
           "REPORT_HTML", "RUN_CONFIG", "RUN_STORE", "SUMMARY", "TASKS", "TRACK", "TRAIN_CONFIG",
           "VERDICTS_FIGURE"]
