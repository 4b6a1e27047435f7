"""The learned baseline: its config, its batches, training (resumable, exactly), its weights
behind the one Policy interface, and `policy.eval --policy lcbc` on the tiny data set."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.cli_helpers import exit_code
from policy import run_folder as rf

SMALL = "static_size=32,gripper_size=32,channels=8-16,keypoints=4,hidden=32,chunk=4,batch=8,steps=20"


def test_config_specs_round_trip_and_bad_options_are_named():
    from policy.lcbc.config import LCBCConfig

    cfg = LCBCConfig.parse("chunk=1,channels=8-16,paraphrase=false")
    assert cfg.chunk == 1 and cfg.channels == (8, 16) and cfg.paraphrase is False
    assert LCBCConfig.from_dict(cfg.as_dict()) == cfg
    with pytest.raises(ValueError, match="bad LCBC option 'size=3'.*static_size"):
        LCBCConfig.parse("size=3")
    with pytest.raises(ValueError, match="chunk must be >= 1"):
        LCBCConfig.parse("chunk=0")
    with pytest.raises(ValueError, match="LCBC option paraphrase='maybe' must be true or false"):
        LCBCConfig.parse("paraphrase=maybe")
    assert LCBCConfig.parse("paraphrase=no").paraphrase is False  # the one boolean vocabulary (sim.specs)
    with pytest.raises(ValueError, match="mixtures must be 0"):
        LCBCConfig.parse("mixtures=-1")


def test_network_shapes_and_ranges():
    import torch

    from policy.lcbc.config import LCBCConfig
    from policy.lcbc.model import LCBCNet

    cfg = LCBCConfig.parse(SMALL)
    net = LCBCNet(cfg)
    cont, grip = net(torch.rand(3, 3, 32, 32), torch.rand(3, 3, 32, 32), torch.randn(3, 15), torch.randn(3, 384))
    assert cont.shape == (3, 4, 6) and grip.shape == (3, 4)
    assert float(cont.abs().max()) <= 1.0
    with pytest.raises(ValueError, match="L1 head"):
        net.mixture(torch.rand(3, 3, 32, 32), torch.rand(3, 3, 32, 32), torch.randn(3, 15), torch.randn(3, 384))


def test_the_mixture_head_acts_on_its_most_probable_mean_and_learns_two_modes():
    """Half the batch turns left, half right, from the same observation: the L1 head learns their
    median (standing still), a two-component mixture learns both turns and acts on one. (Fitting a
    mixture depends on its start: this holds for torch seeds 1-4 and not 0, where one component
    takes both turns.)"""
    import torch

    from policy.lcbc.config import LCBCConfig
    from policy.lcbc.model import LOG_STD_MIN, LCBCNet, mixture_nll

    torch.set_num_threads(1)
    x = (torch.rand(1, 3, 32, 32).repeat(16, 1, 1, 1), torch.rand(1, 3, 32, 32).repeat(16, 1, 1, 1),
         torch.zeros(16, 15), torch.ones(16, 384) / 20)
    target = torch.zeros(16, 4, 6)
    target[:8, :, 0], target[8:, :, 0] = 0.6, -0.6
    mask = torch.ones(16, 4)
    mask[:, 3] = 0  # a step past the window's end counts for nothing

    def fit(spec: str):
        torch.manual_seed(1)
        net = LCBCNet(LCBCConfig.parse(SMALL + ",dropout=0" + spec))
        opt = torch.optim.Adam(net.parameters(), lr=3e-3)
        for _ in range(300):
            opt.zero_grad()
            if spec:
                loss = mixture_nll(*net.mixture(*x)[:3], target, mask)
            else:
                loss = ((net(*x)[0] - target).abs().mean(-1) * mask).sum() / mask.sum()
            loss.backward()
            opt.step()
        return net.eval()

    l1, net = fit(""), fit(",mixtures=2")
    with torch.no_grad():
        assert abs(float(l1(*x)[0][0, 0, 0])) < 0.15  # between the turns: barely moving
        means, log_std, logits, grip = net.mixture(*x)
        assert means.shape == (16, 2, 4, 6) and log_std.shape == (16, 2, 4, 6) and logits.shape == (16, 2)
        assert grip.shape == (16, 4) and float(log_std.min()) >= LOG_STD_MIN and float(means.abs().max()) <= 1
        modes = sorted(float(m) for m in means[0, :, 0, 0])
        assert modes[0] == pytest.approx(-0.6, abs=0.05) and modes[1] == pytest.approx(0.6, abs=0.05)
        cont, _ = net(*x)
        assert torch.equal(cont, means[torch.arange(16), logits.argmax(-1)])
        assert abs(float(cont[0, 0, 0])) == pytest.approx(0.6, abs=0.05)  # acts on one turn
        past = target.clone()
        past[:, 3] = 99.0  # masked: changes nothing
        assert torch.equal(mixture_nll(means, log_std, logits, target, mask),
                           mixture_nll(means, log_std, logits, past, mask))


@pytest.mark.parametrize("mixtures", [False, True], ids=["l1-head", "mixture-head"])
def test_the_learned_policy_plays_chunks_three_ways(mixtures):
    import torch

    from policy.lcbc.config import LCBCConfig
    from policy.lcbc.model import LCBCNet
    from policy.lcbc.policy import LCBCPolicy

    cfg = LCBCConfig.parse(SMALL + (",mixtures=3" if mixtures else ""))
    torch.manual_seed(0)
    weights = {"config": cfg.as_dict(), "model": LCBCNet(cfg).state_dict(), "obs_mean": np.zeros(15),
               "obs_std": np.ones(15), "scenes": ["A"]}

    class Enc:
        def encode(self, texts):
            return np.ones((len(texts), 384), np.float32) / 20

    obs = {"rgb_static": np.zeros((200, 200, 3), np.uint8), "rgb_gripper": np.zeros((84, 84, 3), np.uint8),
           "robot_obs": np.zeros(15)}
    for execution in ("ensemble", "chunk", "step"):
        p = LCBCPolicy(weights, live_scene="D", execution=execution, encoder=Enc())
        p.reset("open_drawer", obs, "open the drawer")
        for _ in range(6):
            a, mode = p.act(obs)
            assert a.shape == (7,) and mode == "relative" and a[6] in (-1.0, 1.0) and np.abs(a).max() <= 1
        assert len(p.trace) == 6 and p.gave_up is None
        if execution == "ensemble":
            assert [t["queries"] for t in p.trace] == [1, 2, 3, 4, 4, 4]
    with pytest.raises(ValueError, match="trained on scene A"):
        LCBCPolicy(weights, live_scene="A", encoder=Enc())
    with pytest.raises(ValueError, match="unknown execution 'all'"):
        LCBCPolicy(weights, execution="all", encoder=Enc())


@pytest.fixture(scope="module")
def trained(tiny, tmp_path_factory):
    """A tiny model trained on the tiny data set's scene A (once per module)."""
    from policy.tools import train_lcbc

    root, _ = tiny
    out = tmp_path_factory.mktemp("lcbc") / "run"
    assert train_lcbc.main(["--data", str(root), "--scenes", "A", "--config", SMALL, "--out", str(out),
                            "--save-every", "10", "--eval-every", "10", "--threads", "1"]) == 0
    return root, out


