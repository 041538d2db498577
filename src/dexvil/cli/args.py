"""argparse flags built from config dataclasses: one flag per field, its docstring the help, its default the field's.

A field's type picks the flag's kind: bool (`--x`, or `--no-x` when it defaults to True), `Literal[...]`
(choices), int/float/str/Path, `tuple[int, ...]` (comma-separated) and `X | None`; a nested dataclass
contributes its own fields. Metadata may rename the flag ("flag"), map choices to values ("choices":
{"jsonl": False, ...}), take choices from a function ("choices_from": "module:function"), make a tuple field
a repeatable flag ("repeat": True) or one of several values ("nargs": "+"), make a field positional
("positional": True), name its value in the help ("metavar"), or name a parser ("parse": "workers" takes a
number or auto, auto by default on the command line). Policy classes (and encoders) that share an
option name share its flag (`--horizon` of diffusion and act): only the chosen one reads it.
"""

from __future__ import annotations

import argparse
import ast
import functools
import inspect
import itertools
import textwrap
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import MISSING, Field, fields, is_dataclass
from typing import Any

from dexvil.core.config import stored_fields
from dexvil.core.registry import resolve
from dexvil.execution.workers import available_cores


def worker_count(value: str) -> int:
    """A number of worker processes, or auto (this machine's cores)."""
    if value == "auto":
        return available_cores()
    try:
        count = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of workers or auto, got {value!r}") from None
    if count < 1:
        raise argparse.ArgumentTypeError(f"workers must be at least 1, got {count}")
    return count


