#!/usr/bin/env bash
# restore.sh: put the runs keep.sh kept (results/runs/...) back under runs/, on a new machine. A file
# already in runs/ is left as it is (a run there may hold more episodes than the kept copy).
set -euo pipefail
cd "$(dirname "$0")/../.."
[ -d results/runs ] || { echo "restore.sh: nothing kept (no results/runs)"; exit 0; }
find results/runs -type f | while read -r f; do
  rel=${f#results/}
  case $rel in
    */episodes.jsonl.gz) dst=${rel%.gz}; [ -e "$dst" ] || { mkdir -p "$(dirname "$dst")"; gunzip -c "$f" > "$dst.tmp" && mv "$dst.tmp" "$dst"; } ;;
    *) [ -e "$rel" ] || { mkdir -p "$(dirname "$rel")"; cp "$f" "$rel"; } ;;
  esac
done
echo "restored under runs/: $(find results/runs -name 'config.json' | wc -l) run folders"
