"""dexvil: deep visuomotor policies for the Adroit hand, learned by imitation."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dexvil.registration import register_envs, register_task
from dexvil.render import choose_gl_backend, draw_on_calling_thread

# MuJoCo reads MUJOCO_GL when first imported, Mesa LP_NUM_THREADS: set both before anything imports them.
choose_gl_backend()
draw_on_calling_thread()
register_envs()  # gymnasium.make("dexvil/Door-v0", size=64, ...)

__version__ = "0.1.0"

# Heavy modules load on first use, so `import dexvil` stays fast and the CLI
# can still change MUJOCO_GL (its --gl flag) before MuJoCo is imported.
_LAZY = {
    "make_env": "dexvil.env",
    "VisualHandEnv": "dexvil.env",
    "TaskSpec": "dexvil.tasks",
    "TASKS": "dexvil.tasks",
    "get_task": "dexvil.tasks",
    "ExpertPolicy": "dexvil.experts",
    "load_expert": "dexvil.experts",
}

__all__ = [
    "TASKS",
    "ExpertPolicy",
    "TaskSpec",
    "VisualHandEnv",
    "__version__",
    "get_task",
    "load_expert",
    "make_env",
    "register_task",
]

if TYPE_CHECKING:
    from dexvil.env import VisualHandEnv, make_env
    from dexvil.experts import ExpertPolicy, load_expert
    from dexvil.tasks import TASKS, TaskSpec, get_task


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'dexvil' has no attribute {name!r}")
