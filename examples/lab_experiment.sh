#!/usr/bin/env bash
# The lab-scale experiment behind docs/lab/results.md ("Lab preset"): the lab preset on circle and
# figure8 (different run seeds), both starting around the standard hexacopter with warm-start
# inheritance, and the report of both. Optional step circle-cold: the circle run with the same
# seed and inheritance off (1 generation, no fresh seeds: the search alone), for a cold vs warm
# search on equal terms (not run for docs/lab/results.md for lack of time; see there). Every step resumes where a stopped run left off: rerun the
# script after a crash, a kill or the end of a session and it continues.
#
#   bash examples/lab_experiment.sh [OUTDIR] [STEP...]     # default OUTDIR: runs-lab
#
# STEP: any of circle figure8 circle-cold report (default: circle figure8 report).
set -euo pipefail
OUT=${1:-runs-lab}
shift || true
STEPS=${*:-circle figure8 report}
HEXSITL=${HEXSITL:-hexsitl}
mkdir -p "$OUT"

evolve() {  # evolve RUN ARGS...: start RUN, or resume it when it exists
    local run=$1
    shift
    if [ -f "$run/run.sqlite" ]; then
        "$HEXSITL" evolve --resume "$run" --quiet
    else
        "$HEXSITL" evolve --preset lab "$@" --out "$run" --quiet
    fi
    "$HEXSITL" runs show "$run" --json > "$run.summary.json"
}

for step in $STEPS; do
    case $step in
        circle) evolve "$OUT/lab-circle" --task circle --seed 1 --physics paper --init around:hexacopter --inherit ;;
        figure8) evolve "$OUT/lab-figure8" --task figure8 --seed 2 --physics paper --init around:hexacopter --inherit ;;
        circle-cold) evolve "$OUT/lab-circle-cold" --task circle --seed 1 --physics paper --init around:hexacopter \
            --no-inherit --generations 1 --fresh-seeds 0 ;;
        report)
            runs=()
            for r in lab-circle lab-figure8 lab-circle-cold; do [ -f "$OUT/$r/run.sqlite" ] && runs+=("$OUT/$r"); done
            "$HEXSITL" report "${runs[@]}" --out "$OUT/reports" --force ;;
        *) echo "unknown step $step" >&2; exit 2 ;;
    esac
done
