"""The published expert files dexvil knows: where they live and their sha256."""

from __future__ import annotations

from dataclasses import dataclass

from dexvil.errors import ConfigError

_DAPG = "https://raw.githubusercontent.com/aravindr93/hand_dapg/9a1de23df6574e1b94e1da742e3326eb1f61c013/dapg/policies"
_VIL = "https://raw.githubusercontent.com/Divye02/hand_vil/d558764ca3fb3fb4432c555fb03af5ce92eeaa67/expert_policies"

VARIANTS = ("hand_dapg", "hand_vil", "hand_vil_cp")
DEFAULT_VARIANT = "hand_dapg"


@dataclass(frozen=True)
class ExpertFile:
    """One original expert pickle."""

    task: str
    variant: str
    relpath: str
    """Path under a mirror laid out like `shared/experts/` (used with --source)."""
    url: str
    """Public URL at the pinned commit."""
    sha256: str


MANIFEST: tuple[ExpertFile, ...] = (
    ExpertFile("door", "hand_dapg", "hand_dapg/door-v0.pickle", f"{_DAPG}/door-v0.pickle",
               "288dd2131b905e40852d9eb032595bb9b3aa90b0502e9341e6b0e128b803478f"),
    ExpertFile("hammer", "hand_dapg", "hand_dapg/hammer-v0.pickle", f"{_DAPG}/hammer-v0.pickle",
               "14c6b603af09acf87247f8b45d58f9671790d8e4ca0c48c8db5e1f7c98126ef4"),
    ExpertFile("pen", "hand_dapg", "hand_dapg/pen-v0.pickle", f"{_DAPG}/pen-v0.pickle",
               "061dba4907a76b83139ae5a8d0809faa9774dd028d12ce869036b620bd728740"),
    ExpertFile("relocate", "hand_dapg", "hand_dapg/relocate-v0.pickle", f"{_DAPG}/relocate-v0.pickle",
               "41432c3125c97a8eb101d5d482f062b1f9bb72239a3abccae7428ef0e66413fc"),
    ExpertFile("door", "hand_vil", "hand_vil/door.pickle", f"{_VIL}/door.pickle",
               "4936ce21b13fab17c0d31d66cc49747e2642a1d9f1ccc0f724458bcd9eaeb1a5"),
    ExpertFile("hammer", "hand_vil", "hand_vil/hammer.pickle", f"{_VIL}/hammer.pickle",
               "9591718411a834e88f742e5f9dcda38ee6ef68889880f19dc20fd02b580bc68a"),
    ExpertFile("pen", "hand_vil", "hand_vil/pen.pickle", f"{_VIL}/pen.pickle",
               "17a5c7c360745173f1dbaafc9e25e380902b436fbbf5dd75df347ca011fdb4cd"),
    ExpertFile("relocate", "hand_vil", "hand_vil/relocate.pickle", f"{_VIL}/relocate.pickle",
               "a74c0540cefa2fe6a2788ce3ecf8d440236f38c7242c98a80334dafc914d8124"),
    ExpertFile("door", "hand_vil_cp", "hand_vil/door.pickle_cp", f"{_VIL}/door.pickle_cp",
               "6d1398b81aadf8adf593a9e07abf3fb9f9a185d8a34fa9881a9ad9468f3b844b"),
    ExpertFile("hammer", "hand_vil_cp", "hand_vil/hammer.pickle_cp", f"{_VIL}/hammer.pickle_cp",
               "9591718411a834e88f742e5f9dcda38ee6ef68889880f19dc20fd02b580bc68a"),
    ExpertFile("pen", "hand_vil_cp", "hand_vil/pen.pickle_cp", f"{_VIL}/pen.pickle_cp",
               "828861b34b66070197040f75d7a551846fbe68834d7aefa15fd1d6d95a5211fc"),
    ExpertFile("relocate", "hand_vil_cp", "hand_vil/relocate.pickle_cp", f"{_VIL}/relocate.pickle_cp",
               "0a577165c122852af033192a4e693bb2a6f4d237d797a67ef8684bb297b29466"),
)


def manifest_entry(task: str, variant: str = DEFAULT_VARIANT) -> ExpertFile:
    """The manifest entry of (task, variant); a clear error for unknown ones."""
    for entry in MANIFEST:
        if entry.task == task and entry.variant == variant:
            return entry
    tasks = sorted({e.task for e in MANIFEST})
    if task not in tasks:
        raise ConfigError(f"Unknown task {task!r}: choose one of {', '.join(tasks)}.")
    raise ConfigError(f"Unknown expert variant {variant!r}: choose one of {', '.join(VARIANTS)}.")


def entries_with_sha256(sha256: str) -> list[ExpertFile]:
    """Manifest entries whose file has this hash (hammer's hand_vil files share one)."""
    return [entry for entry in MANIFEST if entry.sha256 == sha256]
