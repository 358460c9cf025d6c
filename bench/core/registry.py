"""A generic registry of named entries with lazy ``"module:attr"`` targets, collision errors, an
entry-point group and did-you-mean suggestions (after lm-evaluation-harness's ``Registry``). Listing
entries imports nothing; entry points are read (not imported) on first use.

The one look-up rule of svrbench: methods, datasets and CLI commands are instances of it."""

from __future__ import annotations

import difflib
import importlib
from typing import Callable, Generic, Iterator, TypeVar

from svrbench.bench.core.errors import InputError

T = TypeVar("T")


def import_target(target: str, where: str) -> object:
    """The object named by ``"package.module:attr"``; InputError naming ``where`` when it cannot be imported."""
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise InputError(where, f"target {target!r} must look like 'package.module:attr'")
    try:
        obj = importlib.import_module(module)
    except ImportError as e:
        raise InputError(where, f"cannot import {module!r}: {e}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise InputError(where, f"{module!r} has no attribute {attr!r}") from None
    return obj


def suggest(name: object, known, what: str = "") -> str:
    """``"; did you mean 'x'?"`` for the closest of ``known``, else ``"; known: a, b, ..."`` (the one
    did-you-mean rule; ``what`` prefixes the list, e.g. ``"options"``)."""
    known = list(known)
    near = difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
    if near:
        return f"; did you mean {near[0]!r}?"
    return f"; known{' ' + what if what else ''}: {', '.join(sorted(known)) or '(none)'}"


class Registry(Generic[T]):
    """``kind`` names what is registered ("method", "dataset", "protocol", "command") in messages.
    Values are entries of type ``T`` (e.g. a spec, or a ``"module:attr"`` string); ``describe(value)``
    says where an entry comes from in collision errors (default: its repr)."""

    def __init__(self, kind: str, entries: dict[str, T] | None = None,
                 describe: Callable[[T], str] = repr):
        self.kind = kind
        self.describe = describe
        self._entries: dict[str, T] = {}
        self._groups: dict[str, Callable] = {}  # entry-point group -> make(ep) -> T, read on first use
        for name, value in (entries or {}).items():
            self.register(name, value)

    def register(self, name: str, value: T, replace: bool = False) -> None:
        """Add ``name``; the same name with another value raises InputError unless ``replace``."""
        if name in self._entries and not replace and self._entries[name] != value:
            raise InputError(f"{self.kind} registry",
                             f"{self.kind} {name!r} from {self.describe(value)} collides with the "
                             f"{self.describe(self._entries[name])} already registered; choose another name")
        self._entries[name] = value

    def add_entry_points(self, group: str, make: Callable[[object], T]) -> None:
        """Register every entry point of ``group`` as ``make(ep)`` on first use (their targets are not
        imported; a name that is already registered raises the collision error then)."""
        self._groups[group] = make

    def _read_entry_points(self) -> None:
        if not self._groups:
            return
        from importlib.metadata import entry_points

        groups, self._groups = self._groups, {}
        for group, make in groups.items():
            for ep in entry_points(group=group):
                self.register(ep.name, make(ep))

    def __contains__(self, name: object) -> bool:
        self._read_entry_points()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        self._read_entry_points()
        return iter(list(self._entries))

    def __len__(self) -> int:
        self._read_entry_points()
        return len(self._entries)

    def names(self) -> list[str]:
        self._read_entry_points()
        return sorted(self._entries)

    def items(self):
        self._read_entry_points()
        return list(self._entries.items())

    def values(self) -> list[T]:
        self._read_entry_points()
        return list(self._entries.values())

    def suggestion(self, name: str) -> str:
        """``"; did you mean 'x'?"`` for the closest name, else ``"; known: a, b, ..."``."""
        return suggest(name, self.names())

    def get(self, name: str, where: str | None = None) -> T:
        """The entry; InputError naming ``where`` (default: the kind) with a did-you-mean when unknown."""
        self._read_entry_points()
        try:
            return self._entries[name]
        except KeyError:
            raise InputError(where or self.kind, f"unknown {self.kind} {name!r}{self.suggestion(name)}") from None

    def load(self, name: str, where: str | None = None) -> object:
        """The imported object of an entry whose value is a ``"module:attr"`` string."""
        return import_target(str(self.get(name, where)), f"{self.kind} {name}")
