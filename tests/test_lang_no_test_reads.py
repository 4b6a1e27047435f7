"""Selection and fitting stay on the train side: lang.tools.select, lang.build and the cross-validation
(and lang.tools.heads) never open the held-out test phrasings (lang/data/test.json). Every file open of the process is
watched through an audit hook while they run."""

from __future__ import annotations

import json
import os
import sys

import pytest

from lang.instructions import TEST_PATH

_opened: list[str] | None = None


def _hook(event: str, args) -> None:
    if _opened is not None and event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        _opened.append(os.fsdecode(args[0]))


sys.addaudithook(_hook)  # hooks cannot be removed; this one records only inside `watching`


class watching:
    """Records every file opened inside the block."""

    def __enter__(self) -> list[str]:
        global _opened
        _opened = []
        return _opened

    def __exit__(self, *exc) -> None:
        global _opened
        _opened = None


def _reads_test(opened: list[str]) -> list[str]:
    test = os.path.realpath(TEST_PATH)
    return [p for p in opened if os.path.exists(p) and os.path.realpath(p) == test]


def test_the_watch_sees_a_read_of_test_json():
    with watching() as opened:
        TEST_PATH.read_text()
    assert _reads_test(opened)  # so an empty list below means it was not read


@pytest.mark.slow
def test_select_build_and_crossval_never_open_test_json(tmp_path, monkeypatch):
    from lang import build, crossval
    from lang.tools import select
    from lang.finetune import FinetuneConfig

    from lang.instructions import TRAIN_PATH

    train = json.loads(TRAIN_PATH.read_text())
    # lang.tools.select needs >= 10 each
    small = {t: train[t] for t in ("open_drawer", "turn_on_led", "lift_red_block_table")}
    tiny = tmp_path / "small.json"
    tiny.write_text(json.dumps(small))
    quick = FinetuneConfig(loss="batch_all_triplet", lr=1e-3, epochs=1, batch_size=8, seed=0)
    monkeypatch.setattr(select, "CANDIDATES", [quick])
    with watching() as opened:
        assert select.main(["--instructions", str(tiny), "--folds", "2", "--out", str(tmp_path / "sel")]) == 0
        from lang.encoders import load_encoder

        crossval.cross_validate(small, encoder=load_encoder("minilm"), finetune_config=None, n_folds=2, seed=0)
        build._MEMO.clear()
        build.get_router("minilm", True, instructions=str(tiny), cache_dir=tmp_path / "cache",
                         settings=build.RouterSettings(finetune=quick))
        build._MEMO.clear()
        from lang.tools import heads

        assert heads.main(["--instructions", str(tiny), "--folds", "2", "--out", str(tmp_path / "heads")]) == 0
    assert opened, "the watch recorded nothing"
    rows = json.loads((tmp_path / "heads" / "router_heads.json").read_text())["rows"]
    assert [r["head"] for r in rows] == list(heads.HEADS) and all(0 <= r["accuracy"] <= 1 for r in rows)
    assert _reads_test(opened) == []
