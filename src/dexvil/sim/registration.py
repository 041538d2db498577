"""Registering tasks: a spec in `dexvil.core.tasks.TASKS` and its gymnasium id, the built-ins' by `import dexvil`.

    gymnasium.make("dexvil/Relocate-v0", camera="vil_camera", size=128, frames=3, touch="binary",
                   proprio=True, quality="fast")

One id per task (`dexvil/Door-v0`, `dexvil/Hammer-v0`, `dexvil/Pen-v0`,
`dexvil/Relocate-v0`), each with the task's horizon as `max_episode_steps`;
the keyword arguments are `make_env`'s. Registering imports nothing heavy: the
env's module (and MuJoCo) loads at the first `gymnasium.make`.
"""

from __future__ import annotations

import gymnasium

from dexvil.core.errors import ConfigError
from dexvil.core.tasks import TASKS, TaskSpec, gym_id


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
        if gym_id(name) not in gymnasium.registry:
            gymnasium.register(gym_id(name), entry_point="dexvil.sim.env:VisualHandEnv", kwargs={"task": name},
                               max_episode_steps=spec.horizon)
