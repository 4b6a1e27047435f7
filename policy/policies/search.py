"""The search policy as a registered kind: a segmenter, a search preset, a mask index of the training split."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from policy.policies.base import PolicyKind, PolicySetup, Prepared


@dataclass(frozen=True)
class SearchSetup(PolicySetup):
    kind = "search"
    own_splits = ("training",)

    spec: str = "hsv"  # the segmenter spec, as given
    search: str = "paper"  # the search preset spec, as given
    segmenter: Any = None  # segmenters.base.Segmenter, parsed once
    config: Any = None  # policy.config.SearchConfig, parsed once

    def record(self) -> dict[str, Any]:
        return {"segmenter": self.spec, "segmenter_identity": self.segmenter.identity(), "search": self.search,
                "search_config": self.config.as_dict(), "policy_identity": None}

    def label(self) -> str:
        return self.segmenter.label()

    def folder_parts(self) -> tuple[str, str]:
        return self.spec, self.search

    def prepare(self, cfg, data, *, scene: str, tasks, search_scenes, todo: bool) -> Prepared:
        if not todo:  # a finished run is only re-read: its index is neither built nor loaded
            return Prepared((), f"segmenter {self.label()}, nothing left to run")
        from policy.index import build_index
        from policy.search_policy import searched_scenes

        needed = None
        if tasks is not None:  # index only these tasks' windows; a task the data set has none of is left out
            from pathlib import Path

            from policy.index import with_block_variants
            from sim.dataset import CalvinSplit

            present = {w.task for w in CalvinSplit(Path(data) / "training").windows if w.scene is not None}
            needed = [t for t in with_block_variants(tasks) if t in present] or None
        index = build_index(data, self.spec, segmenter=self.segmenter, tasks=needed, workers=cfg.workers,
                            executor=cfg.executor, address=cfg.address, scenes=search_scenes or None)
        scenes = searched_scenes(index, scene, search_scenes, search_live=cfg.search_live_scene)
        return Prepared(scenes, f"segmenter {self.label()}, index {index.folder.name} ({len(index)} windows, "
                                f"{index.rows} frames), searching scenes {', '.join(scenes)}",
                        {"index": str(index.folder)})

    def make(self, prepared: Prepared, *, scene: str, search_scenes, search_live: bool):
        from policy.index import MaskIndex
        from policy.search_policy import SearchPolicy

        return SearchPolicy(MaskIndex(prepared.payload["index"]), self.segmenter, self.config, live_scene=scene,
                            search_scenes=search_scenes, search_live=search_live)


class SearchKind(PolicyKind):
    name = "search"
    options = {"segmenter": "the segmenter spec (segmenters.registry)",
               "search": "the search preset spec (policy.config.PRESETS)",
               "search_scenes": "the training scenes whose windows are searched"}

    def build(self, *, scene: str, search_live: bool = False, index=None, segmenter=None, search="paper",
              search_scenes=None):
        """``index``: a mask-index folder or a MaskIndex; ``segmenter``: a Segmenter; ``search``: a preset
        spec (``ours:alpha=0.8``) or a SearchConfig."""
        if index is None:
            raise ValueError("the search policy needs an index (a mask-index folder or a MaskIndex)")
        from policy.config import SearchConfig, parse_search
        from policy.index import MaskIndex
        from policy.search_policy import SearchPolicy

        ix = index if isinstance(index, MaskIndex) else MaskIndex(index)
        cfg = search if isinstance(search, SearchConfig) else parse_search(search)
        return SearchPolicy(ix, segmenter, cfg, live_scene=scene, search_scenes=search_scenes, search_live=search_live)

    def parse(self, cfg) -> SearchSetup:
        from policy.config import parse_search
        from segmenters.registry import from_spec

        return SearchSetup(spec=cfg.segmenter, search=cfg.search, segmenter=from_spec(cfg.segmenter),
                           config=parse_search(cfg.search))
