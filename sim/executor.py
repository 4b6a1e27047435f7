"""Run independent jobs in parallel: local processes (the default) or Ray, behind one function.

    for result in parallel_map(fn, jobs, workers=4, executor="ray", address="auto"):
        write(result)                      # results come back to this process: one writer

``fn`` and ``initializer`` must be importable module-level functions. Those of a module run as
``python -m pkg.mod`` live in ``__main__``: they are sent as ``pkg.mod``'s own, so that a Ray
worker's initializer and ``fn`` share that module's state (pickled by value, each would carry its
own copy of the module's globals and the initializer's work would be lost). Each worker (a spawned
process, or a Ray actor holding one CPU) calls ``initializer(*initargs)`` once, then ``fn(job)``
for the jobs it is handed; so per-job results must not depend on which worker ran them or in
what order, which is what makes the two executors give the same results.

- ``local``: ``multiprocessing`` with the ``spawn`` start method; ``workers=1`` runs in this
  process, without a pool.
- ``ray``: ``workers`` actors on a local Ray started here (``address=None``) or on a running
  cluster (``address="auto"`` or ``"ray://host:10001"``). Every node must have this package
  installed and see the same data paths (a shared file system); see README, "Running on a Ray
  cluster". Ray is imported only when asked for.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

EXECUTORS = ("local", "ray")


def check_executor(name: str, address: str | None = None) -> None:
    """A clear error for an unknown executor, an address without Ray, or Ray not installed."""
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; choose one of: {', '.join(EXECUTORS)}")
    if address and name != "ray":
        raise ValueError(f"--address {address!r} needs --executor ray")
    if name == "ray":
        try:
            import ray  # noqa: F401
        except ImportError as e:
            raise ValueError('--executor ray needs Ray: pip install "ray>=2.9" '
                             '(or the extra: pip install -e ".[ray]")') from e


def _noop(*_: Any) -> None:
    return None


def importable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` itself, or, for a function of the module run as ``python -m pkg.mod`` (``__main__``), the
    same function of ``pkg.mod`` imported by name, so that workers pickle it by reference."""
    if getattr(fn, "__module__", None) != "__main__":
        return fn
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    name = getattr(spec, "name", None)
    if not name or name == "__main__":  # a script run by path: there is no module to import it from
        return fn
    found = getattr(importlib.import_module(name), fn.__qualname__, None)
    return found if callable(found) else fn


def parallel_map(fn: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int = 1, executor: str = "local",
                 address: str | None = None, initializer: Callable[..., None] | None = None,
                 initargs: Iterable[Any] = (), ordered: bool = False) -> Iterator[Any]:
    """``fn(job)`` for every job, on ``workers`` workers; results in job order when ``ordered``,
    else as they finish. A generator: results stream back while the others still run."""
    check_executor(executor, address)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = list(jobs)
    fn = importable(fn)
    initializer = importable(initializer or _noop)
    initargs = tuple(initargs)
    if not jobs:
        return
    if executor == "ray":
        yield from _ray_map(fn, jobs, workers, address, initializer, initargs, ordered)
        return
    if workers == 1 or len(jobs) == 1:
        initializer(*initargs)
        for job in jobs:
            yield fn(job)
        return
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(min(workers, len(jobs)), initializer, initargs) as pool:
        yield from (pool.imap if ordered else pool.imap_unordered)(fn, jobs, chunksize=1)


class _RayWorker:
    """One Ray actor: the initializer once, then jobs."""

    def __init__(self, initializer, initargs) -> None:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        initializer(*initargs)

    def run(self, fn, job):
        return fn(job)


def _ray_map(fn, jobs, workers, address, initializer, initargs, ordered) -> Iterator[Any]:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no phoning home
    import logging

    import ray
    from ray.util import ActorPool

    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = dict(include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False,
                                      runtime_env={"env_vars": {"OMP_NUM_THREADS": "1",
                                                                "RAY_USAGE_STATS_ENABLED": "0"}})
        if address:
            ray.init(address=address, **kwargs)
        else:  # a local Ray with as many CPUs as workers
            ray.init(num_cpus=workers, **kwargs)
    actors = []
    try:
        Worker = ray.remote(num_cpus=1)(_RayWorker)
        actors = [Worker.remote(initializer, initargs) for _ in range(min(workers, len(jobs)))]
        pool = ActorPool(actors)
        submit = lambda actor, job: actor.run.remote(fn, job)  # noqa: E731
        yield from (pool.map if ordered else pool.map_unordered)(submit, jobs)
    finally:
        for a in actors:
            ray.kill(a)
        if started:
            ray.shutdown()
