"""The one rule of the suite's registries (controllers, metrics, RL settings, trajectory sources): an entry records
the module that registered it, which worker processes import to know it too; the same module registering a name
again (a re-import) replaces its entry, a name another module registered is refused."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import replace
from typing import TypeVar

Entry = TypeVar("Entry")


def add(registry: dict, name: str, entry: Entry, module: str | None, what: str, error: type = ValueError) -> Entry:
    """``entry`` (a dataclass with a ``module`` field) under ``name``, as registered by ``module`` (default: the
    caller of the register function that calls this); ``what`` names the kind in the error."""
    entry = replace(entry, module=module or sys._getframe(2).f_globals["__name__"])
    known = registry.get(name)
    if known is not None and known.module != entry.module:
        raise error(f"{what} named {name!r} is registered already (by {known.module or 'the library'})")
    registry[name] = entry
    return entry


def modules_of(entries: Iterable, *known: str) -> list[str]:
    """The modules that registered ``entries``, less those every process imports anyway (``known``: the registry's
    own module, where the library's entries live): what a worker process imports to know them too."""
    return sorted({entry.module for entry in entries} - {"", *known})