@pytest.mark.slow
def test_training_writes_weights_curve_and_report_and_resumes_exactly(trained, tmp_path, monkeypatch):
    import torch

    from policy.tools import train_lcbc

    root, out = trained
    for name in ("weights.pt", "checkpoint.pt", "curve.png", "report.json", "history.json"):
        assert (out / name).is_file(), name
    report = json.loads((out / "report.json").read_text())
    assert report["steps"] == 20 and report["scenes"] == ["A"] and report["final_train_l1"] > 0
    # killed after the checkpoint at step 10, then resumed: the same weights as the straight run
    calls = {"n": 0}
    real = train_lcbc.loss_of

    def dies(*a, **k):
        calls["n"] += 1
        if calls["n"] == 11:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(train_lcbc, "loss_of", dies)
    args = ["--data", str(root), "--scenes", "A", "--config", SMALL, "--out", str(tmp_path / "r"), "--save-every", "10",
            "--threads", "1"]
    with pytest.raises(KeyboardInterrupt):
        train_lcbc.main(args)
    assert torch.load(tmp_path / "r" / "checkpoint.pt", weights_only=False)["step"] == 10
    monkeypatch.setattr(train_lcbc, "loss_of", real)
    assert train_lcbc.main(args) == 0
    a = torch.load(out / "weights.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "r" / "weights.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    # a finished run rerun leaves its weights as they are (eval runs name them by sha1); --ship copies them
    from sim.cache import file_digest

    before = file_digest(tmp_path / "r" / "weights.pt")
    assert train_lcbc.main([*args, "--ship", str(tmp_path / "ship" / "lcbc.pt")]) == 0
    assert file_digest(tmp_path / "r" / "weights.pt") == before == file_digest(tmp_path / "ship" / "lcbc.pt")
    assert (tmp_path / "ship" / "lcbc.json").is_file() and (tmp_path / "ship" / "lcbc.png").is_file()
    # the same weights saved again give the same bytes (torch names a path's archive after the file)
    train_lcbc.save_torch(torch.load(out / "weights.pt", weights_only=False), tmp_path / "x.pt")
    train_lcbc.save_torch(torch.load(out / "weights.pt", weights_only=False), tmp_path / "y.pt")
    assert file_digest(tmp_path / "x.pt") == file_digest(tmp_path / "y.pt")
    # other settings into the same folder are refused
    assert train_lcbc.main([*args[:-2], "--config", SMALL.replace("steps=20", "steps=30"), "--threads", "1"]) == 2


def test_a_mixture_head_trains_on_the_tiny_data_set_and_plays(tiny, tmp_path):
    """train_lcbc with ``mixtures=2`` (its loss the mixture's likelihood, its curve the L1 of the acted
    mean), and the weights it writes behind the Policy interface."""
    from policy.lcbc.policy import LCBCPolicy
    from policy.tools import train_lcbc

    root, _ = tiny
    out = tmp_path / "gmm"
    spec = SMALL.replace("steps=20", "steps=6") + ",mixtures=2"
    assert train_lcbc.main(["--data", str(root), "--scenes", "A", "--config", spec, "--out", str(out),
                            "--eval-every", "3"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["config"]["mixtures"] == 2 and report["threads"] == 1 and report["final_train_l1"] > 0

    class Enc:
        def encode(self, texts):
            return np.ones((len(texts), 384), np.float32) / 20

    policy = LCBCPolicy.load(out / "weights.pt", encoder=Enc())
    obs = {"rgb_static": np.zeros((200, 200, 3), np.uint8), "rgb_gripper": np.zeros((84, 84, 3), np.uint8),
           "robot_obs": np.zeros(15)}
    policy.reset("open_drawer", obs, "open the drawer")
    a, mode = policy.act(obs)
    assert a.shape == (7,) and mode == "relative" and np.abs(a).max() <= 1


@pytest.mark.parametrize("args, message", [
    (["--scenes", "D"], "scene D is held out"),
    (["--scenes", "A", "--val-scene", "A"], "--val-scene A is one of --scenes"),
    (["--scenes", "A,B", "--fold", "C"], "--fold C is not one of --scenes A,B"),
    (["--fold", "D"], "scene D is held out"),
    (["--config", "chunk=zero"], "invalid literal"),
])
def test_training_refuses_held_out_scenes_and_bad_options(args, message, tmp_path, capsys):
    from policy.tools import train_lcbc

    try:
        rc = train_lcbc.main([*args, "--data", str(tmp_path), "--out", str(tmp_path / "o")])
    except ValueError as e:  # a config value that does not parse
        assert message in str(e)
        return
    assert rc == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_eval_runs_the_learned_policy_in_d_and_refuses_its_training_scene(trained, tmp_path, monkeypatch, capsys):
    from policy import eval as ev

    root, out = trained
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    run = tmp_path / "run"
    argv = ["--policy", "lcbc", "--weights", str(out / "weights.pt"), "--data", str(root), "--protocol", "neutral",
            "--episodes", "2", "--max-steps", "5", "--workers", "1", "--routing", "task", "--videos", "1",
            "--out", str(run)]
    assert exit_code(ev.main, argv) == 0
    rows = [json.loads(x) for x in (run / rf.RESULT_FILE).read_text().splitlines()]
    assert len(rows) == 2 and all(r["searches"] == 0 for r in rows)
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["policy"] == "lcbc" and cfg["policy_identity"]["scenes"] == ["A"] and cfg["segmenter"] == "none"
    assert json.loads((run / "summary.json").read_text())["policy"] == "lcbc"
    assert (run / "videos" / "episode_00000.gif").is_file() and (run / "traces" / "episode_00000.png").is_file()
    assert exit_code(ev.main, argv) == 0  # a rerun resumes: nothing runs twice
    assert len((run / rf.RESULT_FILE).read_text().splitlines()) == 2
    capsys.readouterr()
    assert exit_code(ev.main, [*argv[:-2], "--scene", "A", "--out", str(tmp_path / "a")]) == 2
    assert "trained on scene A" in capsys.readouterr().err
    assert exit_code(ev.main, [*argv[:2], "--weights", str(tmp_path / "nope.pt"), *argv[4:]]) == 2
    assert "no LCBC weights at" in capsys.readouterr().err
    assert exit_code(ev.main, ["--policy", "bc", "--data", str(root)]) == 2
    assert "unknown policy 'bc'; choose one of: search, lcbc" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_weights_run_without_training(tiny, tmp_path, monkeypatch):
    """`policy.eval --policy lcbc` with no --weights plays the shipped weights, whose report names their
    command, scenes (A, B, C: never D) and training figures."""
    from policy import eval as ev
    from policy.lcbc.policy import DEFAULT_WEIGHTS

    assert DEFAULT_WEIGHTS.is_file() and DEFAULT_WEIGHTS.stat().st_size <= 20 * 2**20
    report = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    assert report["scenes"] == ["A", "B", "C"] and report["steps"] == report["config"]["steps"]
    assert (report["command"].startswith("python -m policy.tools.train_lcbc")
            and DEFAULT_WEIGHTS.with_suffix(".png").is_file())
    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    run = tmp_path / "run"
    assert exit_code(ev.main, ["--policy", "lcbc", "--data", str(root), "--protocol", "neutral", "--episodes", "1",
                               "--max-steps", "3", "--workers", "1", "--routing", "task", "--out", str(run)]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["policy_identity"]["scenes"] == ["A", "B", "C"]
    assert len((run / rf.RESULT_FILE).read_text().splitlines()) == 1


def test_validation_runs_each_fold_on_its_own_weights(tmp_path, capsys):
    from policy import validate

    cfg = validate.fold_config("hsv", "ours", "B", ["A", "B", "C"], "neutral", 100, 0, "data", 2, 360, tmp_path,
                               policy="lcbc", weights="runs/lcbc/fold{fold}/weights.pt")
    assert (cfg.policy, cfg.weights, cfg.execution) == ("lcbc", "runs/lcbc/foldB/weights.pt", "ensemble")
    # the search's options stay default
    assert cfg.search_scenes is None and cfg.scene == "B" and cfg.segmenter == "hsv"
    assert exit_code(validate.main, ["--policy", "lcbc", "--weights", "w.pt"]) == 2
    assert "needs --weights with {fold}" in capsys.readouterr().err
