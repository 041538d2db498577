"""Compact-state expert policies: the published DAPG policies, read safely."""

from dexvil.experts.manifest import (
    DEFAULT_VARIANT,
    ExpertFile,
    expert_files,
    expert_variants,
    manifest_entry,
)
from dexvil.experts.pickle_reader import UnsafePickleError, read_mjrl_policy
from dexvil.experts.policy import ChecksumError, ExpertPolicy
from dexvil.experts.store import (
    EXPERTS_URL_ENV,
    ExpertFetchError,
    cache_dir,
    expert_path,
    fetch_expert,
    import_expert,
    load_expert,
    mirror_experts,
)

__all__ = [
    "DEFAULT_VARIANT",
    "EXPERTS_URL_ENV",
    "MANIFEST",
    "VARIANTS",
    "ChecksumError",
    "ExpertFetchError",
    "ExpertFile",
    "ExpertPolicy",
    "UnsafePickleError",
    "cache_dir",
    "expert_path",
    "fetch_expert",
    "import_expert",
    "load_expert",
    "expert_files",
    "expert_variants",
    "manifest_entry",
    "mirror_experts",
    "read_mjrl_policy",
]


def __getattr__(name: str) -> object:
    """`MANIFEST` and `VARIANTS` (earlier releases' names): the registered tasks' experts now."""
    from dexvil.experts import manifest

    return getattr(manifest, name)
