#!/usr/bin/env bash
# Issue 25: the search policy under every visual shift and layout, one segmenter row after another,
# scene D, seed 1, search `ours`: neutral 100 per shift, tasks 3 per task on jpeg, motion_blur and
# noise (the shifts that hurt masks most in results/shifts/masks.json, fixed here). Each
# segmenter's finished runs are kept (keep.sh) before the next starts, and the report then covers
# every row after each one.
#
#   results/jobs/shift_runs.sh                          # every row, in this order
#   results/jobs/shift_runs.sh fastsam:weights=sim_rand # one
#
# Resumable: rerun it (a kept run resumes on the same data build; restore.sh puts them back).
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
WORKERS=${WORKERS:-2}
ALL=(hsv oracle grounded grounded:weights=sim_rand fastsam fastsam:weights=sim_rand)
TASKS_SHIFTS=jpeg,motion_blur,noise
segs=("$@")
[ ${#segs[@]} -gt 0 ] || segs=("${ALL[@]}")
for seg in "${segs[@]}"; do
  echo "== $(date -u +%FT%TZ) shift runs: $seg"
  python -m policy.tools.shift_runs --segmenters "$seg" --tasks-shifts "$TASKS_SHIFTS" --search ours --seed 1 \
    --workers "$WORKERS"
  results/jobs/keep.sh runs/shifts/*
  # shift_runs' own report covers the row it ran: write the one over every row after each
  python -m policy.tools.shift_runs --segmenters "$(IFS=,; echo "${ALL[*]}")" --tasks-shifts "$TASKS_SHIFTS" \
    --search ours --seed 1 --report-only
done
echo "== $(date -u +%FT%TZ) done: ${segs[*]}"
