"""Named plug-in points: algorithms, encoders and model types are registered by name and looked up by it.

An entry may name its implementation as "module:attribute", imported on first use, so that registering
the built-ins costs no import of torch, MuJoCo or stable-baselines3 (the CLI lists them before it knows
which one a command needs).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import fields
from typing import Any, Generic, TypeVar

from dexvil.core.errors import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """Entries of one kind ("algorithm", "encoder", "model"), by name, in registration order."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T, *, replace: bool = False) -> T:
        """Add `entry` as `name`; a second entry of the same name is refused unless `replace`."""
        if name in self._entries and not replace:
            raise ConfigError(f"A {self.kind} named {name!r} is already registered: choose another name.")
        self._entries[name] = entry
        return entry

    def get(self, name: str) -> T:
        try:
            return self._entries[name]
        except KeyError:
            raise ConfigError(f"Unknown {self.kind} {name!r}: choose one of {', '.join(self._entries)}.") from None

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)


def check_options(options: type, values: Mapping[str, Any], owner: str) -> None:
    """Refuse a key that a plug-in's options dataclass does not have, in one sentence ("The act policy has no
    option down_dims: its options are …")."""
    known = {item.name for item in fields(options)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"The {owner} has no option {', '.join(unknown)}"
                          f"{': its options are ' + ', '.join(sorted(known)) if known else ''}.")


def resolve(target: str | Callable[..., Any] | type) -> Any:
    """`target` itself, or the attribute that "package.module:attribute" names (imported now)."""
    if not isinstance(target, str):
        return target
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)
