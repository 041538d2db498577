"""dexvil: deep visuomotor policies for the Adroit hand, learned by imitation."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dexvil.sim.registration import register_envs, register_task
from dexvil.sim.renderer import choose_gl_backend, draw_on_calling_thread

# MuJoCo reads MUJOCO_GL when first imported, Mesa LP_NUM_THREADS: set both before anything imports them.
choose_gl_backend()
draw_on_calling_thread()
register_envs()  # gymnasium.make("dexvil/Door-v0", size=64, ...)

__version__ = "0.1.0"

# Heavy modules load on first use, so `import dexvil` stays fast and the CLI
# can still change MUJOCO_GL (its --gl flag) before MuJoCo is imported.
_LAZY = {
    "make_env": "dexvil.sim.env",
    "VisualHandEnv": "dexvil.sim.env",
    "TaskSpec": "dexvil.core.tasks",
    "TASKS": "dexvil.core.tasks",
    "get_task": "dexvil.core.tasks",
    "ExpertPolicy": "dexvil.experts",
    "load_expert": "dexvil.experts",
    "ObservationConfig": "dexvil.core.config",
    "register_model": "dexvil.core.config",
    "register_encoder": "dexvil.core.encoders",
    "register_algorithm": "dexvil.algos",
    "register_exporter": "dexvil.export",
}

__all__ = [
    "ExpertPolicy",
    "ObservationConfig",
    "TASKS",
    "TaskSpec",
    "VisualHandEnv",
    "__version__",
    "get_task",
    "load_expert",
    "make_env",
    "register_algorithm",
    "register_encoder",
    "register_exporter",
    "register_model",
    "register_task",
]

if TYPE_CHECKING:
    from dexvil.algos import register_algorithm
    from dexvil.core.config import ObservationConfig, register_model
    from dexvil.core.encoders import register_encoder
    from dexvil.core.tasks import TASKS, TaskSpec, get_task
    from dexvil.experts import ExpertPolicy, load_expert
    from dexvil.export import register_exporter
    from dexvil.sim.env import VisualHandEnv, make_env


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'dexvil' has no attribute {name!r}")
