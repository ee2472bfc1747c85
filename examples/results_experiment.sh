#!/usr/bin/env bash
# The experiment behind docs/lab/results.md: quick-preset evolution on circle and figure8, the
# report of both runs, and the cross-task comparison of both best bodies against the standard
# hexacopter. Every step resumes where a stopped run left off, so rerunning this script after
# a crash, a kill or the end of a session continues the experiment instead of restarting it.
#
#   bash examples/results_experiment.sh [OUTDIR]     # default OUTDIR: runs
#
# Measured on a 2-core machine: about 9 minutes per evolution run and 31 for the comparison
# (docs/lab/results.md).
set -euo pipefail
OUT=${1:-runs}
HEXSITL=${HEXSITL:-hexsitl}
mkdir -p "$OUT"

for task in circle figure8; do
    run="$OUT/quick-$task"
    if [ -f "$run/run.sqlite" ]; then
        "$HEXSITL" evolve --resume "$run" --quiet
    else
        "$HEXSITL" evolve --preset quick --task "$task" --seed 0 --out "$run" --quiet
    fi
done

"$HEXSITL" report "$OUT/quick-circle" "$OUT/quick-figure8" --out "$OUT/reports/evolution" --force

if [ -d "$OUT/compare" ]; then
    "$HEXSITL" compare --resume "$OUT/compare" --quiet
else
    "$HEXSITL" compare --designs "circle-best=$OUT/quick-circle,figure8-best=$OUT/quick-figure8" \
        --tasks circle,slalom,shuttlerun,figure8 --repeats 6 --steps 3500000 --physics paper \
        --out "$OUT/compare" --quiet
fi

for run in "$OUT/quick-circle" "$OUT/quick-figure8"; do
    "$HEXSITL" runs show "$run" --timings
done