_PARSERS = {"workers": (worker_count, "auto")}


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass's source (and its dataclass bases'), joined into one line."""
    docs: dict[str, str] = {}
    for base in cls.__mro__[:0:-1]:
        if is_dataclass(base):
            docs |= field_docs(base)
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    for node, following in itertools.pairwise(body):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant) and isinstance(following.value.value, str)):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def dest(field: Field) -> str:
    return field.metadata.get("flag", field.name).replace("-", "_")


def add_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type, *, skip: tuple[str, ...] = (),
              taken: set[str] | None = None, suppress_default: bool = False, require: bool = False) -> set[str]:
    """Add a flag for each field of `cls` (not in `skip`, nor already `taken`); returns the dests now taken.

    Fields without a default are checked by `build`, so a `--config` file may supply them, unless `require`
    makes them required flags (a command without --config). `suppress_default` leaves a flag out of the
    namespace unless given (options that only some choice uses).
    """
    taken = set() if taken is None else taken
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for field in fields(cls):
        hint = hints[field.name]
        if not field.init or field.name in skip or _is_mapping(hint):
            continue
        if is_dataclass(hint):
            add_flags(parser, hint, skip=skip, taken=taken, suppress_default=suppress_default, require=require)
            continue
        name = dest(field)
        if name in taken:
            continue
        taken.add(name)
        _add(parser, field, hint, name, docs.get(field.name, ""), suppress_default, require)
    return taken


def _add(parser: Any, field: Field, hint: Any, name: str, doc: str, suppress_default: bool, require: bool) -> None:
    flag = "--" + name.replace("_", "-")
    default, shown = _default(field), None  # `shown`: the default as the help writes it, where it is not the value
    metadata = field.metadata
    if "choices" in metadata:
        default = {value: label for label, value in metadata["choices"].items()}.get(default, default)
        extra: dict[str, Any] = {"choices": list(metadata["choices"])}
    elif metadata.get("parse") in _PARSERS:
        parse, default = _PARSERS[metadata["parse"]]
        extra, shown = {"type": parse}, f"{default}, {available_cores()} here"
    elif _base(hint) is bool:
        if default is True:
            flag, doc = "--no-" + name.replace("_", "-"), f"turn off (on by default): {doc}"
        extra = {"action": "store_false" if default is True else "store_true"}
    else:
        extra = _values(metadata, hint)
        if isinstance(default, tuple):
            separator = " " if "nargs" in extra else ", " if extra.get("action") == "append" else ","
            shown = separator.join(map(str, default))
    quiet = default in (None, MISSING, "", ()) or extra.get("action") in ("store_true", "store_false")
    text = (doc or name).replace("%", "%%") + ("" if quiet else f" (default: {shown or default})")
    if "metavar" in metadata:
        extra["metavar"] = metadata["metavar"]
    if metadata.get("positional"):
        parser.add_argument(name, help=text, **extra)
        return
    if require and default is MISSING:
        extra["required"] = True
    if extra.get("action") == "append" or "nargs" in extra:
        default = MISSING  # `build` takes the field's own default when the flag is not given
    parser.add_argument(flag, dest=name, help=text,
                        default=argparse.SUPPRESS if suppress_default else (None if default is MISSING else default),
                        **extra)


def _values(metadata: Mapping[str, Any], hint: Any) -> dict[str, Any]:
    """argparse's arguments for a field that takes values: their type or choices, and how many (a tuple field:
    several after the flag with "nargs", the flag repeated with "repeat", else comma-separated)."""
    base = _base(hint)
    many = typing.get_origin(base) is tuple
    item = typing.get_args(base)[0] if many else base
    if many and "nargs" not in metadata and not metadata.get("repeat"):
        return {"type": _comma_separated(item), "metavar": "N,N,…"}
    if "choices_from" in metadata:
        values: dict[str, Any] = {"choices": list(resolve(metadata["choices_from"])())}
    elif typing.get_origin(item) is typing.Literal:
        values = {"choices": list(typing.get_args(item))}
    else:
        values = {"type": item}
    if "nargs" in metadata:
        values["nargs"] = metadata["nargs"]
    elif metadata.get("repeat"):
        values["action"] = "append"
    return values


def _comma_separated(item: type):
    """A parser of "a,b,c" into a tuple of `item`s."""
    def parse(text: str) -> tuple:
        try:
            return tuple(item(value) for value in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {item.__name__}s, got {text!r}") from None

    return parse


def build(cls: type, namespace: argparse.Namespace, *, overrides: Mapping[str, Any] | None = None) -> Any:
    """An instance of `cls` from the flags `add_flags` made (nested dataclasses too)."""
    hints = typing.get_type_hints(cls)
    values = dict(overrides or {})
    for field in fields(cls):
        if not field.init or field.name in values:
            continue
        hint = hints[field.name]
        if is_dataclass(hint):
            values[field.name] = build(hint, namespace)
            continue
        name = dest(field)
        if not hasattr(namespace, name) or _is_mapping(hint):
            continue  # left to the dataclass's default (a field this command does not show)
        value = getattr(namespace, name)
        if value is None and field.default is MISSING and field.default_factory is MISSING:
            raise argparse.ArgumentTypeError(_required(name))
        if value is None and (field.metadata.get("repeat") or "nargs" in field.metadata):
            if field.default is MISSING:
                raise argparse.ArgumentTypeError(_required(name))
            continue  # not given: the field's default
        if isinstance(value, list):
            value = tuple(value)
        values[field.name] = field.metadata["choices"][value] if "choices" in field.metadata else value
    return cls(**values)


def flag_values(*parts: tuple[type, Mapping[str, Any]]) -> dict[str, Any]:
    """The namespace values that would build each part: a dataclass and its values as `asdict` wrote them (for
    `--config`: a run's stored settings as defaults). Fields a part lacks keep their flag's default, so a run
    stored by an older dexvil that did not record a required field (a BC run's dataset) still gives its other
    settings; `build` asks for the rest.
    """
    return {name: value for cls, stored in parts for name, value in _flag_values(cls, stored_fields(cls, stored))}


def flag_names(cls: type, skip: tuple[str, ...] = ()) -> set[str]:
    """The dests of the flags `add_flags` makes for `cls` (nested dataclasses' too), less `skip`."""
    hints = typing.get_type_hints(cls)
    names: set[str] = set()
    for field in fields(cls):
        if field.init and field.name not in skip and not _is_mapping(hints[field.name]):
            names |= flag_names(hints[field.name], skip) if is_dataclass(hints[field.name]) else {dest(field)}
    return names


def _flag_values(cls: type, present: Mapping[str, Any]) -> Iterator[tuple[str, Any]]:
    """(its flag's dest, the flag's value) of each field of `cls` in `present`."""
    hints = typing.get_type_hints(cls)
    for field in fields(cls):
        if field.name not in present:
            continue
        value, hint = present[field.name], hints[field.name]
        if is_dataclass(hint):
            yield from _flag_values(hint, {f.name: getattr(value, f.name) for f in fields(value)})
        elif "choices" in field.metadata:
            yield dest(field), {v: label for label, v in field.metadata["choices"].items()}[value]
        elif not _is_mapping(hint):
            yield dest(field), value


def _default(field: Field) -> Any:
    if field.default is not MISSING:
        return field.default
    return MISSING if field.default_factory is MISSING else field.default_factory()


def _base(hint: Any) -> Any:
    """`X` of `X | None`."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        rest = [arg for arg in typing.get_args(hint) if arg is not type(None)]
        return rest[0] if len(rest) == 1 else str
    return hint


def _is_mapping(hint: Any) -> bool:
    return typing.get_origin(hint) in (Mapping, dict) or hint in (Mapping, dict)


def _required(name: str) -> str:
    return f"--{name.replace('_', '-')} is required (or give --config, or --resume a run in --out)"
