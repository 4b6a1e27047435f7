"""policy: the search-based policy and everything that evaluates a policy.

Library: ``base`` (the Policy interface and typed failure kinds), ``factory`` (make_env /
make_policy), ``config`` (search presets), ``index`` (the mask index), ``similarity``,
``search_policy``, ``protocols``, ``run_config``, ``summary``, ``media``; the commands
``python -m policy.eval`` and ``python -m policy.validate``. Tools (``policy.tools``): report,
compare, sweep and the benchmarks. See the README's "The search policy".
"""
