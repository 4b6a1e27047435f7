"""Build the environment and the policy of a run: one factory that eval and the benchmarks share.

    env = make_env("D", segmenter)
    policy = make_policy("search", index=index_folder, segmenter=segmenter, search="ours", scene="D")
    policy = make_policy("lcbc", weights="policy/weights/lcbc.pt", scene="D")   # the learned baseline

``make_policy`` returns a ``policy.base.Policy``; the protocols drive it without knowing which
kind it is. It builds the two built-in kinds from objects (an index, a segmenter) for the benchmarks;
runs build every registered kind (``policy.policies``) through ``policy.runner.run_eval``.
"""

from __future__ import annotations


def check_policy(kind: str) -> str:
    """``kind`` if it is a registered policy (policy.policies), else a ValueError listing them."""
    from policy.policies import get_policy_kind

    get_policy_kind(kind)
    return kind


ENVS = ("calvin-like", "calvin")  # our look-alike (sim.env), CALVIN's own simulator (sim.calvin, optional)


def check_env(name: str) -> str:
    if name not in ENVS:
        raise ValueError(f"unknown env {name!r}; choose one of: {', '.join(ENVS)}")
    return name


def make_env(scene: str = "D", segmenter=None, *, segmentation: bool | None = None, shift=None,
             env: str = "calvin-like"):
    """The environment in ``scene`` with mixed (absolute or relative) actions: our look-alike, or with
    ``env="calvin"`` CALVIN's own calvin_env (scenes A-D). Ground-truth segmentation is rendered only
    when the segmenter needs it (the privileged oracle); ``shift``: a visual shift of the live cameras
    (sim.shift_spec; None: clean; the look-alike only)."""
    check_env(env)
    if segmentation is None:
        segmentation = segmenter is not None and "seg" in segmenter.requirements.inputs
    if env == "calvin":
        from sim.calvin import CalvinEnv
        from sim.shift_spec import load_shift

        if not load_shift(shift).clean:
            raise ValueError("visual shifts apply to the look-alike's cameras only, not to the calvin env")
        return CalvinEnv(scene, action_mode="mixed", segmentation=segmentation)
    from sim.env import CalvinLikeEnv

    return CalvinLikeEnv(scene, action_mode="mixed", segmentation=segmentation, shift=shift)


def make_policy(kind: str = "search", *, scene: str = "D", search_live: bool = False, **objects):
    """A policy of the registered ``kind`` for live scene ``scene``, from Python objects: each kind's
    ``build`` names what it takes (policy.policies).

    search: ``index`` (a mask-index folder or a MaskIndex), ``segmenter`` (a Segmenter), ``search``
    (a preset spec such as ``ours:alpha=0.8``, or a SearchConfig), ``search_scenes``. lcbc: ``weights``
    (a file of policy.tools.train_lcbc; default the shipped ones) and ``execution``
    (policy.lcbc.policy.EXECUTIONS). ``search_live`` allows either to use the live scene's own data (an
    ablation, not zero-shot)."""
    from policy.policies import get_policy_kind

    return get_policy_kind(kind).build(scene=scene, search_live=search_live, **objects)
