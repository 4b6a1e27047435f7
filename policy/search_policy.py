"""The online search-based policy: find the most similar demonstration state, copy its actions.

Per episode (``reset``) the policy gets the routed task, the instruction and the first
observation; it decides which object to segment (the task's object; for tasks that name no block,
the block chosen from the first frame by ``segmenters.block_choice``) and which demonstration
windows to search (that task's windows in the searched scenes: every training scene but the live
one, A-C for D; blocks matched across scenes by size or by colour). The live scene's own windows
are never searched unless an ablation asks for it. Each step (``act``):

1. segment the live frame (both views) and score it against the frame of the pursued trajectory
   at the current action index; keep the last two scores;
2. search again when their std (|a - b| / 2) reaches the threshold (0.03; 0.003 while both are
   below 0.2) or the trajectory has no actions left; switch when the best match beats the last
   tracking score, or always when out of actions; a switch clears the score history and replay
   continues from the matched offset (the first search: from the window's start);
3. act with the trajectory's absolute action (long moves) until the gripper view sees the object
   and the score is high, then with its relative action (fine moves);
4. across a switch, keep the gripper closed while it holds something (gripper width and last
   command in robot_obs: proprioception, no simulator state) until the new trajectory closes it.

Every step is recorded in ``trace`` (scores, searches, switches, mode) for debugging and plots.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from policy.base import Policy
from policy.config import SearchConfig
from policy.index import MaskIndex
from policy.similarity import AreaOrder, best_match, pack, popcount, similarity, spans

GRASP_WIDTH = 0.01  # gripper width (m) above which a closed gripper holds something
WIDTH, LAST_GRIPPER = 6, 14  # robot_obs indices


@dataclass
class Candidates:
    """The frames one search scores: rows into the index, their window and offset, masks in RAM."""

    rows: np.ndarray
    window: np.ndarray
    offset: np.ndarray
    static_bits: np.ndarray
    static_area: np.ndarray
    gripper_bits: np.ndarray
    gripper_area: np.ndarray
    static_spans: np.ndarray | None = None  # policy.similarity.spans of the masks: tighter search bounds
    gripper_spans: np.ndarray | None = None
    order: AreaOrder | None = None  # the frames sorted by mask area: a search bounds only those near the live one
    closed: np.ndarray | None = None  # per frame: the demonstration's last gripper command was "close"

    def where(self, keep: np.ndarray) -> "Candidates":
        """The frames where ``keep`` holds (their search bounds recomputed)."""
        sb, gb = np.ascontiguousarray(self.static_bits[keep]), np.ascontiguousarray(self.gripper_bits[keep])
        sa, ga = self.static_area[keep], self.gripper_area[keep]
        return Candidates(self.rows[keep], self.window[keep], self.offset[keep], sb, sa, gb, ga, spans(sb), spans(gb),
                          AreaOrder(ga, sa), None if self.closed is None else self.closed[keep])


@dataclass
class Match:
    window: int
    offset: int
    score: float


def is_grasping(robot_obs: np.ndarray) -> bool:
    """A closed gripper whose fingers stopped apart: it holds something (proprioception only)."""
    return bool(robot_obs[LAST_GRIPPER] < 0 and robot_obs[WIDTH] > GRASP_WIDTH)


def searched_scenes(index: MaskIndex, live_scene: str, search_scenes=None, *,
                    search_live: bool = False) -> tuple[str, ...]:
    """The scenes whose windows are searched: ``search_scenes`` (default: every indexed scene but the
    live one; with ``search_live``, an ablation, every indexed scene). The live scene's own windows
    are refused (zero-shot) unless ``search_live``."""
    indexed = sorted({w.scene for w in index.windows})
    data = index.meta.get("data", str(index.folder))
    if search_scenes is None:
        chosen = [s for s in indexed if s != live_scene or search_live]
    else:
        chosen = list(dict.fromkeys(search_scenes))
        bad = [s for s in chosen if s not in indexed]
        if bad:
            raise ValueError(f"search scene(s) {', '.join(bad)} not in the data set {data}; "
                             f"its training scenes: {', '.join(indexed)}")
    if live_scene in chosen and not search_live:
        raise ValueError(f"scene {live_scene} is the live scene and the data set {data} holds windows of it: "
                         "searching them is not zero-shot; leave it out of the search scenes "
                         "(or, for an ablation, pass --search-live-scene)")
    if not chosen:
        raise ValueError(f"no scene left to search in the data set {data} (training scenes: {', '.join(indexed)}; "
                         f"live scene {live_scene})")
    return tuple(sorted(chosen))


class SearchPolicy(Policy):
    def __init__(self, index: MaskIndex, segmenter, config: SearchConfig | None = None, *,
                 live_scene: str = "D", block_rule: str | None = None, search_scenes=None,
                 search_live: bool = False) -> None:
        from segmenters.block_choice import DEFAULT_RULE
        from sim.scene_spec import load_scene

        self.index, self.segmenter = index, segmenter
        self.config = config or SearchConfig()
        self.block_rule = block_rule or DEFAULT_RULE
        live = load_scene(live_scene)
        self.live_scene, self.live_sizes = live.name, live.block_sizes
        self.search_scenes = searched_scenes(index, live.name, search_scenes, search_live=search_live)
        self._cands: dict[tuple, Candidates] = {}
        self._gripper_cands: dict[tuple, Candidates] = {}
        self._windows_cache: dict[tuple, list[int]] = {}
        self.task: str | None = None
        self.trace: list[dict[str, Any]] = []

    # --------------------------------------------------------------------- candidates
    def subset(self, task: str, scene: str) -> list[int]:
        """The searched windows of (task, scene): a fixed seeded share ``fraction`` (at least one)."""
        key = (task, scene)
        if key not in self._windows_cache:
            ids = self.index.windows_for(task, scene)
            if ids and self.config.fraction < 1.0:
                n = max(1, math.ceil(self.config.fraction * len(ids)))
                digest = hashlib.sha256(f"{self.config.seed}/{task}/{scene}".encode()).digest()
                rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
                ids = sorted(rng.choice(ids, size=n, replace=False).tolist())
            self._windows_cache[key] = ids
        return self._windows_cache[key]

    def candidate_windows(self, task: str, block: str | None) -> list[int]:
        """Windows to search for ``task`` in the live scene, about ``block`` (a colour) when it has one."""
        from sim.tasks import task_block

        named = task_block(task)
        out: list[int] = []
        for scene in self.search_scenes:
            if named is not None and self.config.block_match == "size":
                from sim.scene_spec import load_scene

                sizes = load_scene(scene).block_sizes
                same = [c for c, s in sizes.items() if s == self.live_sizes[named]]
                out += self.subset(task.replace(f"_{named}_", f"_{same[0]}_"), scene) if same else []
            else:
                out += self.subset(task, scene)
        if named is None and block is not None:  # tasks that name no block: prefer windows about a like block
            like = [i for i in out if self._block_matches(self.index.windows[i], block)]
            out = like or out
        return out

    def _block_matches(self, w, block: str) -> bool:
        if w.block is None:
            return False
        if self.config.block_match == "size":
            return w.block_size == self.live_sizes[block]
        return w.block == block

    def candidates(self, task: str, block: str | None) -> Candidates:
        key = (task, block)
        if key not in self._cands:
            rows, win, off = [], [], []
            last = self.config.max_offset
            for i in self.candidate_windows(task, block):
                w = self.index.windows[i]
                end = min(w.length - 1 - self.config.min_remaining, last)
                offsets = np.arange(0, max(end, 0) + 1, self.config.stride)
                rows.append(w.row + offsets)
                win.append(np.full(len(offsets), i))
                off.append(offsets)
            if not rows:
                from policy.base import NoDemonstration

                raise NoDemonstration(f"the index has no demonstration of task {task!r} (block {block!r}) to search")
            r = np.concatenate(rows)
            offs = np.concatenate(off)
            ix = self.index
            sb, gb = np.ascontiguousarray(ix.static_bits[r]), np.ascontiguousarray(ix.gripper_bits[r])
            sa, ga = np.asarray(ix.static_area[r]), np.asarray(ix.gripper_area[r])
            # the gripper command in force at each frame: the previous frame's (a window's first: its own)
            closed = np.asarray(ix.actions[np.where(offs > 0, r - 1, r), 6]) < 0
            self._cands[key] = Candidates(r, np.concatenate(win), offs, sb, sa, gb, ga, spans(sb),
                                          spans(gb), AreaOrder(ga, sa), closed)
        return self._cands[key]

    def searched_frames(self, robot_obs: np.ndarray | None) -> Candidates:
        """The frames a search scores: every candidate, or with ``gripper_match`` those whose gripper
        command matches the live one (all of them when none does)."""
        if not self.config.gripper_match or robot_obs is None:
            return self.cands
        closed = bool(robot_obs[LAST_GRIPPER] < 0)
        key = (self.task, self.block, closed)
        if key not in self._gripper_cands:
            keep = self.cands.closed == closed
            self._gripper_cands[key] = self.cands.where(keep) if keep.any() else self.cands
        return self._gripper_cands[key]

    # --------------------------------------------------------------------- episode
    def reset(self, task: str, obs: dict[str, np.ndarray], instruction: str = "") -> None:
        from segmenters.base import Query
        from segmenters.block_choice import choose_block
        from sim.tasks import BLOCK_FREE_TASKS
        from sim.tasks import task_block

        self.task, self.instruction = task, instruction
        if task in BLOCK_FREE_TASKS:
            chosen = choose_block(self.segmenter, obs["rgb_static"], obs["rgb_gripper"], task, instruction,
                                  self.block_rule, self._extras(obs, "static"), self._extras(obs, "gripper"))
            self.block = chosen.removesuffix("_block")
            self.query = Query.for_task(task, instruction, chosen)
        else:
            self.block = task_block(task)
            self.query = Query.for_task(task, instruction)
        self.cands = self.candidates(task, self.block)
        self.window: int | None = None
        self.i = 0
        self.history: list[float] = []
        self.recent: list[float] = []  # the last ``flat_search`` tracking scores since the last search
        self.since_switch = 0
        self.score = 0.0
        self.hold = False
        self.relative_seen = False
        self.gave_up: str | None = None
        self._repeats = 0
        self._last_exhausted: tuple[int, int] | None = None
        self.steps = 0
        self.trace = []
        self.search_ms: list[float] = []  # wall time of each search of this subtask (its cost, for benchmarks)

    @staticmethod
    def _extras(obs, view: str):
        seg = obs.get(f"seg_{view}")
        return {"seg": seg} if seg is not None else None

    def live_masks(self, obs) -> tuple[np.ndarray, int, np.ndarray, int]:
        g = self.segmenter.segment(obs["rgb_gripper"], "gripper", self.query, self._extras(obs, "gripper"))
        s = self.segmenter.segment(obs["rgb_static"], "static", self.query, self._extras(obs, "static"))
        gb, sb = pack(g), pack(s)
        return gb, int(popcount(gb[None])[0]), sb, int(popcount(sb[None])[0])

    def search(self, live, robot_obs: np.ndarray | None = None) -> Match:
        gb, ga, sb, sa = live
        c = self.searched_frames(robot_obs)
        t0 = time.perf_counter()
        # per trajectory the best offset, then the best trajectory: one argmax (branch and bound, exact)
        best, score = best_match(gb, ga, sb, sa, c.gripper_bits, c.gripper_area, c.static_bits, c.static_area,
                                 self.config.alpha, cand_gripper_spans=c.gripper_spans,
                                 cand_static_spans=c.static_spans, order=c.order)
        self.search_ms.append(round(1000 * (time.perf_counter() - t0), 4))
        return Match(int(c.window[best]), int(c.offset[best]), score)

    def track(self, live) -> float:
        gb, ga, sb, sa = live
        row = self.index.windows[self.window].row + self.i
        ix = self.index
        return float(similarity(gb, ga, sb, sa, ix.gripper_bits[row:row + 1], ix.gripper_area[row:row + 1],
                                ix.static_bits[row:row + 1], ix.static_area[row:row + 1], self.config.alpha)[0])

    def act(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, str]:
        """The next action and its mode ("absolute" or "relative")."""
        if self.task is None:
            raise RuntimeError("call reset(task, obs) before act()")
        cfg = self.config
        live = self.live_masks(obs)
        rec: dict[str, Any] = {"step": self.steps, "gripper_area": live[1], "static_area": live[3]}
        searched = switched = exhausted = False
        robot_obs = obs.get("robot_obs")
        if self.window is None:
            best = self.search(live, robot_obs)
            searched = switched = True
            self._switch(best, obs, first=True)
            score = best.score
        else:
            exhausted = self.i >= self.index.windows[self.window].length
            score = self.track(live) if not exhausted else (self.history[-1] if self.history else 0.0)
            if not exhausted:
                self.history = (self.history + [score])[-2:]
                self.recent = (self.recent + [score])[-cfg.flat_search:] if cfg.flat_search else []
            std = abs(self.history[0] - self.history[1]) / 2 if len(self.history) == 2 else 0.0
            low = len(self.history) == 2 and all(h < cfg.low_score for h in self.history)
            thr = cfg.threshold_low if low else cfg.threshold
            lost = cfg.lost_search and len(self.history) == 2 and max(self.history) == 0.0
            flat = (cfg.flat_search > 0 and len(self.recent) == cfg.flat_search and max(self.recent) < cfg.low_score
                    and max(self.recent) - min(self.recent) < cfg.threshold)
            dwelling = self.since_switch < cfg.min_dwell
            rec.update(std=std, threshold=thr, flat=flat, dwelling=dwelling)
            if exhausted or ((std >= thr or lost or flat) and not dwelling):
                best = self.search(live, robot_obs)
                self.recent = []
                searched = True
                rec["best"] = best.score
                if exhausted and cfg.give_up:
                    same = self._last_exhausted == (best.window, best.offset)
                    self._repeats = self._repeats + 1 if same else 0
                    self._last_exhausted = (best.window, best.offset)
                    if self._repeats >= cfg.give_up:
                        self.gave_up = (f"stuck: {self._repeats + 1} exhaustion searches in a row matched window "
                                        f"{best.window} offset {best.offset} again")
                if exhausted or best.score > score + cfg.switch_margin:
                    switched = True
                    self._switch(best, obs)
                    score = best.score
        self.score = score
        row = self.index.windows[self.window].row + self.i
        mode = "relative" if live[1] > 0 and score >= cfg.relative_score else "absolute"
        if cfg.sticky_relative:
            if self.relative_seen:
                mode = "relative"
            self.relative_seen = mode == "relative"
        action = np.array(self.index.rel_actions[row] if mode == "relative" else self.index.actions[row], dtype=float)
        if self.hold:
            if action[6] > 0:
                action[6] = -1.0
            else:
                self.hold = False
        action[6] = 1.0 if action[6] > 0 else -1.0
        rec.update(score=score, searched=searched, switched=switched, exhausted=exhausted, window=self.window,
                   offset=self.i, mode=mode, hold=self.hold)
        self.trace.append(rec)
        self.i += 1
        self.steps += 1
        self.since_switch += 1
        return action, mode

    def _switch(self, best: Match, obs, first: bool = False) -> None:
        self.window, self.i = best.window, (0 if first else best.offset)
        self.history = []
        self.recent = []
        self.since_switch = 0
        self.hold = self.config.hold_grasp and is_grasping(obs["robot_obs"])

    # --------------------------------------------------------------------- summaries
    def stats(self) -> dict[str, int]:
        t = self.trace
        return {"searches": sum(r["searched"] for r in t), "switches": sum(r["switched"] for r in t),
                "relative_steps": sum(r["mode"] == "relative" for r in t)}
