"""Demonstrations: the scripted experts and everything that records, replays and reports them.

    python -m sim.demos.collect --out data/calvin_like          # the default data set (also: sim-collect)
    python -m sim.demos.expert_report                           # how good the experts are, and do they replay

``experts`` plans each task's waypoints (with ``clearance`` and ``reach`` checks), ``play``
records play sessions, ``collect`` writes data sets in CALVIN's layout, ``replay`` replays a
recorded window. The library (environments, scenes, oracle, the data-set reader) is ``sim``.
"""
