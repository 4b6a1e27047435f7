#!/usr/bin/env bash
# keep.sh RUN...: copy each run folder's small files (its config, episodes and summary; a training
# run's report, history and curve) from runs/... to results/runs/... (the same path under results/),
# so that a lost machine loses no finished episode. To put them back on a new machine:
#
#   mkdir -p runs && cp -rn results/runs/. runs/
#
# and a rerun of the same command resumes from them (policy.eval resumes from episodes.jsonl and
# refuses a folder whose config does not match its command; train_lcbc's report says a run is done,
# but its weights are not kept here: a finished training is rerun from its recipe, bit for bit).
set -euo pipefail
cd "$(dirname "$0")/../.."
for src in "$@"; do
  case $src in runs/*) ;; *) echo "keep.sh: $src is not under runs/" >&2; exit 2;; esac
  dst=results/$src
  mkdir -p "$dst"
  for f in config.json episodes.jsonl summary.json summary.md report.json history.json curve.png; do
    if [ -f "$src/$f" ]; then cp "$src/$f" "$dst/.$f.tmp" && mv "$dst/.$f.tmp" "$dst/$f"; fi
  done
done
