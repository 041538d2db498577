"""OpenGL backend choice and MuJoCo renderers with dexvil's speed settings.

MuJoCo reads `MUJOCO_GL` once, when `mujoco` is first imported, so
`choose_gl_backend` must run before that (dexvil's `__init__` calls it).
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from typing import TYPE_CHECKING

from dexvil.errors import ConfigError, DexvilError

if TYPE_CHECKING:
    import mujoco

GL_BACKENDS = ("egl", "osmesa", "glfw")
QUALITIES = ("fast", "paper")

_INSTALL_HINT = {
    "egl": "install EGL (Debian/Ubuntu: apt-get install libegl1) or set MUJOCO_GL=osmesa",
    "osmesa": "install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) or set MUJOCO_GL=egl",
    "glfw": "run under a display (or Xvfb), or set MUJOCO_GL=egl before MuJoCo is first imported "
    "(import dexvil before mujoco) for headless rendering",
}


class GLBackendError(DexvilError, RuntimeError):
    """No OpenGL context could be created for rendering."""


def choose_gl_backend(environ: MutableMapping[str, str] = os.environ) -> str:
    """Keep a user's `MUJOCO_GL`; otherwise pick `egl` when there is no display.

    Returns the backend in force. Once `mujoco` is imported its choice is made
    (glfw when MUJOCO_GL was unset), so it is left alone.
    """
    backend = environ.get("MUJOCO_GL", "").strip().lower()
    if backend:
        return backend
    if "mujoco" in sys.modules:
        return "glfw"
    has_display = bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))
    backend = "glfw" if has_display else "egl"
    environ["MUJOCO_GL"] = backend
    return backend


def create_renderer(model: mujoco.MjModel, size: int, quality: str = "fast") -> mujoco.Renderer:
    """A `size`×`size` offscreen renderer for `model`.

    `quality="fast"` turns off multisampling, shadows and reflections (~11× faster
    in software GL, benchmarks/bench_env.py); `"paper"` keeps MuJoCo's defaults. The fast
    setting changes `model.vis`, so give each env its own model.
    """
    import mujoco

    if quality not in QUALITIES:
        raise ConfigError(f"Unknown render quality {quality!r}: choose one of {', '.join(QUALITIES)}.")
    if quality == "fast":
        model.vis.quality.offsamples = 0
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
    model.vis.global_.offheight = max(model.vis.global_.offheight, size)
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
    try:
        renderer = mujoco.Renderer(model, height=size, width=size)
    except Exception as error:  # each backend fails in its own way (ImportError, OSError, FatalError...)
        hint = _INSTALL_HINT.get(backend, f"set MUJOCO_GL to one of {', '.join(GL_BACKENDS)}")
        raise GLBackendError(
            f"Could not create an OpenGL context with MUJOCO_GL={backend!r} ({error}); {hint}."
        ) from error
    if quality == "fast":
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    return renderer
