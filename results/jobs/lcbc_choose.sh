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
# The choice: most successes over both protocols' episodes pooled (202 in fold C); a tie goes to
# the candidate listed first above (the simpler one). Appended to OUT, from compare's JSON.
python - "${out%.md}.json" "$out" <<'PY'
import json, sys
runs = json.load(open(sys.argv[1]))["runs"]
order = ["default", "gmm5", "gmm5_static96", "gmm5_chunk1"]
won = {}
for r in runs:
    w = won.setdefault(r["segmenter"], [0, 0])
    w[0] += round(r["success_rate"] * r["episodes"]); w[1] += r["episodes"]
best = max(won, key=lambda k: (won[k][0], -order.index(k)))
lines = ["", "## The choice", "",
         "Rule: the most successes over both protocols' episodes pooled; a tie goes to the simpler "
         "candidate (listed first in results/jobs/lcbc_choose.sh).", "",
         "| candidate | successes / episodes (tasks + neutral) |", "|---|---|"]
lines += [f"| {k} | {won[k][0]} / {won[k][1]} |" for k in order if k in won]
lines += ["", f"Chosen: **{best}**, the recipe results/jobs/lcbc_final.sh trains on A, B, C."]
open(sys.argv[2], "a").write("\n".join(lines) + "\n")
print(f"lcbc_choose: chosen {best}")
PY
