#!/usr/bin/env bash
# Issue 23: the search policy in calvin_env's scene D, zero-shot, seed 1, the validated `ours`
# preset: tasks 3 per task over the 33 tasks calvin_env's D can start (no demonstration there
# starts lift_pink_block_slider: its pink block is deeper than the shelf), neutral 200, chains 100;
# oracle, then hsv with thresholds fitted on calvin_env's A-C frames.
#
#   pip install -e ".[calvin]" && pip install --no-deps -e ../shared/third_party/calvin_env
#   python -m sim.demos.collect --env calvin --out data/calvin_env --segmentation  # built first when missing
#     (--segmentation stores each frame's part ids: the oracle's index reads them instead of rendering
#     every frame again in calvin_env: 408 windows in 82 s on 2 workers, against about 6 min per task
#     on one core when rendered again)
#   results/jobs/calvin_d.sh                   # both segmenters
#   results/jobs/calvin_d.sh oracle            # one
#   PROTOCOLS=tasks:3 results/jobs/calvin_d.sh grounded
#                                              # a learned segmenter (trained on the look-alike's renders), tasks only
#
# PROTOCOLS: the protocols and sizes, PROTOCOL:N (default "tasks:3 neutral:200 chains:100").
# Then writes results/calvin.md (policy.tools.calvin_report). Resumable: rerun it. Each run's small files are kept under results/runs/calvin/ (keep.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
WORKERS=${WORKERS:-2} PROTOCOLS=${PROTOCOLS:-"tasks:3 neutral:200 chains:100"}
TASKS=$(python -c "from sim.tasks import TASKS; print(','.join(t for t in TASKS if t != 'lift_pink_block_slider'))")
# summary.json is written last: without it the data set is partial and collect resumes it
[ -f data/calvin_env/summary.json ] || python -m sim.demos.collect --env calvin --out data/calvin_env --segmentation --workers "$WORKERS"
segs=("$@")
[ ${#segs[@]} -gt 0 ] || segs=(oracle hsv)
for seg in "${segs[@]}"; do
  case $seg in
    oracle) spec=oracle ;;
    hsv) spec=hsv:params=segmenters/hsv_params_calvin.json ;;
    grounded|fastsam) spec=$seg ;;
    *) echo "unknown segmenter $seg; choices: oracle hsv grounded fastsam" >&2; exit 2 ;;
  esac
  for p in $PROTOCOLS; do
    proto=${p%:*} n=${p#*:} extra=()
    case $proto in tasks|neutral|chains) ;; *) echo "unknown protocol $proto in PROTOCOLS; choices: tasks neutral chains" >&2; exit 2 ;; esac
    [ "$proto" = tasks ] && extra=(--tasks "$TASKS")
    out=runs/calvin/$seg-$proto-ours-seed1
    echo "== $(date -u +%FT%TZ) calvin_env D: $seg $proto $n"
    python -m policy.eval --env calvin --segmenter "$spec" --search ours --protocol "$proto" --episodes "$n" \
      "${extra[@]}" --seed 1 --scene D --workers "$WORKERS" --out "$out"
    results/jobs/keep.sh "$out"
  done
done
python -m policy.tools.calvin_report
echo "== $(date -u +%FT%TZ) done: ${segs[*]}"
