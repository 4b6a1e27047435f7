#!/usr/bin/env bash
# Issue 25's reports from the kept shift runs, running nothing: the policy section of results/shifts.md
# from today's data build (runs/shifts_e5d0140a, made by shift_runs.sh), and results/shifts_691e493f.md
# from the earlier build's runs (runs/shifts: hsv, oracle and grounded; 691e493f cannot be rebuilt,
# results/README.md), which no run of today's build is paired with. restore.sh puts the kept runs back
# under runs/ first on a new machine.
#
#   results/jobs/shifts_report.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
ARGS=(--segmenters hsv,oracle,grounded,grounded:weights=sim_rand,fastsam,fastsam:weights=sim_rand
      --tasks-shifts jpeg,motion_blur,noise --search ours --seed 1 --report-only)
python -m policy.tools.shift_runs "${ARGS[@]}" --runs runs/shifts --out results/shifts_691e493f.md
python -m policy.tools.shift_runs "${ARGS[@]}" --runs runs/shifts_e5d0140a --out results/shifts.md
