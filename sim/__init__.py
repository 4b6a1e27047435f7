"""sim: a CALVIN-like PyBullet benchmark (scenes A-D, Panda, two cameras, the 34-task oracle).

Gymnasium ids ``CalvinLike-<scene>-v0`` are registered for the built-in scenes; any other scene
(a name in $SIM_SCENE_PATH or a .json path) goes through ``gymnasium.make("CalvinLike-v0", scene=...)``.
"""

from __future__ import annotations

from sim.defaults import STEP_LIMIT, TEST_SCENE, TRAINING_SCENES

BUILTIN_SCENES = (*TRAINING_SCENES, TEST_SCENE)
MAX_EPISODE_STEPS = STEP_LIMIT


def _register() -> None:
    import gymnasium

    registry = gymnasium.envs.registration.registry
    for name in ("", *BUILTIN_SCENES):
        env_id = f"CalvinLike-{name}-v0" if name else "CalvinLike-v0"
        if env_id not in registry:
            kwargs = {"scene": name} if name else {}
            gymnasium.register(env_id, entry_point="sim.env:CalvinLikeEnv", kwargs=kwargs,
                               max_episode_steps=MAX_EPISODE_STEPS)


_register()
