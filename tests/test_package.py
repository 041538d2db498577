"""The package's public surface, its import-time behaviour, and its layers as docs/architecture.md describes them."""

import re
import subprocess
import sys
from pathlib import Path

import tomllib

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
    code = ("import sys; import dexvil.data.dataset, dexvil.data.inspect, dexvil.data.metrics; "
            "import dexvil.execution.workers; "
            "print(sorted(m for m in ('mujoco', 'gymnasium_robotics', 'dexvil.sim.env') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


ROOT = Path(__file__).resolve().parents[1]


def test_architecture_page_names_every_module_in_its_layer():
    """docs/architecture.md lists each package's modules (every one, none that is gone), in the layers' order."""
    page = (ROOT / "docs" / "architecture.md").read_text()
    listed = {package: re.findall(r"^- `(\w+)`:", body, re.M)
              for package, body in re.findall(r"^### `dexvil\.(\w+)`\n(.*?)(?=^### |^## |\Z)", page, re.M | re.S)}
    source = ROOT / "src" / "dexvil"
    packages = sorted(path.parent.name for path in source.glob("*/__init__.py"))
    assert sorted(listed) == packages
    for package, modules in listed.items():
        present = {path.stem for path in (source / package).glob("*.py")}
        assert set(modules) <= present, f"{package}: the page names modules that are gone"
        assert present - {"__init__"} <= set(modules), f"{package}: the page misses {present - set(modules) - {'__init__'}}"
    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    layers = [name.strip().removeprefix("dexvil.") for layer in contract["layers"] for name in layer.split("|")]
    assert list(listed) == layers, "the page's sections follow the import-linter layers, top first"
