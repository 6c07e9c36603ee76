"""Where the car-following filter's trajectories come from: a :class:`TrajectorySource` reads a file into
validated trajectory documents in the I-24 MOTION schema (:data:`carl_lib.i24.reader.REQUIRED`; :func:`validate`
checks one), one at a time. I-24 MOTION's day files (a JSON array) are the one registered here; a converter from
another data set is one function and one :func:`register_source`, chosen by the profile's ``i24.source``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from carl_lib.i24.reader import I24FormatError, iter_documents, split_offset, validate
from carl_lib.registry import add, modules_of

__all__ = ["SOURCES", "I24FormatError", "TrajectorySource", "get_source", "register_source", "validate"]


def _one_pass(path: Path) -> int | None:
    return None


@dataclass(frozen=True)
class TrajectorySource:
    """One kind of trajectory file."""

    name: str
    documents: Callable[[Path, tuple[int, int] | None], Iterator[dict]]
    """(file, byte span or None) -> validated documents, in file order; a malformed one raises
    :class:`I24FormatError` (document index, byte offset), after which the filter keeps what it staged before."""
    split: Callable[[Path], int | None] = _one_pass
    """A byte offset where the file splits into two spans read by two processes (the first ends before it, the
    second starts after it), or None: one pass."""
    description: str = ""
    module: str = ""
    """The module that registered it, which the filter's worker process imports (set by :func:`register_source`)."""


SOURCES: dict[str, TrajectorySource] = {}
"""The registered sources by name."""


def register_source(source: TrajectorySource, module: str | None = None) -> TrajectorySource:
    """Make ``source`` one that ``i24.source`` can name, as registered by ``module`` (default: the caller's
    module, which the filter's worker imports); refuses a name another module registered. The same module
    registering it again (a re-import) replaces it."""
    return add(SOURCES, source.name, source, module, "a trajectory source")


def get_source(name: str) -> TrajectorySource:
    try:
        return SOURCES[name]
    except KeyError:
        raise ValueError(
            f"unknown trajectory source {name!r} (i24.source); sources: {sorted(SOURCES)} "
            "(add one with carl_lib.i24.sources.register_source)"
        ) from None


def worker_modules(name: str) -> list[str]:
    """The module a worker process imports so that it knows the source ``name``."""
    return modules_of([get_source(name)], __name__)


register_source(
    TrajectorySource(
        "i24_motion", iter_documents, split_offset, "I-24 MOTION day files: one JSON array of trajectory documents"
    )
)
