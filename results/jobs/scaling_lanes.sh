#!/usr/bin/env bash
# Issue 21 on a bare machine, in two lanes so that neither core idles: the data sets 1x .. SIZES'
# largest are built first (both cores), then for each size in LANES one lane runs its search runs
# (hsv and oracle, presets ours and paper; one core) while the other trains the learned baseline on
# it and evaluates it (one core, an hour's training per size); kept (keep.sh) after each lane, then
# results/scaling.md over every size.
#
#   results/jobs/scaling_lanes.sh            # SIZES=1,2,4 LANES=4: what 4x still needs
#   SIZES=1,2 LANES="1 2" results/jobs/scaling_lanes.sh
#
# Resumable: a kept run resumes (restore.sh puts it back); a training that was cut off starts again
# (its checkpoint is in runs/, which a new machine does not have), so start a lane's training only
# with its hour ahead.
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
SIZES=${SIZES:-1,2,4} LANES=${LANES:-4}
mkdir -p runs/logs
python -m sim.demos.collect --out data/calvin_like --workers 2   # the default 1x, as policy.eval builds it
python -m policy.tools.scaling --sizes "$SIZES" --build --workers 2
for k in $LANES; do
  echo "== $(date -u +%FT%TZ) lanes: ${k}x"
  python -m policy.tools.scaling --sizes "$k" --run --workers 1 --out "runs/scaling_search_x$k.md" \
    > "runs/logs/scaling_search_x$k.log" 2>&1 &
  search=$!
  python -m policy.tools.scaling --sizes "$k" --run --lcbc --segmenters '' --workers 1 --out "runs/scaling_lcbc_x$k.md" \
    > "runs/logs/scaling_lcbc_x$k.log" 2>&1 &
  lcbc=$!
  rc=0; wait $search || rc=$?; wait $lcbc || rc=$?
  results/jobs/keep.sh runs/scaling/x"$k"/*
  [ $rc -eq 0 ] || { echo "lanes ${k}x: a lane failed (rc $rc): see runs/logs/scaling_*_x$k.log"; exit $rc; }
done
python -m policy.tools.scaling --sizes "$SIZES" --lcbc --report-only
echo "== $(date -u +%FT%TZ) done"
