"""The expert reader, store and policy, on the real published files."""

import importlib.metadata
import pickle
import re
import shutil

import numpy as np
import pytest

from dexvil.core.tasks import TASKS
from dexvil.experts import (
    MANIFEST,
    ChecksumError,
    ExpertPolicy,
    UnsafePickleError,
    expert_path,
    fetch_expert,
    import_expert,
    load_expert,
    pickle_reader,
    read_mjrl_policy,
)
from dexvil.jobs.evaluate import summarize
from dexvil.sim.rollout import EnvConfig, run_episodes


@pytest.mark.parametrize("entry", MANIFEST, ids=lambda e: e.relpath)
def test_reader_reads_every_published_file(entry, experts_dir):
    weights = read_mjrl_policy((experts_dir / entry.relpath).read_bytes())
    spec = TASKS[entry.task]
    assert weights["W0"].shape[1] == spec.state_dim and weights["W2"].shape[0] == spec.action_dim
    assert all(weights[k].dtype == np.float32 for k in ("W0", "b0", "W1", "b1", "W2", "b2", "log_std"))
    assert np.isfinite(weights["W1"]).all()


@pytest.mark.parametrize("task", list(TASKS))
def test_both_mjrl_formats_agree_where_weights_are_identical(task, experts_dir):
    """hand_vil's *.pickle (MuNet, torch 0.3) holds DAPG's weights (FCNetwork)."""
    dapg = read_mjrl_policy((experts_dir / f"hand_dapg/{task}-v0.pickle").read_bytes())
    vil = read_mjrl_policy((experts_dir / f"hand_vil/{task}.pickle").read_bytes())
    assert dapg.keys() == vil.keys()
    for name in dapg:
        assert np.array_equal(dapg[name], vil[name]), name


