#!/usr/bin/env bash
# Issue 20: the chosen LCBC recipe trained on A, B, C and shipped, then its reported runs in scene D
# on seed 1 with the same protocols and episodes as the search policy's (search_seed1.sh).
#
#   results/jobs/lcbc_final.sh mixtures=5          # CONFIG: the recipe chosen on fold C (lcbc_validation.md)
#   THREADS=2 results/jobs/lcbc_final.sh ...       # alone on the machine
#
# 15000 steps: the candidates' 10000 on A,B (279 windows) scaled by the data, 421 windows, fixed
# before any D run. The weights ship as policy/weights/lcbc.pt (+ .json report, .png curve).
# Resumable: rerun it with the same CONFIG. Once policy/weights/lcbc.pt is in the repository it is evaluated, not
# retrained (RETRAIN=1 trains again). PROTOCOLS (default "tasks neutral chains") picks the D runs. Small files are kept under results/runs/ (keep.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
[ $# -eq 1 ] || { echo "usage: $0 CONFIG (the chosen candidate's LCBCConfig options, without steps)" >&2; exit 2; }
THREADS=${THREADS:-1} WORKERS=${WORKERS:-2} CHAINS=${CHAINS:-300}
d=runs/lcbc/final
if [ -f policy/weights/lcbc.pt ] && [ -z "${RETRAIN:-}" ]; then
  # the weights ship in the repository: a new machine evaluates them rather than training again (RETRAIN=1 does)
  echo "== $(date -u +%FT%TZ) shipped weights policy/weights/lcbc.pt ($(python -c 'import json; r = json.load(open("policy/weights/lcbc.json")); print(r["command"])'))"
else
  echo "== $(date -u +%FT%TZ) train A,B,C: $1,steps=15000"
  python -m policy.tools.train_lcbc --scenes A,B,C --config "$1,steps=15000" --out "$d" --threads "$THREADS" \
    --ship policy/weights/lcbc.pt
  results/jobs/keep.sh "$d"
fi
declare -A size=([tasks]=10 [neutral]=1000 [chains]=1000)
for proto in ${PROTOCOLS:-tasks neutral chains}; do
  [ -n "${size[$proto]:-}" ] || { echo "unknown protocol $proto; choices: tasks neutral chains" >&2; exit 2; }
  n=${size[$proto]} extra=()
  [ "$proto" = tasks ] && extra=(--videos 2)
  [ "$proto" = chains ] && extra=(--limit "$CHAINS")
  out=runs/eval/lcbc-$proto-seed1
  echo "== $(date -u +%FT%TZ) D: lcbc $proto $n ${extra[*]}"
  python -m policy.eval --policy lcbc --protocol "$proto" --episodes "$n" "${extra[@]}" --seed 1 --scene D \
    --workers "$WORKERS" --out "$out"
  results/jobs/keep.sh "$out"
done
echo "== $(date -u +%FT%TZ) done"
