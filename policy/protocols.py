"""The evaluation protocols, in a live scene (default D, zero-shot): which episodes a run holds, and one rollout.

- ``tasks``   (the paper's setting 1): each of the 34 tasks x N rollouts, each reset to the first
              frame of a demonstration of that task in the live scene, wherever the data set holds
              it (for D the validation/ split; for a held-out training scene, training/, whose
              windows of that scene are then not searched).
- ``neutral`` (the paper's setting 2): N single instructions; robot at the neutral pose, the scene
              from a symbolic start state; task = the first task of CALVIN-style chain k.
- ``chains``  (CALVIN's long-horizon protocol): N chains of 5 instructions, no reset between
              subtasks; a failure ends the chain.

Instructions come from the held-out test instruction set (lang/data/test.json), one phrasing per
subtask drawn with the episode's seed; the router, not the task name, tells the policy what to do.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

LIVE_SCENE = "D"  # the default live scene: the unseen one (sim.defaults.TEST_SCENE)
TIMING_FIELDS = ("seconds", "search_ms")  # of an episode row: wall times, which differ between runs of one episode
SPLITS = ("validation", "training")


@dataclass(frozen=True)
class Episode:
    id: int
    tasks: tuple[str, ...]
    instructions: tuple[str, ...]
    reset: dict = field(default_factory=dict, hash=False)  # env reset options (a stored or symbolic state)
    seed: int = 0
    source: str = ""  # where the start state came from (a validation window, a symbolic state)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["reset"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.reset.items()}
        return d


def _rng(*parts) -> np.random.Generator:
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def scene_name(scene) -> str:
    """The name of a scene given by name, $SIM_SCENE_PATH name or .json path (sim's scene loader). A
    .json path's folder joins $SIM_SCENE_PATH (of this process and the workers it starts), so that the
    name resolves wherever the run looks it up; the file must be named after its scene."""
    import os

    from sim.scene_spec import load_scene

    spec = load_scene(scene)
    path = Path(str(scene))
    if path.suffix == ".json":
        if path.stem != spec.name:
            raise ValueError(f"scene file {path} holds scene {spec.name!r}: name the file {spec.name}.json")
        folders = [f for f in os.environ.get("SIM_SCENE_PATH", "").split(os.pathsep) if f]
        folder = str(path.resolve().parent)
        if folder not in folders:
            os.environ["SIM_SCENE_PATH"] = os.pathsep.join([folder, *folders])
        found = load_scene(spec.name).source
        if Path(found).resolve() != path.resolve():
            raise ValueError(f"scene {spec.name!r} of {path} is shadowed by {found}")
    return spec.name


def live_windows(data_root, scene: str, task: str | None = None) -> list[tuple[str, Any]]:
    """(split, window) of every demonstration in ``scene`` (of ``task``), in the data set's splits."""
    from pathlib import Path

    from sim.dataset import CalvinSplit

    out = []
    for split in SPLITS:
        if (Path(data_root) / split / "lang_annotations").is_dir():
            out += [(split, w) for w in CalvinSplit(Path(data_root) / split).windows_for(task, scene)]
    return out


# ----------------------------------------------------------------------------------------- protocols
@dataclass(frozen=True)
class Protocol:
    """One evaluation protocol: which episodes a run of N holds, in which order they run, what they
    read and what a report shows of them. Registered by name (``register_protocol``); eval, compare
    and the reports read these fields instead of comparing protocol names.

    name              its name (``--protocol``)
    default_episodes  N when a run gives none
    subtasks          instructions per episode (1: success is the metric; more: also the average
                      number completed in a row and the rate of each length)
    per_task          N counts rollouts per task (the tasks protocol): a run holds N x tasks episodes,
                      ids task-major (``task * N + rollout``), played rollout by rollout
    splits            the data-set splits its start states read (the tasks protocol starts from the
                      live scene's demonstrations), beside the policy's own
    title             its heading in reports, e.g. "tasks" or "chains"
    unit              what one of N is in a table heading ("rollouts per task", "episodes", "chains")
    make              (protocol, n, seed, data_root, instructions, tasks, scene) -> [Episode]
    """

    name: str
    default_episodes: int
    make: Any = field(repr=False, compare=False)
    subtasks: int = 1
    per_task: bool = False
    splits: tuple[str, ...] = ()
    title: str = ""
    unit: str = "episodes"

    @property
    def chained(self) -> bool:
        """Whether an episode is a chain of subtasks (its report shows lengths, not only success)."""
        return self.subtasks > 1

    def planned(self, n: int, tasks=None) -> int:
        """How many episodes a run of ``n`` holds."""
        if self.per_task:
            from sim.tasks import TASKS

            return n * len(tasks or TASKS)
        return n

    def run_order(self, n: int):
        """The order a run plays its episodes in, as a sort key on them: a per-task protocol goes rollout
        by rollout, so that a run stopped early holds as many rollouts of every task; the others go by id.
        The order changes no episode, only which are done first."""
        if self.per_task:
            return lambda e: (e.id % n, e.id // n)
        return lambda e: e.id

    def subset_ids(self, n: int, k: int, tasks=None) -> set[int]:
        """The ids of the episodes a run of ``n`` shares with every other run of the protocol and seed:
        the first ``k`` rollouts of each task (per task) or the first ``k`` episodes."""
        if k > n:
            raise ValueError(f"{n} {self.unit}, fewer than the subset's {k}")
        if self.per_task:
            from sim.tasks import TASKS

            return {t * n + j for t in range(len(tasks or TASKS)) for j in range(k)}
        return set(range(k))

    def episodes(self, n: int, seed: int, data_root, instructions: dict[str, list[str]], tasks=None,
                 scene: str = LIVE_SCENE) -> list[Episode]:
        if n < 1:
            raise ValueError(f"episodes must be >= 1, got {n}")
        return self.make(self, n, seed, data_root, instructions, tasks, scene_name(scene))


def _phrase(instructions: dict[str, list[str]], task: str, rng: np.random.Generator) -> str:
    return str(rng.choice(instructions[task]))


def _task_episodes(protocol: Protocol, n, seed, data_root, instructions, tasks, scene) -> list[Episode]:
    """Each task x ``n`` rollouts, each from a demonstration of that task in the live scene."""
    import sys

    from sim.dataset import CalvinSplit
    from sim.tasks import TASKS

    out: list[Episode] = []
    splits: dict[str, CalvinSplit] = {}
    for task in tasks or TASKS:
        wins = live_windows(data_root, scene, task)
        if not wins:
            raise ValueError(f"the data set {data_root} has no scene-{scene} demonstration of {task!r} to start "
                             "from; build it with recordings of every task in that scene, or leave the task out "
                             "with --tasks (the others)")
        if len(wins) < n:
            print(f"warning: {task} has {len(wins)} scene-{scene} demonstrations for {n} "
                  "rollouts: start states repeat (build a data set with more of them)", file=sys.stderr)
        rng = _rng(seed, protocol.name, task) if scene == LIVE_SCENE else _rng(seed, protocol.name, task, scene)
        order = rng.permutation(len(wins))
        for k in range(n):  # n demonstrations; with fewer than n, each is reused in turn
            split, w = wins[int(order[k % len(wins)])]
            sp = splits.get(split) or splits.setdefault(split, CalvinSplit(f"{data_root}/{split}"))
            f = sp.frame(w.start, ("robot_obs", "scene_obs"))
            out.append(Episode(len(out), (task,), (_phrase(instructions, task, rng),),
                               {"robot_obs": f["robot_obs"], "scene_obs": f["scene_obs"]}, seed,
                               f"{split} frame {w.start}"))
    return out


def _chain_episodes(protocol: Protocol, n, seed, data_root, instructions, tasks, scene) -> list[Episode]:
    """``n`` CALVIN-style chains from symbolic start states, cut to the protocol's ``subtasks``."""
    from sim.chains import chains

    out: list[Episode] = []
    for c in chains(n=n, seed=seed):
        rng = _rng(seed, protocol.name, c.index)
        ts = tuple(c.tasks[:protocol.subtasks])
        out.append(Episode(len(out), ts, tuple(_phrase(instructions, t, rng) for t in ts),
                           {"symbolic": c.state_index}, seed * 100_003 + c.index,
                           f"symbolic state {c.state_index} ({c.state_name})"))
    return out


_PROTOCOLS: dict[str, Protocol] = {}


def register_protocol(protocol: Protocol, *, replace: bool = False) -> Protocol:
    """Make ``protocol`` runnable by name (``policy.eval --protocol NAME``, experiment files, compare)."""
    if not protocol.name or not protocol.name.replace("_", "").isalnum():
        raise ValueError(f"protocol name {protocol.name!r} must be letters, digits and underscores")
    if protocol.name in _PROTOCOLS and not replace:
        raise ValueError(f"protocol {protocol.name!r} is already registered; pass replace=True")
    _PROTOCOLS[protocol.name] = protocol
    return protocol


def unregister_protocol(name: str) -> None:
    """Forget ``name`` (tests that register a toy protocol)."""
    _PROTOCOLS.pop(name, None)


def list_protocols() -> list[str]:
    """The registered protocol names, in registration order."""
    return list(_PROTOCOLS)


def get_protocol(name: str) -> Protocol:
    """The protocol registered as ``name``; an unknown name is a ValueError listing the choices."""
    if name not in _PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; choose one of: {', '.join(_PROTOCOLS)}")
    return _PROTOCOLS[name]


register_protocol(Protocol("tasks", 10, _task_episodes, per_task=True, splits=("training", "validation"),
                           title="tasks", unit="rollouts per task"))
register_protocol(Protocol("neutral", 1000, _chain_episodes, title="neutral", unit="episodes"))
register_protocol(Protocol("chains", 1000, _chain_episodes, subtasks=5, title="chains", unit="chains"))

#: the built-in protocols' names and default sizes (list_protocols() has every registered one)
PROTOCOLS = ("tasks", "neutral", "chains")
DEFAULT_EPISODES = {name: _PROTOCOLS[name].default_episodes for name in PROTOCOLS}  # tasks: per task


def check_protocol(name: str) -> str:
    return get_protocol(name).name


def run_order(protocol: str, n: int):
    """``get_protocol(protocol).run_order(n)``."""
    return get_protocol(protocol).run_order(n)


def episodes(protocol: str, n: int, seed: int, data_root, test_instructions: dict[str, list[str]],
             tasks: tuple[str, ...] | None = None, scene: str = LIVE_SCENE) -> list[Episode]:
    """The episodes of a run, deterministic in (protocol, n, seed, scene); ``tasks`` filters a per-task
    protocol. ``test_instructions`` gives the phrasings drawn (held-out ones for reported runs)."""
    return get_protocol(protocol).episodes(n, seed, data_root, test_instructions, tasks, scene)

# ----------------------------------------------------------------------------------------- rollout
@dataclass
class Rollout:
    """What one episode did; ``completed`` counts subtasks done in a row."""

    id: int
    tasks: list[str]
    instructions: list[str]
    routed: list[str]
    completed: int = 0
    steps: list[int] = field(default_factory=list)
    failure: str | None = None
    failure_kind: str | None = None  # a policy.base.FailureKind value
    seconds: float = 0.0
    searches: int = 0
    switches: int = 0
    relative_steps: int = 0
    search_ms: list[float] = field(default_factory=list)  # wall time of each search (a learned policy: none)

    @property
    def success(self) -> bool:
        return self.completed >= 1

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["success"] = self.success
        return d


def run_episode(env, policy, ep: Episode, routes: dict[str, str], max_steps: int, recorder=None) -> Rollout:
    """Roll one episode out: reset, then per subtask route, and let the policy (a policy.base.Policy)
    act until the task is done, the policy gives up or the steps run out."""
    from policy.base import FailureKind as K
    from policy.base import NoDemonstration

    t0 = time.perf_counter()
    out = Rollout(ep.id, list(ep.tasks), list(ep.instructions), [routes[i] for i in ep.instructions])
    obs, info = env.reset(seed=ep.seed, options={**ep.reset, "task": ep.tasks[0]})
    if recorder is not None:
        recorder(obs)
    traces = []
    for j, (task, instruction) in enumerate(zip(ep.tasks, ep.instructions)):
        if j > 0:
            env.start_task(task)
        routed = routes[instruction]
        if routed == "unknown":
            out.failure = f"instruction {instruction!r} not understood (routed to unknown)"
            out.failure_kind = K.ROUTING.value
            break

        def kind(k, routed=routed, task=task) -> str:  # a misrouted subtask fails by routing
            return K.ROUTING.value if routed != task else k.value

        wrong = f" (routed to {routed})" if routed != task else ""
        try:
            policy.reset(routed, obs, instruction)
        except NoDemonstration as e:  # nothing in the data set to follow: this subtask fails, the run goes on
            out.failure = f"subtask {j + 1} ({task}){wrong}: {e}"
            out.failure_kind = kind(K.NO_DEMONSTRATION)
            out.steps.append(0)
            break
        done = False
        for step in range(max_steps):
            action, mode = policy.act(obs)
            try:
                obs, reward, terminated, _, info = env.step({"mode": mode, "action": action})
            except ValueError as e:  # an action the robot refuses (e.g. outside the workspace)
                out.failure = f"subtask {j + 1} ({task}): invalid action at step {step + 1}: {e}"
                out.failure_kind = kind(K.INVALID_ACTION)
                break
            if recorder is not None:
                recorder(obs)
            if info.get("failure"):
                out.failure = f"subtask {j + 1} ({task}): {info['failure']} at step {step + 1}"
                out.failure_kind = kind(K.PHYSICS)
                break
            if reward > 0:
                done = True
                out.steps.append(step + 1)
                break
            if getattr(policy, "gave_up", None):
                out.failure = f"subtask {j + 1} ({task}){wrong}: {policy.gave_up} at step {step + 1}"
                out.failure_kind = kind(K.GAVE_UP)
                break
        s = policy.stats()  # a policy counts what it has: a learned one does not search
        out.searches += s.get("searches", 0)
        out.switches += s.get("switches", 0)
        out.relative_steps += s.get("relative_steps", 0)
        out.search_ms += list(getattr(policy, "search_ms", ()))
        traces.append(policy.trace)
        if not done:
            if out.failure is None:
                out.failure = f"subtask {j + 1} ({task}){wrong}: not done in {max_steps} steps"
                out.failure_kind = kind(K.TIMEOUT)
            out.steps.append(max_steps if out.failure.endswith("steps") else len(policy.trace))
            break
        out.completed += 1
    out.seconds = time.perf_counter() - t0
    out.traces = traces  # type: ignore[attr-defined]  (kept out of as_dict: large)
    return out
