#!/usr/bin/env bash
# Issue 25: the search policy under every visual shift and layout, one segmenter row after another,
# scene D, seed 1, search `ours`: neutral 100 per shift, tasks 3 per task on jpeg, motion_blur and
# noise (the shifts that hurt masks most in results/shifts/masks.json, fixed here). Each
# segmenter's finished runs are kept (keep.sh) before the next starts, and the report then covers
# every row after each one.
#
#   results/jobs/shift_runs.sh                          # every row, in ORDER
#   results/jobs/shift_runs.sh fastsam:weights=sim_rand # one
#
# Resumable: rerun it (a kept run resumes on the same data build; restore.sh puts them back).
# RUNS (default runs/shifts) and OUT (default results/shifts.md) name the run folders and the report:
# shift_runs refuses runs made on another data build, so a new build gets folders of its own, e.g.
#   RUNS=runs/shifts_e5d0140a OUT=results/shifts_e5d0140a.md results/jobs/shift_runs.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
WORKERS=${WORKERS:-2} RUNS=${RUNS:-runs/shifts} OUT=${OUT:-results/shifts.md}
# The report's columns, in this order; ORDER, the order they run in: the rows no build has yet first
# (hsv before them, as every row is also set against hsv), oracle's and grounded's last
ALL=(hsv oracle grounded grounded:weights=sim_rand fastsam fastsam:weights=sim_rand)
ORDER=(hsv fastsam grounded:weights=sim_rand fastsam:weights=sim_rand grounded oracle)
TASKS_SHIFTS=jpeg,motion_blur,noise
segs=("$@")
[ ${#segs[@]} -gt 0 ] || segs=("${ORDER[@]}")
for seg in "${segs[@]}"; do
  echo "== $(date -u +%FT%TZ) shift runs: $seg"
  python -m policy.tools.shift_runs --segmenters "$seg" --tasks-shifts "$TASKS_SHIFTS" --search ours --seed 1 \
    --workers "$WORKERS" --runs "$RUNS" --out "$OUT"
  results/jobs/keep.sh "$RUNS"/*
  # shift_runs' own report covers the row it ran: write the one over every row after each
  python -m policy.tools.shift_runs --segmenters "$(IFS=,; echo "${ALL[*]}")" --tasks-shifts "$TASKS_SHIFTS" \
    --search ours --seed 1 --runs "$RUNS" --out "$OUT" --report-only
done
echo "== $(date -u +%FT%TZ) done: ${segs[*]}"
