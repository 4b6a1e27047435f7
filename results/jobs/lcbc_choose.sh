#!/usr/bin/env bash
# Issue 20: the LCBC candidates on fold C side by side, paired (tasks 3 per task, neutral 100 in
# scene C, seed 0, train phrasings), from the folders lcbc_validation.sh wrote (or restored from
# results/runs/lcbc/val/ with keep.sh's note). Nothing here looks at scene D.
#
#   results/jobs/lcbc_choose.sh [OUT]      # default OUT: results/policy/lcbc_validation.md
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
out=${1:-results/policy/lcbc_validation.md}
args=()
for name in default gmm5 gmm5_static96 gmm5_chunk1; do
  for proto in tasks neutral; do
    d=runs/lcbc/val/$name/C-$proto
    if [ -f "$d/episodes.jsonl" ]; then args+=("$name=$d"); else echo "lcbc_choose: $d is missing (not run yet)" >&2; fi
  done
done
python -m policy.tools.compare "${args[@]}" --subset tasks=3,neutral=100 --out "$out"
