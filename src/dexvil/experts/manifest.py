"""The published expert files dexvil knows: every registered task's `experts` (`dexvil.core.tasks`)."""

from __future__ import annotations

from dataclasses import dataclass

from dexvil.core.errors import ConfigError
from dexvil.core.tasks import DEFAULT_VARIANT, TASKS, get_task


@dataclass(frozen=True)
class ExpertFile:
    """One original expert pickle of one task."""

    task: str
    variant: str
    relpath: str
    """Path under a mirror laid out like `shared/experts/` (used with --source)."""
    url: str
    """Public URL at the pinned commit."""
    sha256: str


def expert_files() -> tuple[ExpertFile, ...]:
    """Every registered task's expert files."""
    return tuple(ExpertFile(spec.name, source.variant, source.relpath, source.url, source.sha256)
                 for spec in TASKS.values() for source in spec.experts)


def expert_variants() -> tuple[str, ...]:
    """The expert variants of the registered tasks, in the order the tasks name them."""
    return tuple(dict.fromkeys(entry.variant for entry in expert_files()))


def manifest_entry(task: str, variant: str = DEFAULT_VARIANT) -> ExpertFile:
    """The manifest entry of (task, variant); a clear error for unknown ones."""
    spec = get_task(task)
    for source in spec.experts:
        if source.variant == variant:
            return ExpertFile(task, source.variant, source.relpath, source.url, source.sha256)
    known = ", ".join(source.variant for source in spec.experts) or "none published"
    raise ConfigError(f"Unknown expert variant {variant!r} for {task}: choose one of {known}.")


def entries_with_sha256(sha256: str) -> list[ExpertFile]:
    """Manifest entries whose file has this hash (hammer's hand_vil files share one)."""
    return [entry for entry in expert_files() if entry.sha256 == sha256]


def __getattr__(name: str) -> object:
    """`MANIFEST` and `VARIANTS`, the names earlier releases exported, as the registered tasks give them now."""
    if name == "MANIFEST":
        return expert_files()
    if name == "VARIANTS":
        return expert_variants()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
