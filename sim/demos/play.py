"""Play: continuous recordings in which scripted experts do one task after another.

As in CALVIN, a recording is continuous (no reset between tasks) and each successful task is an
annotated window inside it, from the frame where its expert starts to the frame where the expert
has finished and come to rest (the oracle judged the task done at some frame in between). Tasks
with preconditions are reached the way play reaches them: a place or stack window starts where a
lift left the block in the hand, and an unstack follows a lift and a stack. A start state is
drawn (rejection sampling) so that the focus task, or its lead-in, can be done from it. A failed
task ends the recording at the end of the last successful window, so every kept frame belongs
to a demonstration the oracle accepted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim import oracle
from sim.demos import experts
from sim import state as S
from sim.start_states import random_scene_obs
from sim.tasks import TASKS
from sim.world import DeskWorld, PhysicsBlowUp
from sim.defaults import BLOCK_COLORS

HOLDING_TASKS = ("place_in_slider", "place_in_drawer", "stack_block")
MAX_TASK_STEPS = 320
PLAN_DRAWS = 20


@dataclass
class Frame:
    robot_obs: np.ndarray
    scene_obs: np.ndarray
    gripper_action: float  # the gripper command sent at this frame
    rgb_static: np.ndarray | None = None
    rgb_gripper: np.ndarray | None = None
    depth_static: np.ndarray | None = None
    depth_gripper: np.ndarray | None = None
    seg_static: np.ndarray | None = None  # ground-truth part ids (sim.parts), from the same render
    seg_gripper: np.ndarray | None = None


@dataclass
class Window:
    task: str
    start: int  # frame index in the recording, inclusive
    end: int  # the frame after the expert's last action, inclusive


@dataclass
class Recording:
    scene: str
    frames: list[Frame] = field(default_factory=list)
    windows: list[Window] = field(default_factory=list)
    attempts: list[tuple[str, bool, str]] = field(default_factory=list)  # (task, success, why not)


class Recorder:
    """Captures a frame before every action (and one at the end), optionally with images."""

    def __init__(self, world: DeskWorld, render: bool = True, depth: bool = False, segmentation: bool = False) -> None:
        self.world, self.render, self.depth, self.segmentation = world, render, depth, segmentation
        self.frames: list[Frame] = []

    def capture(self, gripper_action: float) -> None:
        w = self.world
        f = Frame(w.robot_obs(), w.scene_obs(), float(gripper_action))
        if self.render:
            st = w.render_static(depth=self.depth, segmentation=self.segmentation)
            gr = w.render_gripper(depth=self.depth, segmentation=self.segmentation)
            f.rgb_static, f.rgb_gripper = st["rgb"], gr["rgb"]
            if self.depth:
                f.depth_static, f.depth_gripper = st["depth"], gr["depth"]
            if self.segmentation:
                f.seg_static, f.seg_gripper = st["seg"], gr["seg"]
        self.frames.append(f)


def planner_of(world):
    """The experts for this world: ours, or those a world brings (sim.demos.calvin_world.CalvinWorld)."""
    return getattr(world, "planner", experts)


def judge_of(world):
    """The task oracle for this world: ours (sim.oracle), or the world's own (CALVIN's for CalvinWorld)."""
    return getattr(world, "judge", oracle.is_success)


def run_task(world: DeskWorld, task: str, rng: np.random.Generator, recorder: Recorder | None,
             style: experts.Style | None = None) -> tuple[bool | None, int | None, str]:
    """Run ``task``'s expert from the current state.

    Returns (success, index of the first frame where it is done, reason): success is None when the
    expert finds the task infeasible here (nothing was done).
    """
    planner, judge = planner_of(world), judge_of(world)
    for _ in range(PLAN_DRAWS):  # plans are randomised (distances, yaws): a few draws before giving up
        plan = planner.plan(task, world, rng)
        if plan is not None and planner.plan_reachable(world, plan):
            break
    else:
        return None, None, "infeasible"
    style = style or experts.Style.sample(rng)
    start = world.snapshot()
    first = len(recorder.frames) if recorder else 0
    done_at: list[int] = []

    def check() -> None:
        if not done_at and judge(task, start, world.snapshot()):
            done_at.append(first + ex.steps)  # the frame after this many actions

    ex = experts.Executor(world, style, rng, before_step=(lambda a: recorder.capture(a[6])) if recorder else None,
                          after_step=check, max_steps=MAX_TASK_STEPS)
    try:
        ex.run(plan)
    except experts.StepLimit as e:
        return False, None, str(e)
    except PhysicsBlowUp as e:
        return False, None, f"physics blow-up: {e}"
    if not done_at:
        st = world.snapshot()
        touching = {c: sorted(v) for c, v in st.contacts.items()}
        return False, None, f"oracle: not done (joints {np.round(st.scene_obs[:6], 3).tolist()}, contacts {touching})"
    return True, done_at[0], ""


PLAY_SURFACE_WEIGHTS = {"table": 0.55, "slider_left": 0.15, "slider_right": 0.15, "drawer": 0.15}


def random_start(world: DeskWorld, rng: np.random.Generator, surface_weights: dict[str, float] | None = None) -> None:
    """A random scene with the robot near the neutral pose (moved there by unrecorded steps).

    Blocks go on the table more often than in CALVIN's uniform reset, so that tasks needing two
    blocks on the table (stack) are reachable in play.
    """
    weights = surface_weights or PLAY_SURFACE_WEIGHTS
    scene_obs = (world.random_scene_obs(rng, weights) if hasattr(world, "random_scene_obs")
                 else random_scene_obs(world.scene, rng, weights))
    world.set_state(world.neutral_robot_obs, scene_obs)
    tcp = world.robot_obs()[S.TCP_POS]
    target = tcp + rng.uniform([-0.08, -0.06, -0.04], [0.08, 0.06, 0.06])
    yaw = float(rng.uniform(np.pi / 2 - 0.5, np.pi / 2 + 0.5))
    for _ in range(20):  # there and at rest
        world.step(np.array([*target, np.pi, 0.0, yaw, 1.0]), "absolute")


# Tasks that need a block in the hand (or a stack) are reached through the tasks that lead
# there, recorded in the same recording as CALVIN's play does: lift, then place or stack.
LEAD_INS: dict[str, tuple[str, ...]] = {
    "place_in_slider": ("lift",),
    "place_in_drawer": ("lift",),
    "stack_block": ("lift",),
    "unstack_block": ("lift", "stack_block"),
}
START_TRIES = 200


def _feasible(task: str, world: DeskWorld, rng: np.random.Generator) -> bool:
    planner = planner_of(world)
    plan = planner.plan(task, world, np.random.default_rng(rng.integers(2**31)))
    return plan is not None and planner.plan_reachable(world, plan)


def _feasible_lifts(world: DeskWorld, rng: np.random.Generator) -> list[str]:
    return [t for t in TASKS if t.startswith("lift_") and _feasible(t, world, rng)]


def _start_ok(focus: str, world: DeskWorld, rng: np.random.Generator) -> bool:
    """Whether the focus (or the first task leading to it) can be done from this start state."""
    lead = LEAD_INS.get(focus)
    if lead is None:
        return _feasible(focus, world, rng)
    state = world.snapshot()
    if not planner_of(world).start_ok(focus, world, state):
        return False
    if focus in ("stack_block", "unstack_block"):  # a block to lift and another on the table to stack on
        on_table = [c for c in BLOCK_COLORS if state.contacts[c] == {"table"}]
        return len(on_table) >= 2 and any(_feasible(f"lift_{c}_block_table", world, rng) for c in on_table)
    return bool(planner_of(world).lead_in_lifts(focus, _feasible_lifts(world, rng), world))


def _surface_weights(focus: str) -> dict[str, float]:
    """Where random starts put blocks: mostly where the focus task needs one."""
    if focus.startswith("lift_") and focus.endswith("_drawer"):
        return {"table": 0.2, "slider_left": 0.05, "slider_right": 0.05, "drawer": 0.7}
    if focus.startswith("lift_") and focus.endswith("_slider"):
        return {"table": 0.2, "slider_left": 0.4, "slider_right": 0.4, "drawer": 0.0}
    return PLAY_SURFACE_WEIGHTS


def start_for(focus: str, world: DeskWorld, rng: np.random.Generator) -> bool:
    """Draw random starts until one suits ``focus`` (rejection sampling); False if none did."""
    for _ in range(START_TRIES):
        random_start(world, rng, _surface_weights(focus))
        if _start_ok(focus, world, rng):
            return True
    return False


def random_feasible_task(world: DeskWorld, rng: np.random.Generator) -> str | None:
    for task in rng.permutation(TASKS):
        if _feasible(str(task), world, rng):
            return str(task)
    return None


def record_session(world: DeskWorld, rng: np.random.Generator, focus: str, extra_tasks: int = 1,
                   render: bool = True, depth: bool = False, segmentation: bool = False) -> Recording:
    """One continuous recording built around ``focus``: a start state drawn so the focus can be
    reached, the tasks that lead into it (a lift before a place), the focus, then ``extra_tasks``
    random feasible tasks. It stops at the first failed task and keeps the frames up to the end of
    the last successful window."""
    rec = Recording(scene=world.scene.name)
    if not start_for(focus, world, rng):
        rec.attempts.append((focus, False, f"no start state in {START_TRIES} draws"))
        return rec
    recorder = Recorder(world, render=render, depth=depth, segmentation=segmentation)
    queue: list[str] = [*LEAD_INS.get(focus, ()), focus]
    keep, extras = 0, 0
    while True:
        if queue:
            task = queue.pop(0)
            if task == "lift":
                lifts = _feasible_lifts(world, rng)
                if focus in ("stack_block", "unstack_block"):
                    lifts = [t for t in lifts if t.endswith("_table")]
                lifts = planner_of(world).lead_in_lifts(focus, lifts, world)
                task = str(rng.choice(lifts)) if lifts else None
        elif extras < extra_tasks:
            task, extras = random_feasible_task(world, rng), extras + 1
        else:
            break
        if task is None:
            break
        start = len(recorder.frames)
        success, done, why = run_task(world, task, rng, recorder)
        if success is None:
            if task == focus or task in LEAD_INS.get(focus, ()):
                rec.attempts.append((task, False, "infeasible after its lead-in"))
            break
        rec.attempts.append((task, bool(success), why))
        if not success:
            break
        # the window runs to the end of the expert's motion (the robot at rest again), not just to
        # the first frame the oracle accepts: a replay of it then does not end on a knife edge
        end = len(recorder.frames)  # the frame after the expert's last action
        rec.windows.append(Window(task, start, end))
        keep = end + 1
    recorder.capture(recorder.frames[-1].gripper_action if recorder.frames else 1.0)
    rec.frames = recorder.frames[:keep] if rec.windows else []
    return rec
