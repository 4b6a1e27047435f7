#!/usr/bin/env bash
# The search policy's reported runs in scene D (seed 1, the validated `ours` preset), as in
# results/README.md's table: tasks 340, neutral 1000, chains 1000, for each segmenter given
# (default: hsv oracle). CHAINS bounds the chains run for now (default 1000; the run folder is the
# full run's, so a later call with a larger CHAINS goes on from where it stopped).
#
#   results/jobs/search_seed1.sh                    # hsv and oracle, everything
#   CHAINS=300 results/jobs/search_seed1.sh hsv     # hsv, chains to 300 first
#   PROTOCOLS="neutral" results/jobs/search_seed1.sh fastsam
#
# Resumable: rerun it. Each run's small files are kept under results/runs/eval/ (keep.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
WORKERS=${WORKERS:-2} CHAINS=${CHAINS:-1000} PROTOCOLS=${PROTOCOLS:-"tasks neutral chains"}
segs=("$@")
[ ${#segs[@]} -gt 0 ] || segs=(hsv oracle)
for seg in "${segs[@]}"; do
  for proto in $PROTOCOLS; do
    case $proto in
      tasks) n=(--episodes 10) ;;
      neutral) n=(--episodes 1000) ;;
      chains) n=(--episodes 1000 --limit "$CHAINS") ;;
      *) echo "unknown protocol $proto; choices: tasks neutral chains" >&2; exit 2 ;;
    esac
    out=runs/eval/$seg-$proto-ours-seed1
    echo "== $(date -u +%FT%TZ) $seg $proto ${n[*]}"
    python -m policy.eval --segmenter "$seg" --search ours --protocol "$proto" "${n[@]}" --seed 1 --scene D \
      --workers "$WORKERS" --out "$out"
    results/jobs/keep.sh "$out"
  done
done
echo "== $(date -u +%FT%TZ) done: ${segs[*]}"
