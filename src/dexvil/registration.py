"""Registering tasks: a task's spec in `dexvil.tasks.TASKS` and its gymnasium id, the built-ins' by `import dexvil`.

    gymnasium.make("dexvil/Relocate-v0", camera="vil_camera", size=128, frames=3, touch="binary",
                   proprio=True, quality="fast")

One id per task (`dexvil/Door-v0`, `dexvil/Hammer-v0`, `dexvil/Pen-v0`,
`dexvil/Relocate-v0`), each with the task's horizon as `max_episode_steps`;
the keyword arguments are `make_env`'s. Registering imports nothing heavy: the
env's module (and MuJoCo) loads at the first `gymnasium.make`.
"""

from __future__ import annotations

import gymnasium

from dexvil.errors import ConfigError
from dexvil.tasks import TASKS, TaskSpec

NAMESPACE = "dexvil"


def env_id(task: str) -> str:
    """The gymnasium id of a task: door → dexvil/Door-v0."""
    return f"{NAMESPACE}/{task.capitalize()}-v0"


def register_task(spec: TaskSpec) -> TaskSpec:
    """Make `spec` a task of every command, sweep and worker, with the gymnasium id `dexvil/<Name>-v0`."""
    if spec.name in TASKS:
        raise ConfigError(f"A task named {spec.name!r} is already registered: choose another name.")
    TASKS[spec.name] = spec
    register_envs()
    return spec


def register_envs() -> None:
    """Register every task's id (again: a no-op)."""
    for name, spec in TASKS.items():
        if env_id(name) not in gymnasium.registry:
            gymnasium.register(env_id(name), entry_point="dexvil.env:VisualHandEnv", kwargs={"task": name},
                               max_episode_steps=spec.horizon)