def test_expert_action_is_the_documented_formula(experts_dir):
    weights = read_mjrl_policy((experts_dir / "hand_dapg/door-v0.pickle").read_bytes())
    expert = ExpertPolicy.from_mjrl_weights(weights, {})
    state = np.random.default_rng(0).normal(size=(4, 39)).astype(np.float32)
    x = (state - weights["in_shift"]) / (weights["in_scale"] + 1e-8)
    h = np.tanh(np.tanh(x @ weights["W0"].T + weights["b0"]) @ weights["W1"].T + weights["b1"])
    expected = (h @ weights["W2"].T + weights["b2"]) * weights["out_scale"] + weights["out_shift"]
    np.testing.assert_allclose(expert.act(state), expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(expert.act({"state": state[0]}), expert.act(state[0]))
    with pytest.raises(ValueError, match="39-dim states"):
        expert.act(state[:, :10])


# ---------------------------------------------------------------- malicious input
def _marker_pickles(marker):
    """Pickles that would create `marker` (or worse) if anything in them ran."""
    cmd = f"touch {marker}".encode()
    return {
        "os.system": b"cposix\nsystem\n(S'" + cmd + b"'\ntR.",
        "builtins.eval": b"cbuiltins\neval\n(S'open(\"" + str(marker).encode() + b"\", \"w\")'\ntR.",
        "getattr on a real object": b"cbuiltins\ngetattr\n(cnumpy\nndarray\nS'tofile'\ntR.",
        "getattr to a dunder": b"cbuiltins\ngetattr\n(cmjrl.x\nY\nS'__class__'\ntR.",
        "unknown module": b"csubprocess\nPopen\n((S'touch'\nS'" + str(marker).encode() + b"'\nltR.",
        "inside an mjrl object": b"cmjrl.policies.gaussian_mlp\nMLP\n)\x81}(S'model'\ncposix\nsystem\n(S'"
        + cmd + b"'\ntRub.",
        "object array": b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00O8\x89\x88\x87R.",
        "persistent id": b"\x80\x02X\x01\x00\x00\x00aQ.",
    }


REFUSALS = {  # each crafted payload and the sentence that refuses it (not the catch-all for unreadable bytes)
    "os.system": r"Refused posix\.system: an expert policy file never needs it",
    "builtins.eval": r"Refused builtins\.eval",
    "getattr on a real object": r"Refused getattr\(<class 'numpy\.ndarray'>, 'tofile'\)",
    "getattr to a dunder": r"Refused getattr\(<class '[\w.]*mjrl\.x\.Y'>, '__class__'\)",
    "unknown module": r"Refused subprocess\.Popen",
    "inside an mjrl object": r"Refused posix\.system",
    "object array": r"An array of Python objects is not allowed",
    "persistent id": r"Refused a persistent reference",
}


@pytest.mark.parametrize("name", list(REFUSALS))
def test_malicious_pickles_are_refused_by_name_without_running(name, tmp_path):
    marker = tmp_path / "pwned"
    with pytest.raises(UnsafePickleError, match=REFUSALS[name]):
        read_mjrl_policy(_marker_pickles(marker)[name])
    assert not marker.exists(), f"{name} ran code"


def _global(qualified: str) -> bytes:
    """A pickle that only names the global `module.name`."""
    module, name = qualified.rsplit(".", 1)
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n."


EXACT = [*pickle_reader._REBUILDERS, "builtins.getattr", *pickle_reader._INERT_NAMES]
"""Globals the reader allows by their full name (rebuilt by its own functions or inert)."""
INERT_PREFIXES = {  # a module prefix whose every class becomes an inert placeholder: near misses outside it
    "mjrl.policies.gaussian_mlp.MLP": ("mjrlx.policies.gaussian_mlp.MLP", "mjr.policies.MLP"),
    "torch.nn.modules.linear.Linear": ("torch.nn.modulesx.linear.Linear", "torch.nn.functional.linear"),
    "torch.nn.backends.thnn._get_thnn_function_backend": ("torch.nn.backendsx.thnn.f", "torch.nn.init.normal_"),
}


@pytest.mark.parametrize("qualified", EXACT)
def test_each_allowed_global_loads_and_its_near_miss_is_refused(qualified):
    with pytest.raises(UnsafePickleError, match="holds no mjrl policy"):  # allowed: it got past find_class
        read_mjrl_policy(_global(qualified))
    module, name = qualified.rsplit(".", 1)
    for near in (f"{module}.{name}_", f"{module}x.{name}", f"{module}.__reduce__"):
        with pytest.raises(UnsafePickleError, match=f"Refused {re.escape(near)}: an expert policy file never"):
            read_mjrl_policy(_global(near))


@pytest.mark.parametrize("qualified", list(INERT_PREFIXES))
def test_inert_prefixes_stop_at_their_module(qualified):
    with pytest.raises(UnsafePickleError, match="holds no mjrl policy"):
        read_mjrl_policy(_global(qualified))
    for near in INERT_PREFIXES[qualified]:
        with pytest.raises(UnsafePickleError, match=f"Refused {re.escape(near)}: an expert policy file never"):
            read_mjrl_policy(_global(near))


def test_real_exploit_built_by_pickle_is_refused(tmp_path):
    marker = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (shutil.copy, (__file__, str(marker)))

    with pytest.raises(UnsafePickleError, match="Refused shutil.copy"):
        read_mjrl_policy(pickle.dumps(Exploit()))
    assert not marker.exists()


def test_truncated_file_is_a_clear_error(experts_dir):
    data = (experts_dir / "hand_dapg/door-v0.pickle").read_bytes()
    with pytest.raises(UnsafePickleError, match="Not a readable policy pickle"):
        read_mjrl_policy(data[: len(data) // 2])


# ------------------------------------------------------------------------ store
def test_fetch_converts_once_and_uses_the_cache(tmp_path, experts_dir):
    mirror = tmp_path / "mirror"
    shutil.copytree(experts_dir, mirror)
    cache = tmp_path / "cache"
    path = fetch_expert("door", source=str(mirror), cache=cache)
    assert path == expert_path("door", "hand_dapg", cache) and path.with_suffix(".json").is_file()
    shutil.rmtree(mirror)  # a valid cached copy needs no source any more
    assert fetch_expert("door", source=str(mirror), cache=cache) == path
    policy = ExpertPolicy.load(path)
    assert policy.metadata["source_sha256"] == MANIFEST[0].sha256 and policy.hidden_sizes == (32, 32)


def test_fetch_through_a_file_url(tmp_path, experts_dir):
    path = fetch_expert("pen", source=experts_dir.as_uri(), cache=tmp_path)
    assert ExpertPolicy.load(path).hidden_sizes == (64, 64)


def test_tampered_file_is_refused_naming_both_hashes(tmp_path, experts_dir):
    mirror = tmp_path / "mirror"
    shutil.copytree(experts_dir, mirror)
    target = mirror / "hand_dapg/door-v0.pickle"
    target.chmod(0o644)
    data = bytearray(target.read_bytes())
    data[-20] ^= 0xFF
    target.write_bytes(bytes(data))
    expected = MANIFEST[0].sha256
    with pytest.raises(ChecksumError, match=f"hand_dapg/door-v0.pickle from .* has sha256 [0-9a-f]{{64}}, expected {expected}"):
        fetch_expert("door", source=str(mirror), cache=tmp_path / "cache")
    assert not expert_path("door", "hand_dapg", tmp_path / "cache").exists()


def test_modified_cache_is_fetched_again(tmp_path, experts_dir):
    path = fetch_expert("hammer", source=str(experts_dir), cache=tmp_path)
    path.write_bytes(path.read_bytes()[:-8] + b"\x00" * 8)
    with pytest.raises(ChecksumError, match="converted expert was modified"):
        ExpertPolicy.load(path)
    fetch_expert("hammer", source=str(experts_dir), cache=tmp_path)
    assert ExpertPolicy.load(path).action_dim == 26


def test_import_known_unknown_and_mismatched_files(tmp_path, experts_dir):
    known = experts_dir / "hand_vil/pen.pickle_cp"
    path = import_expert(known, "pen", cache=tmp_path)
    assert path == expert_path("pen", "hand_vil_cp", tmp_path)

    unknown = tmp_path / "retrained.pickle"
    data = bytearray((experts_dir / "hand_dapg/door-v0.pickle").read_bytes())
    unknown.write_bytes(bytes(data))
    with pytest.raises(ChecksumError, match="hand_vil_cp door expert has"):
        import_expert(unknown, "door", variant="hand_vil_cp", cache=tmp_path)
    # Same weights, different bytes (a re-saved copy): unknown to the manifest.
    unknown.write_bytes(bytes(data) + b"\n")
    with pytest.raises(ChecksumError, match="pass --trust"):
        import_expert(unknown, "door", cache=tmp_path)
    path = import_expert(unknown, "door", trust=True, cache=tmp_path)
    assert path == expert_path("door", "custom", tmp_path)
    assert load_expert("door", "custom", cache=tmp_path).state_dim == 39
    with pytest.raises(ValueError, match="it is not a relocate expert"):
        import_expert(experts_dir / "hand_dapg/pen-v0.pickle", "relocate", trust=True, cache=tmp_path)


def test_mirror_downloads_each_published_file_once_and_checks_it(tmp_path, experts_dir, monkeypatch):
    import dataclasses

    from dexvil.experts import mirror_experts, store

    published = tmp_path / "published"
    shutil.copytree(experts_dir, published)
    for name, spec in list(TASKS.items()):  # the public URLs, served from this folder
        sources = tuple(dataclasses.replace(e, url=(published / e.relpath).as_uri()) for e in spec.experts)
        monkeypatch.setitem(TASKS, name, dataclasses.replace(spec, experts=sources))
    mirror = mirror_experts(tmp_path / "mirror")
    for entry in MANIFEST:
        assert (mirror / entry.relpath).read_bytes() == (experts_dir / entry.relpath).read_bytes()
    shutil.rmtree(published)
    assert mirror_experts(tmp_path / "mirror") == mirror, "valid files are not read again"
    (mirror / MANIFEST[0].relpath).unlink()
    with pytest.raises(store.ExpertFetchError, match="Could not read .*check the network"):
        mirror_experts(tmp_path / "mirror")
    published.mkdir()
    shutil.copytree(experts_dir, published, dirs_exist_ok=True)
    (published / MANIFEST[0].relpath).write_bytes(b"tampered")
    with pytest.raises(ChecksumError, match=f"{re.escape(MANIFEST[0].relpath)} from .* has sha256 [0-9a-f]{{64}}, expected "
                       f"{MANIFEST[0].sha256}: the file is corrupt or was tampered with; nothing was written"):
        mirror_experts(tmp_path / "mirror")
    assert not (mirror / MANIFEST[0].relpath).exists()


def test_unknown_variant_is_a_clear_error():
    with pytest.raises(ValueError, match="Unknown expert variant 'best'.*hand_dapg, hand_vil, hand_vil_cp"):
        fetch_expert("door", "best")


# ------------------------------------------------------------- expert success
# The README's expert table (dexvil experts eval), seeds 0-49 at the DAPG horizon. hand_vil_cp's door policy is sensitive
# to the env's observation convention (the state before mj_step's last substep), so it guards it.
MEASURED = {
    ("door", "hand_dapg"): 1.00,
    ("hammer", "hand_dapg"): 1.00,
    ("pen", "hand_dapg"): 0.78,
    ("relocate", "hand_dapg"): 1.00,
    ("door", "hand_vil_cp"): 0.86,
}


@pytest.mark.parametrize(("task", "variant"), list(MEASURED))
def test_experts_reproduce_the_measured_success(task, variant):
    expert = load_expert(task, variant)
    results = run_episodes(EnvConfig(task=task, camera=None), expert, range(50), workers=2, progress=False)
    assert [r.seed for r in results] == list(range(50))
    assert summarize(results).success_rate == pytest.approx(MEASURED[task, variant]), SIMULATOR_NOTE


SIMULATOR_NOTE = (f"the expected rates were measured with mujoco 4.0.1 and gymnasium-robotics 1.4.2 (here: mujoco "
                  f"{importlib.metadata.version('mujoco')}, gymnasium-robotics "
                  f"{importlib.metadata.version('gymnasium-robotics')}); another simulator version can change "
                  "the rollouts")
FULL_TABLE = {  # (task, horizon): (hand_dapg, hand_vil_cp), the README's expert table
    ("door", 200): (1.00, 0.86),
    ("hammer", 200): (1.00, 1.00),
    ("pen", 100): (0.78, 0.86),
    ("pen", 200): (0.80, 0.88),
    ("relocate", 200): (1.00, 0.96),
}


@pytest.mark.slow
@pytest.mark.parametrize(("task", "horizon"), list(FULL_TABLE))
def test_full_measured_table(task, horizon):
    config = EnvConfig(task=task, camera=None, horizon=horizon)
    for variant, expected in zip(("hand_dapg", "hand_vil_cp"), FULL_TABLE[task, horizon]):
        results = run_episodes(config, load_expert(task, variant), range(50), workers=2, progress=False)
        assert summarize(results).success_rate == pytest.approx(expected), f"{variant}: {SIMULATOR_NOTE}"
