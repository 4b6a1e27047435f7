"""The settings of one evaluation, typed and frozen: ``EvalConfig``, built from argv, a file or Python.

    cfg = EvalConfig(segmenter="hsv", search="ours", protocol="neutral", episodes=100, seed=1)
    cfg = EvalConfig.from_argv(["--segmenter", "hsv", "--protocol", "neutral"])
    cfg = EvalConfig.from_dict({"segmenter": "hsv", "protocol": "neutral"})   # a TOML table, a JSON object
    run = cfg.resolve()        # validated once: a ValueError names the bad value and the valid choices
    policy.runner.run_eval(cfg)

``resolve`` parses every spec once (the policy's options, the segmenter and the search preset through
its kind in ``policy.policies``, the protocol, the shift, the scenes) and returns a ``ResolvedEval``
holding the parsed parts; the runner and its workers use those and never parse a spec again. What a
run folder records is ``ResolvedEval.run_config`` (``policy.run_config.RunConfig``: the settings
that decide its episodes); the rest of an EvalConfig (workers, executor, videos, the folder) says
how a run is made, not what it is.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from sim.defaults import CALVIN_DATA, DEFAULT_DATA, STEP_LIMIT, TEST_SCENE

INSTRUCTION_SETS = ("test", "train")  # held-out phrasings (reported runs), train phrasings (validation runs)
ROUTINGS = ("router", "task")  # lang's router, or the true task name (the authors' code)
DEFAULT_WORKERS = min(2, os.cpu_count() or 1)


class ConfigError(ValueError):
    """A bad setting: the message names the value and the valid choices."""


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation: a policy and its options, a protocol in a live scene, and how the run is made.

    The policy's options are fields too (``segmenter``, ``search``, ``search_scenes`` for the search
    policy; ``weights``, ``execution`` for lcbc); an option of another policy set off its default is
    refused by ``resolve``."""

    policy: str = "search"
    segmenter: str = "hsv"
    search: str = "paper"
    weights: str | None = None
    execution: str = "ensemble"
    protocol: str = "tasks"
    episodes: int | None = None  # rollouts per task (per-task protocols) or episodes; None: the protocol's default
    tasks: tuple[str, ...] | None = None  # a per-task protocol's subset of tasks
    limit: int | None = None  # stop once the run holds its first K episodes in run order
    max_steps: int = STEP_LIMIT
    seed: int = 0
    scene: str = TEST_SCENE
    search_scenes: tuple[str, ...] | None = None
    search_live_scene: bool = False
    instructions: str = "test"
    routing: str = "router"
    env: str = "calvin-like"
    shift: str = "clean"
    data: str | None = None  # None: the env's default data set
    build_data: bool = False
    out: str | None = None  # None: runs/eval/<who>-<protocol>-<how>-seed<seed>[...]
    workers: int = DEFAULT_WORKERS
    executor: str = "local"
    address: str | None = None
    videos: int = 0

    def __post_init__(self) -> None:
        for name in ("tasks", "search_scenes"):
            v = getattr(self, name)
            if isinstance(v, str):
                v = [x.strip() for x in v.split(",") if x.strip()]
            if v is not None and not isinstance(v, tuple):
                object.__setattr__(self, name, tuple(v))

    # ------------------------------------------------------------------------------------ building
    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "config") -> "EvalConfig":
        """From a mapping of field names (``-`` or ``_``) to values; an unknown key or a value of the
        wrong type is a ConfigError naming it and the valid keys."""
        known = {f.name: f for f in fields(cls)}
        out: dict[str, Any] = {}
        for key, value in d.items():
            name = key.replace("-", "_")
            if name not in known:
                raise ConfigError(f"{where}: unknown setting {key!r}; valid: {', '.join(known)}")
            out[name] = _coerce(name, value, known[name].default, where)
        return cls(**out)

    @classmethod
    def from_argv(cls, argv=None) -> "EvalConfig":
        """From ``python -m policy.eval`` arguments (argparse exits 2 on a malformed command line)."""
        from policy.eval import parse_args

        ns = vars(parse_args(argv))
        return cls(**{f.name: ns[f.name] for f in fields(cls) if f.name in ns})

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("tasks", "search_scenes"):
            if d[name] is not None:
                d[name] = list(d[name])
        return d

    def as_argv(self) -> list[str]:
        """The ``python -m policy.eval`` arguments of this config: its fields off their defaults, and always
        the policy's own options, the protocol and the workers; ``from_argv(cfg.as_argv()) == cfg``."""
        from policy.policies import get_policy_kind

        try:
            always = {"protocol", "workers", *get_policy_kind(self.policy).options}
        except ValueError:  # an unknown policy: resolve() says so
            always = {"protocol", "workers"}
        out: list[str] = []
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None or (v == f.default and f.name not in always):
                continue
            flag = "--" + ("search-live-scene" if f.name == "search_live_scene" else f.name.replace("_", "-"))
            if isinstance(v, bool):
                out.append(flag)
            elif isinstance(v, tuple):
                out += [flag, ",".join(v)]
            else:
                out += [flag, str(v)]
        return out

    def command(self) -> str:
        import shlex

        return "python -m policy.eval " + shlex.join(self.as_argv())

    def with_(self, **changes: Any) -> "EvalConfig":
        """A copy with ``changes`` (field names)."""
        return replace(self, **changes)

    def resolve(self) -> "ResolvedEval":
        """Validate every setting once and parse every spec once (see the module's docstring)."""
        return _resolve(self)


