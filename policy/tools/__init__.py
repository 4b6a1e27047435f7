"""The policy package's tools: programs that benchmark, compare, report and sweep, beside the
library (the Policy interface, the search policy, the mask index, the protocols, eval and the
validation protocol).

    python -m policy.tools.report RUN ...          # runs side by side, per-task charts
    python -m policy.tools.compare RUN ...         # segmenters on one shared subset
    python -m policy.tools.sweep                   # the search preset's fields on the validation protocol
    python -m policy.tools.bench_search            # one search's cost
    python -m policy.tools.bench_rollout           # control steps per second
"""
