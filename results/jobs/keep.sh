#!/usr/bin/env bash
# keep.sh RUN...: copy each run folder's small files (its config and summary, its episodes gzipped;
# a training run's report, history and curve) from runs/... to results/runs/... (the same path under
# results/), so that a lost machine loses no finished episode. restore.sh puts them back, and a
# rerun of the same command resumes from them: policy.eval resumes from episodes.jsonl, and refuses
# a folder whose config (the data set's content included) does not match its command. A training
# run's weights are not kept: a finished recipe is retrained, bit for bit, from its command.
set -euo pipefail
cd "$(dirname "$0")/../.."
for src in "$@"; do
  case $src in runs/*) ;; *) echo "keep.sh: $src is not under runs/" >&2; exit 2;; esac
  dst=results/$src
  mkdir -p "$dst"
  for f in config.json summary.json summary.md report.json history.json curve.png; do
    if [ -f "$src/$f" ]; then cp "$src/$f" "$dst/.$f.tmp" && mv "$dst/.$f.tmp" "$dst/$f"; fi
  done
  if [ -f "$src/episodes.jsonl" ]; then
    gzip -9 -n -c "$src/episodes.jsonl" > "$dst/.episodes.jsonl.gz.tmp" && mv "$dst/.episodes.jsonl.gz.tmp" "$dst/episodes.jsonl.gz"
  fi
done
