"""The simulator's tools: ``python -m sim.tools.demo`` (both views of every scene as PNGs) and
``python -m sim.tools.bench`` (control steps per second and what each part costs)."""
