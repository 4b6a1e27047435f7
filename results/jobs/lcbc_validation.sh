#!/usr/bin/env bash
# Issue 20: the learned baseline's candidates on validation fold C (train on A,B; C held out),
# seed 0 (development), train phrasings: 10k training steps each, then the tasks protocol (3 per
# task) and neutral (100) in scene C. Nothing here looks at scene D.
#
#   results/jobs/lcbc_validation.sh                  # every candidate, in order
#   results/jobs/lcbc_validation.sh gmm5_chunk1      # one
#   THREADS=2 WORKERS=2 results/jobs/lcbc_validation.sh   # on an idle machine
#
# Resumable: rerun it; train_lcbc resumes from its checkpoint and policy.eval from episodes.jsonl.
# Each finished step's small files are kept under results/runs/lcbc/val/<name>/ (keep.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
THREADS=${THREADS:-1} WORKERS=${WORKERS:-1}
declare -A CFG=(
  [default]="steps=10000"
  [gmm5]="steps=10000,mixtures=5"
  [gmm5_static96]="steps=10000,mixtures=5,static_size=96"
  [gmm5_chunk1]="steps=10000,mixtures=5,chunk=1"
)
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(default gmm5 gmm5_static96 gmm5_chunk1)
for name in "${names[@]}"; do
  [ -n "${CFG[$name]+x}" ] || { echo "unknown candidate $name; choices: ${!CFG[*]}" >&2; exit 2; }
  d=runs/lcbc/val/$name
  echo "== $(date -u +%FT%TZ) $name: train (${CFG[$name]})"
  python -m policy.tools.train_lcbc --fold C --config "${CFG[$name]}" --out "$d" --threads "$THREADS"
  results/jobs/keep.sh "$d"
  for p in tasks:3 neutral:100; do
    proto=${p%:*} n=${p#*:}
    echo "== $(date -u +%FT%TZ) $name: $proto $n in C"
    python -m policy.eval --policy lcbc --weights "$d/weights.pt" --scene C --instructions train \
      --protocol "$proto" --episodes "$n" --seed 0 --workers "$WORKERS" --out "$d/C-$proto"
    results/jobs/keep.sh "$d/C-$proto"
  done
done
echo "== $(date -u +%FT%TZ) done: ${names[*]}"