@dataclass(frozen=True)
class ResolvedEval:
    """An EvalConfig checked and parsed: what the runner and its workers use."""

    cfg: EvalConfig
    setup: Any  # policy.policies.base.PolicySetup
    protocol: Any  # policy.protocols.Protocol
    scene: str  # the live scene's name
    search_scenes: tuple[str, ...] | None
    shift: Any  # sim.shift_spec.Shift
    data: Path
    episodes: int  # N of the protocol
    out: Path
    run_config: Any = field(default=None)  # policy.run_config.RunConfig (without the data set's identity)

    @property
    def learned(self) -> bool:
        from policy.policies import get_policy_kind

        return get_policy_kind(self.cfg.policy).learned

    def read_splits(self) -> tuple[str, ...]:
        """The data set's splits this run reads: the policy's own and its protocol's start states'."""
        want = set(self.setup.own_splits) | set(self.protocol.splits)
        return tuple(s for s in ("training", "validation") if s in want)


# ------------------------------------------------------------------------------------ validation
def _coerce(name: str, value: Any, default: Any, where: str) -> Any:
    if value is None:
        return None
    if name in ("tasks", "search_scenes"):
        if isinstance(value, str):
            return tuple(x.strip() for x in value.split(",") if x.strip())
        if isinstance(value, (list, tuple)) and all(isinstance(x, str) for x in value):
            return tuple(value)
        raise ConfigError(f"{where}: {name} must be a list of names or a comma-separated string, got {value!r}")
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        from sim.specs import parse_bool

        try:
            return parse_bool(value, name)
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from None
    if name in ("episodes", "limit", "max_steps", "seed", "workers", "videos"):
        if isinstance(value, bool) or not isinstance(value, int):
            try:
                return int(str(value), 10)
            except ValueError:
                raise ConfigError(f"{where}: {name} must be a whole number, got {value!r}") from None
        return value
    if not isinstance(value, str):
        raise ConfigError(f"{where}: {name} must be a string, got {value!r}")
    return value


