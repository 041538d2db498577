"""The package's public surface and its import-time behaviour."""

import subprocess
import sys

import dexvil


def test_public_names_resolve():
    for name in dexvil.__all__:
        assert getattr(dexvil, name) is not None


def test_import_is_light_and_picks_egl_without_display():
    """`import dexvil` sets MUJOCO_GL (when unset, headless) and does not load MuJoCo or torch yet."""
    code = "import os, sys, dexvil; print(os.environ['MUJOCO_GL'], 'mujoco' in sys.modules, 'torch' in sys.modules)"
    env = {"PATH": "/usr/bin:/bin"}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert result.stdout.split() == ["egl", "False", "False"]


def test_import_has_software_gl_draw_on_the_calling_thread_unless_told_otherwise():
    """LP_NUM_THREADS=0 unless the user set it (then theirs is kept), in this process and so in spawned workers."""
    code = "import os, dexvil; print(os.environ['LP_NUM_THREADS'])"
    for given, expected in ((None, "0"), ("3", "3")):
        env = {"PATH": "/usr/bin:/bin", **({"LP_NUM_THREADS": given} if given else {})}
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
        assert result.stdout.strip() == expected


def test_reading_datasets_and_the_worker_pool_load_no_simulator():
    """The storage layer (and the schedulers) sit below the simulator: reading a dataset does not import MuJoCo."""
    code = ("import sys; import dexvil.data.dataset, dexvil.data.inspect, dexvil.metrics, dexvil.workers; "
            "print(sorted(m for m in ('mujoco', 'gymnasium_robotics', 'dexvil.env') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"
