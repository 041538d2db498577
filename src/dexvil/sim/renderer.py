"""OpenGL backend choice and MuJoCo renderers with dexvil's speed settings.

MuJoCo reads `MUJOCO_GL` once, when `mujoco` is first imported, and Mesa reads
`LP_NUM_THREADS` when it first loads, so `choose_gl_backend` and
`draw_on_calling_thread` must run before that (dexvil's `__init__` calls them).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import MutableMapping
from typing import TYPE_CHECKING, Any

import numpy as np

from dexvil.core.choices import GLBackend, Quality, names
from dexvil.core.choices import check as check_choice
from dexvil.core.errors import DexvilError

if TYPE_CHECKING:
    import mujoco

_CONTEXT_SIZE = 16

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


def draw_on_calling_thread(environ: MutableMapping[str, str] = os.environ) -> None:
    """Have Mesa's software renderer (llvmpipe) draw each frame on the thread that asks for it.

    By default llvmpipe splits every frame over one thread per CPU; dexvil's frames are small
    (64-128 px) and are drawn beside other workers, so the handing over costs more than it
    gains (benchmarks/bench_gl_threads.py measures both).
    A user's `LP_NUM_THREADS` is kept; other OpenGL drivers ignore it.
    """
    environ.setdefault("LP_NUM_THREADS", "0")


def create_renderer(model: mujoco.MjModel, size: int, quality: str = "fast") -> FrameRenderer:
    """A `size`×`size` offscreen renderer for `model`.

    `quality="fast"` turns off multisampling, shadows and reflections (much faster in
    software GL: benchmarks/bench_env.py); `"paper"` keeps MuJoCo's defaults. The fast
    setting changes `model.vis`, so give each env its own model.
    """
    check_choice(Quality, quality, "render quality")
    if quality == "fast":
        model.vis.quality.offsamples = 0
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
    model.vis.global_.offheight = max(model.vis.global_.offheight, size)
    backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
    try:
        renderer = FrameRenderer(model, size)
    except Exception as error:  # each backend fails in its own way (ImportError, OSError, FatalError...)
        hint = _INSTALL_HINT.get(backend, f"set MUJOCO_GL to one of {', '.join(names(GLBackend))}")
        raise GLBackendError(
            f"Could not create an OpenGL context with MUJOCO_GL={backend!r} ({error}); {hint}."
        ) from error
    if quality == "fast":
        without_shadows(renderer.scene)
    return renderer


def without_shadows(scene: mujoco.MjvScene) -> mujoco.MjvScene:
    """`scene` with fast quality's flags: no shadows, no reflections (multisampling is the model's setting)."""
    import mujoco

    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    return scene


class FrameRenderer:
    """RGB frames of one model, drawn offscreen in this thread's one OpenGL context.

    Written here rather than using `mujoco.Renderer`, which makes an OpenGL context
    per renderer: in software GL, MuJoCo's render context takes several times longer to
    build in a fresh OpenGL context than in one used before (benchmarks/bench_env.py),
    so every env paid for it. Renderers made in one thread share its
    context; render from the thread that made the renderer.
    """

    def __init__(self, model: mujoco.MjModel, size: int, max_geom: int = 10_000) -> None:
        import mujoco

        self._gl = _thread_gl_context()
        self._make_current()
        self._model = model
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._option = mujoco.MjvOption()
        self._context: mujoco.MjrContext | None = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        self._rect = mujoco.MjrRect(0, 0, size, size)
        self._pixels = np.empty((size, size, 3), np.uint8)

    def update_scene(self, data: mujoco.MjData, camera: str | mujoco.MjvCamera) -> None:
        """Take the geometry of `data` as seen from `camera` (a camera's name in the model, or a free camera)."""
        import mujoco

        if isinstance(camera, str):
            camera = _fixed_camera(self._model, camera)
        mujoco.mjv_updateScene(self._model, data, self._option, None, camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def render(self, out: np.ndarray | None = None) -> np.ndarray:
        """Draw the scene; the image (size, size, 3) uint8, top row first, in `out` when given."""
        import mujoco

        if self._context is None:
            raise RuntimeError("This renderer is closed: make a new one to render.")
        self._make_current()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)  # this context's framebuffer
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        out = np.empty_like(self._pixels) if out is None else out
        np.copyto(out, self._pixels[::-1])  # OpenGL's rows run bottom to top
        return out

    def close(self) -> None:
        """Free the renderer's textures and buffers (the shared OpenGL context stays)."""
        if self._context is not None:
            self._make_current()
            self._context.free()
            self._context = None

    def _make_current(self) -> None:
        if self._gl is not None:
            self._gl.make_current()


_thread = threading.local()


def _thread_gl_context() -> Any:
    """This thread's OpenGL context, made on first use (and again in a forked child).

    None when `MUJOCO_GL` disables MuJoCo's contexts: the caller's current context is used.
    """
    from mujoco import gl_context

    if getattr(_thread, "pid", None) != os.getpid():
        make = getattr(gl_context, "GLContext", None)
        # The context's own framebuffer is never drawn in (frames go to MuJoCo's offscreen one).
        _thread.context = make(_CONTEXT_SIZE, _CONTEXT_SIZE) if make else None
        _thread.pid = os.getpid()
    return _thread.context


def _fixed_camera(model: mujoco.MjModel, name: str) -> mujoco.MjvCamera:
    import mujoco

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
    camera.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if camera.fixedcamid < 0:
        raise ValueError(f"The model has no camera named {name!r}.")
    return camera