def _resolve(cfg: EvalConfig) -> ResolvedEval:
    from policy.policies import get_policy_kind, list_policies
    from policy.protocols import get_protocol, scene_name
    from policy.run_config import RunConfig

    try:
        kind = get_policy_kind(cfg.policy)
        protocol = get_protocol(cfg.protocol)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    defaults = EvalConfig()
    for name in _policy_options() - set(kind.options):
        if getattr(cfg, name) != getattr(defaults, name):
            owners = [p for p in list_policies() if name in get_policy_kind(p).options]
            raise ConfigError(f"--{name.replace('_', '-')} applies to --policy {' or '.join(owners)} only, "
                              f"not {cfg.policy}")
    for name in ("max_steps", "workers"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(cfg, name)}")
    for name, low in (("episodes", 1), ("limit", 1), ("videos", 0)):
        v = getattr(cfg, name)
        if v is not None and v < low:
            raise ConfigError(f"--{name} must be >= {low}, got {v}")
    if cfg.instructions not in INSTRUCTION_SETS:
        raise ConfigError(f"--instructions {cfg.instructions!r}: choose one of {', '.join(INSTRUCTION_SETS)}")
    if cfg.routing not in ROUTINGS:
        raise ConfigError(f"--routing {cfg.routing!r}: choose one of {', '.join(ROUTINGS)}")
    try:
        from sim.executor import check_executor

        check_executor(cfg.executor, cfg.address)
        from policy.factory import check_env

        check_env(cfg.env)
        if cfg.env == "calvin":
            from sim.calvin import calvin_missing, check_scene

            why = calvin_missing()
            if why:
                raise ValueError(f"--env calvin: {why}")
            check_scene(cfg.scene)
            if cfg.shift != "clean":
                raise ValueError("--env calvin: visual shifts apply to the look-alike only")
        setup = kind.parse(cfg)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    tasks = None
    if cfg.tasks:
        from sim.tasks import TASKS

        if not protocol.per_task:
            raise ConfigError(f"--tasks applies to a per-task protocol (tasks), not {cfg.protocol}")
        tasks = cfg.tasks
        bad = [t for t in tasks if t not in TASKS]
        if bad:
            raise ConfigError(f"unknown task(s) {bad}; choose from: {', '.join(TASKS)}")
    try:
        scene = scene_name(cfg.scene)
    except (ValueError, FileNotFoundError) as e:
        raise ConfigError(f"--scene: {e}") from None
    search_scenes = None
    if cfg.search_scenes is not None:
        try:
            search_scenes = tuple(sorted({scene_name(x) if x.endswith(".json") else x for x in cfg.search_scenes}))
        except (ValueError, FileNotFoundError) as e:
            raise ConfigError(f"--search-scenes: {e}") from None
        if not search_scenes:
            raise ConfigError("--search-scenes is empty; give scenes such as A,B")
        try:
            setup.check_search_scenes(search_scenes)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        if scene in search_scenes and not cfg.search_live_scene:
            raise ConfigError(f"--search-scenes {','.join(search_scenes)} includes the live scene {scene}: searching "
                              "its windows is not zero-shot (pass --search-live-scene for an ablation)")
    try:
        from sim.shift_spec import load_shift

        shift = load_shift(cfg.shift)
    except ValueError as e:
        raise ConfigError(f"--shift: {e}") from None
    data = Path(cfg.data or (CALVIN_DATA if cfg.env == "calvin" else DEFAULT_DATA))
    _check_data(cfg, data)
    try:
        setup.check_live_scene(scene, cfg.search_live_scene)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    n = cfg.episodes or protocol.default_episodes
    from policy.run_folder import default_out

    who, how = setup.folder_parts()
    out = Path(cfg.out or default_out(who, cfg.protocol, how, cfg.seed, scene, search_scenes, shift.label, cfg.env))
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a run folder; give a folder (new, or a run to resume)")
    run_config = RunConfig(**setup.record(), protocol=cfg.protocol, episodes_arg=n, tasks=tasks or None,
                           max_steps=cfg.max_steps, seed=cfg.seed, routing=cfg.routing,
                           data=str(data.resolve()), scene=scene, search_scenes=search_scenes,
                           search_live_scene=cfg.search_live_scene, instructions=cfg.instructions,
                           shift=None if shift.clean else shift.identity(), policy=cfg.policy, env=cfg.env)
    return ResolvedEval(cfg, setup, protocol, scene, search_scenes, shift, data, n, out, run_config)


def _policy_options() -> set[str]:
    from policy.policies import get_policy_kind, list_policies

    return {name for p in list_policies() for name in get_policy_kind(p).options}


def _check_data(cfg: EvalConfig, data: Path) -> None:
    """The data set named must exist (the default one is built by the runner) and match the env."""
    if cfg.env == "calvin" and not (data / "training").is_dir():
        raise ConfigError(f"--data {data}: no data set recorded in calvin_env there. Record one with python -m "
                          f"sim.demos.collect --env calvin --out {data} (real CALVIN data: give its task_ABC_D folder)")
    default = data.resolve() == Path(DEFAULT_DATA).resolve()
    if not default and not cfg.build_data and not (data.is_dir() and any(data.iterdir())):
        raise ConfigError(f"--data {data}: no data set there. Build one with python -m sim.demos.collect --out {data} "
                          f"(or pass --build-data to build the default preset there); the default data set is "
                          f"{DEFAULT_DATA}")
    if (data / "training").is_dir():
        from sim.dataset import dataset_env

        recorded = dataset_env(data / "training")
        if recorded != cfg.env:
            raise ConfigError(f"--data {data} was recorded in {recorded} but --env is {cfg.env}: the search would "
                              f"copy another simulator's actions (record one with python -m sim.demos.collect --env "
                              f"{cfg.env})")
