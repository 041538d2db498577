"""Fetch, verify, convert and cache expert policies.

Original pickles come from their public URLs (or a mirror: `--source` or
`DEXVIL_EXPERTS_URL`, a URL or a local folder laid out like the manifest's
paths, `hand_dapg/door-v0.pickle`, ...; `mirror_experts` makes one), are
checked against the manifest's sha256, read by the
restricted unpickler and stored as safetensors + JSON under the cache
(`$XDG_CACHE_HOME/dexvil/experts/<variant>/<task>.safetensors`).
"""

from __future__ import annotations

import os
import urllib.error
import urllib.request
from pathlib import Path

from dexvil.core.errors import ConfigError, DexvilError, MissingFileError
from dexvil.core.tasks import get_task
from dexvil.experts.manifest import (
    DEFAULT_VARIANT,
    ExpertFile,
    entries_with_sha256,
    expert_files,
    manifest_entry,
)
from dexvil.experts.pickle_reader import read_mjrl_policy
from dexvil.experts.policy import ChecksumError, ExpertPolicy, sha256_bytes

EXPERTS_URL_ENV = "DEXVIL_EXPERTS_URL"
CACHE_ENV = "DEXVIL_CACHE_DIR"
FORMAT = "dexvil-expert-v1"


class ExpertFetchError(DexvilError):
    """An expert file could not be read from its source."""


def cache_dir() -> Path:
    """`$DEXVIL_CACHE_DIR`, else `$XDG_CACHE_HOME/dexvil`, else `~/.cache/dexvil`."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dexvil"


def expert_path(task: str, variant: str, cache: Path | None = None) -> Path:
    return (cache or cache_dir()) / "experts" / variant / f"{task}.safetensors"


def fetch_expert(
    task: str,
    variant: str = DEFAULT_VARIANT,
    *,
    source: str | None = None,
    cache: Path | None = None,
    force: bool = False,
) -> Path:
    """Make sure the converted expert is cached; download only what is missing or invalid."""
    entry = manifest_entry(task, variant)
    target = expert_path(task, variant, cache)
    if not force and _is_cached(target, entry.sha256):
        return target
    origin = source_location(entry, source)
    _convert(_read_verified(entry, origin), task, variant, origin, target)
    return target


def mirror_experts(folder: Path) -> Path:
    """Download every manifest file from its public URL into `folder`, laid out as a mirror, sha256-checked.

    Files already there with the right sha256 are kept, so a second call reads nothing.
    """
    folder = Path(folder)
    for entry in expert_files():
        target = folder / entry.relpath
        if target.is_file() and sha256_bytes(target.read_bytes()) == entry.sha256:
            continue
        data = _read_verified(entry, entry.url)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".partial")
        partial.write_bytes(data)
        partial.replace(target)
    return folder


def import_expert(
    file: Path, task: str, *, variant: str | None = None, trust: bool = False, cache: Path | None = None
) -> Path:
    """Convert a local mjrl pickle; a file the manifest does not know needs `trust=True`."""
    get_task(task)
    file = Path(file)
    data = file.read_bytes()
    digest = sha256_bytes(data)
    known = [entry for entry in entries_with_sha256(digest) if entry.task == task]
    if variant is not None and variant in {e.variant for e in _task_entries(task)}:
        expected = manifest_entry(task, variant).sha256
        if digest != expected:
            raise ChecksumError(
                f"{file} has sha256 {digest}, but the {variant} {task} expert has {expected}: "
                "the file is not that expert (or was modified); import it under another --variant name with --trust."
            )
    elif not known and not trust:
        raise ChecksumError(
            f"{file} has sha256 {digest}, which matches no published {task} expert in dexvil's manifest: "
            "pass --trust to import it anyway."
        )
    variant = variant or (known[0].variant if known else "custom")
    target = expert_path(task, variant, cache)
    _convert(data, task, variant, str(file.resolve()), target)
    return target


def load_expert(
    task: str, variant: str = DEFAULT_VARIANT, *, source: str | None = None, cache: Path | None = None
) -> ExpertPolicy:
    """The expert of `task`: from the cache, fetched and verified first if needed.

    Variants outside the manifest (imported with --trust) are only read from the cache.
    """
    if variant in {e.variant for e in _task_entries(task)}:
        return ExpertPolicy.load(fetch_expert(task, variant, source=source, cache=cache))
    path = expert_path(task, variant, cache)
    if not path.is_file():
        raise MissingFileError(
            f"No {variant!r} expert for {task} in {path.parent}: import one with `dexvil experts import`."
        )
    return ExpertPolicy.load(path)


def source_location(entry: ExpertFile, source: str | None = None) -> str:
    """Where to read `entry` from: `source`, else $DEXVIL_EXPERTS_URL, else its public URL."""
    base = source or os.environ.get(EXPERTS_URL_ENV)
    if not base:
        return entry.url
    if "://" in base:
        return f"{base.rstrip('/')}/{entry.relpath}"
    return str(Path(base) / entry.relpath)


def _task_entries(task: str) -> list[ExpertFile]:
    return [entry for entry in expert_files() if entry.task == task]


def _read_verified(entry: ExpertFile, origin: str) -> bytes:
    """`entry`'s bytes from `origin`, refused unless their sha256 is the manifest's (nothing is written then)."""
    data = _read_source(origin)
    if sha256_bytes(data) != entry.sha256:
        raise ChecksumError(
            f"{entry.relpath} from {origin} has sha256 {sha256_bytes(data)}, expected {entry.sha256}: "
            "the file is corrupt or was tampered with; nothing was written. Check the source."
        )
    return data


def _read_source(location: str) -> bytes:
    try:
        if "://" not in location:
            return Path(location).read_bytes()
        with urllib.request.urlopen(location, timeout=60) as response:
            return response.read()
    except (OSError, urllib.error.URLError) as error:
        raise ExpertFetchError(
            f"Could not read {location} ({error}); check the network or point {EXPERTS_URL_ENV} "
            "(or --source) at a local copy of the expert files."
        ) from error


def _is_cached(target: Path, sha256: str) -> bool:
    try:
        policy = ExpertPolicy.load(target)
    except Exception:  # missing, modified or unreadable: any of these means fetch again
        return False
    return policy.metadata.get("source_sha256") == sha256 and policy.metadata.get("format") == FORMAT


def _convert(data: bytes, task: str, variant: str, origin: str, target: Path) -> None:
    spec = get_task(task)
    weights = read_mjrl_policy(data)
    metadata = {
        "format": FORMAT,
        "task": task,
        "variant": variant,
        "source": origin,
        "source_sha256": sha256_bytes(data),
    }
    policy = ExpertPolicy.from_mjrl_weights(weights, metadata)
    if (policy.state_dim, policy.action_dim) != (spec.state_dim, spec.action_dim):
        raise ConfigError(
            f"This policy maps {policy.state_dim}-dim states to {policy.action_dim}-dim actions, "
            f"but {task} needs {spec.state_dim} → {spec.action_dim}: it is not a {task} expert."
        )
    policy.save(target)
