"""lang.tools.select's rule for the chosen fine-tuning setting, and its reuse of an earlier run's rows."""

from __future__ import annotations

import json

from lang.finetune import SCALE_BEFORE, FinetuneConfig
from lang.tools.select import ACCURACY_SLACK, _label, _reusable, choose


def _row(acc, sil, secs=10.0):
    return {"cv": {"heldout_accuracy": acc, "silhouette": sil, "finetune_seconds": secs, "ari": 1.0}}


def test_choose_prefers_silhouette_among_nearly_best_accuracy():
    a, b, c = _row(0.991, 0.75), _row(0.991 - ACCURACY_SLACK / 2, 0.84), _row(0.95, 0.99)
    assert choose([a, b, c]) is b  # c separates best but routes worse
    assert choose([a, c]) is a
    assert choose([_row(0.98, 0.8, 30.0), d := _row(0.98, 0.8, 20.0)]) is d


def test_rows_are_reused_only_for_the_same_encoder_train_set_folds_and_seed(tmp_path):
    cfg = FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=5.0)
    rows = [{"config": cfg.asdict(), "cv": {"heldout_accuracy": 0.9}}, {"config": None, "cv": {}}]
    path = tmp_path / "finetune_selection.json"
    path.write_text(json.dumps({"encoder": "e", "instructions_sha256": "t", "n_folds": 3, "seed": 0, "rows": rows}))
    got = _reusable(path, "e", "t", 3, 0)
    assert set(got) == {json.dumps(cfg.asdict(), sort_keys=True), "null"}
    assert _reusable(path, "e", "other", 3, 0) == {} and _reusable(path, "e", "t", 5, 0) == {}
    assert _reusable(tmp_path / "missing.json", "e", "t", 3, 0) == {}


def test_new_fields_stay_out_of_old_configs_and_labels():
    old = FinetuneConfig(loss="mnrl_distinct", lr=2e-4, scale=SCALE_BEFORE)
    assert "scale" not in old.asdict() and "negatives" not in old.asdict()  # cache keys of earlier routers hold
    assert FinetuneConfig(loss="mnrl_distinct", scale=5.0).asdict()["scale"] == 5.0
    assert FinetuneConfig() == FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=10.0)  # lang.tools.select's choice
    assert _label(FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=5.0)).endswith("scale 5")
    assert "scale" not in _label(old)
