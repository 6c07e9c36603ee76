"""The bounds on what a file or value handed to the suite may make it allocate, and the bounded readers that check
them before anything is allocated.

Each bound is generous for what the suite writes and reads (a policy zip is about 100 kB, a model ``.npz`` 20 kB,
a profile a few kB nested four deep, the paper's rollout 22 vehicles x 17,500 steps), and small enough that a file
built to exhaust memory or the stack is refused in one line that names the file, the entry and the bound. The
readers here are the only ones the suite uses on such files: zip members (:func:`read_member`), ``.npz`` arrays
(:func:`read_npz`) and JSON (:func:`loads_json`, :class:`JsonDepth`); the profile's YAML is bounded where it is
parsed (:mod:`carl_lib.config.loader`), the configuration's sizes where its sections are built
(:mod:`carl_lib.config.sections`).
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

# --- values and profiles ---
MAX_QUOTED_CHARS = 200
"""An error quotes at most this much of a value (a value can be megabytes: aliases, a pasted array)."""
MAX_PROFILE_BYTES = 1_000_000
"""The largest profile file read: the suite's own are a few kB."""
MAX_YAML_ALIASES = 16
"""YAML aliases a profile may use; each can stand for a whole tree, so that a few hundred bytes expand to
gigabytes once traversed (the suite's own profiles use none)."""
MAX_YAML_DEPTH = 64
"""Levels of nested YAML collections a profile may hold (the suite's nest at most five deep); PyYAML builds a
nested collection by recursion, so 300,000 ``[`` in a 600 kB file would end in a RecursionError."""
MAX_SEEDS = 10_000
"""Seeds one command may ask for: each is a rollout per method and penetration (the paper's grid uses 10)."""
MAX_GRID_TASKS = 100_000
"""Rollouts one grid may hold (the paper profile's Table II grid holds about a thousand)."""

# --- the sizes a configuration makes a rollout allocate ---
MAX_N_VEHICLES = 10_000
"""Vehicles on one ring (the paper's: 22)."""
MAX_TOTAL_STEPS = 10_000_000
"""Steps of one rollout (the paper's: 17,500; Fig. 4's 36,000): 11.6 days of 0.1 s steps."""
MIN_STEP_S = 0.001
"""The shortest simulation step: SUMO's (it refuses a shorter one)."""
MAX_STEP_S = 1.0
"""The longest simulation step: the Euler update of 1 s is already coarse for car following (the paper: 0.1)."""
MAX_RECORDING_BYTES = 2 << 30
"""Memory one ring's recording may take: 2 GiB, so that two workers, each with its trajectory table beside its
arrays, stay within a 24 GiB machine (the paper's rollout records 18 MB)."""
RECORDED_BYTES_PER_VEHICLE_STEP = 48
"""A recorded step of one vehicle: five float64 states and a flag, with room for the table written from them."""
SUMMARY_BYTES_PER_VEHICLE_STEP = 2
"""The speed summary kept of every step beside a windowed recording (one float64 every five steps)."""

MAX_SYNTHETIC_MINUTES = 24 * 60
"""The longest synthetic stand-in I-24 day: a day (the suite's is 10 minutes, the benchmark's longest 70)."""

# --- model files ---
MAX_MODEL_FILE_BYTES = 256 << 20
"""The largest policy zip or model ``.npz`` opened: 256 MiB (the suite's are below 200 kB); a zip's directory is
parsed whole on opening, so a file of millions of empty entries would fill memory before any member is read."""
MAX_ZIP_MEMBERS = 1024
"""Entries of a policy zip or model ``.npz`` (the suite's hold at most a dozen)."""
MAX_MEMBER_BYTES = 64 << 20
"""The inflated size of one zip member (a policy's ``policy.pth`` or ``data``, one array of an ``.npz``): 64 MiB,
against a few hundred kB the largest of the suite's; a member that inflates to more than it declares is caught by
the bounded read."""
MAX_NPY_HEADER_BYTES = 10_000
"""An ``.npy`` entry's header (numpy's own bound)."""
MAX_JSON_DEPTH = 64
"""Levels of nested JSON arrays and objects (a policy's ``data``, an I-24 document, a manifest: at most five);
Python's and ijson's parsers need stack or memory that grows with the depth."""
MAX_ACTION_BOUND = 100.0
"""The largest acceleration bound (m/s^2) a policy file may record: ten times gravity (the suite's: 1 and 3)."""


class LimitError(ValueError):
    """A file or value over one of the bounds; the message names the file, the entry and the bound."""


def check_file_size(path: Path, limit: int = MAX_MODEL_FILE_BYTES) -> None:
    """Refuse a file larger than ``limit`` bytes before it is opened."""
    size = Path(path).stat().st_size
    if size > limit:
        raise LimitError(f"{path} is {size:,} bytes: a model file may hold at most {limit:,}")


def checked_zip(zf: zipfile.ZipFile, path: Path) -> list[zipfile.ZipInfo]:
    """The entries of an opened zip, at most :data:`MAX_ZIP_MEMBERS` of them, each declaring at most
    :data:`MAX_MEMBER_BYTES` inflated."""
    infos = zf.infolist()
    if len(infos) > MAX_ZIP_MEMBERS:
        raise LimitError(f"{path}: {len(infos):,} entries, more than the {MAX_ZIP_MEMBERS:,} a model file may hold")
    for info in infos:
        if info.file_size > MAX_MEMBER_BYTES:
            raise LimitError(
                f"{path}: entry {info.filename[:100]!r} inflates to {info.file_size:,} bytes, more than the "
                f"{MAX_MEMBER_BYTES:,} an entry may hold"
            )
    return infos


def bounded_read(stream, n: int, path: Path, entry: str) -> bytes:
    """At most ``n`` bytes of ``stream``; more than that is an error (a member inflating past what it declares)."""
    data = stream.read(n + 1)
    if len(data) > n:
        raise LimitError(f"{path}: entry {entry[:100]!r} inflates to more than {n:,} bytes, more than it declares")
    return data


def read_member(zf: zipfile.ZipFile, name: str, path: Path) -> bytes:
    """The bytes of member ``name``, read no further than its declared size and :data:`MAX_MEMBER_BYTES`."""
    info = zf.getinfo(name)
    checked_zip(zf, path)
    with zf.open(info) as stream:
        return bounded_read(stream, min(info.file_size, MAX_MEMBER_BYTES), path, name)


def _npy_header(stream, path: Path, entry: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of an ``.npy`` stream, its array's size checked before anything is read."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(stream, max_header_size=MAX_NPY_HEADER_BYTES)
        elif version == (2, 0):
            shape, fortran, dtype = fmt.read_array_header_2_0(stream, max_header_size=MAX_NPY_HEADER_BYTES)
        else:
            raise ValueError(f"npy format version {version[0]}.{version[1]}, not 1.0 or 2.0")
    except (ValueError, EOFError, SyntaxError) as err:
        raise LimitError(f"{path}: entry {entry!r} is not a readable array ({str(err)[:120]})") from None
    if dtype.hasobject:
        raise LimitError(f"{path}: entry {entry!r} holds Python objects, which a model file never does")
    nbytes = math.prod(int(n) for n in shape) * dtype.itemsize
    if nbytes > MAX_MEMBER_BYTES:
        raise LimitError(
            f"{path}: entry {entry!r} declares an array of shape {tuple(shape)} ({nbytes:,} bytes), more than the "
            f"{MAX_MEMBER_BYTES:,} an entry may hold"
        )
    return shape, fortran, dtype


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file by name, as ``np.load(allow_pickle=False)`` gives them, each entry's declared
    size and array header checked against the bounds before its array is allocated; an entry shorter than its
    header says is an error naming it (``zipfile.BadZipFile`` and ``OSError`` are left to the caller)."""
    path = Path(path)
    check_file_size(path)
    arrays = {}
    with zipfile.ZipFile(path) as zf:
        for info in checked_zip(zf, path):
            entry = info.filename
            if not entry.endswith(".npy"):
                raise LimitError(f"{path}: entry {entry[:100]!r} is not an array (.npy)")
            with zf.open(info) as stream:
                shape, fortran, dtype = _npy_header(stream, path, entry)
                count = math.prod(int(n) for n in shape)
                data = bounded_read(stream, count * dtype.itemsize, path, entry)
            if len(data) != count * dtype.itemsize:
                raise LimitError(
                    f"{path}: entry {entry!r} holds {len(data):,} bytes of an array of {count * dtype.itemsize:,} "
                    "(truncated)"
                )
            array = np.frombuffer(data, dtype=dtype, count=count).copy()  # writable and aligned, as np.load's
            array = array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)
            arrays[entry[: -len(".npy")]] = array
    return arrays


class JsonDepth:
    """The nesting depth of JSON text fed in pieces, computed with array operations on the positions of its quotes,
    backslashes and brackets (no parser, no recursion): :meth:`feed` says where the text first nests deeper than
    ``limit``, before a parser builds it.

    A quote opens or closes a string unless an odd run of backslashes precedes it; a bracket counts where no
    string is open. A backslash outside a string (not JSON) can only hide brackets after it, which the parser never
    reaches: it refuses the text at the backslash."""

    def __init__(self, limit: int = MAX_JSON_DEPTH) -> None:
        self.limit, self.depth, self.offset = limit, 0, 0
        self.in_string, self.backslashes = False, 0
        """Whether a string is open at the end of the text fed so far, and the run of backslashes it ends with."""

    def feed(self, data: bytes) -> int | None:
        """The offset (from the start of the whole text) of the bracket in ``data`` that nests deeper than the
        limit, or None when ``data`` stays within it."""
        a = np.frombuffer(data, dtype=np.uint8)
        if not len(a):
            return None
        quotes = np.flatnonzero(a == 0x22)
        slashes = np.flatnonzero(a == 0x5C)
        ends, lengths = self._runs(slashes)
        if len(quotes) and (len(ends) or self.backslashes):  # drop the escaped quotes
            k = np.minimum(np.searchsorted(ends, quotes - 1), max(len(ends) - 1, 0))
            before = np.where(ends[k] == quotes - 1, lengths[k], 0) if len(ends) else np.zeros_like(quotes)
            before[quotes == 0] = self.backslashes
            quotes = quotes[before % 2 == 0]
        folded = a | 0x20  # "[" and "{" fold to "{", "]" and "}" to "}"
        brackets = np.flatnonzero((folded == 0x7B) | (folded == 0x7D))
        open_string = (np.searchsorted(quotes, brackets) + self.in_string) % 2 == 1
        steps = np.where(open_string, 0, np.where(folded[brackets] == 0x7B, 1, -1))
        depth = self.depth + np.cumsum(steps)
        over = np.flatnonzero(depth > self.limit)
        if len(over):
            return self.offset + int(brackets[over[0]])
        self.depth = int(depth[-1]) if len(depth) else self.depth
        self.in_string = bool((self.in_string + len(quotes)) % 2)
        self.backslashes = int(lengths[-1]) if len(ends) and ends[-1] == len(a) - 1 else 0
        self.offset += len(a)
        return None

    def _runs(self, slashes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where each run of backslashes ends and how long it is, the first counting the ones the last piece ended
        with when it starts this one."""
        if not len(slashes):
            return slashes, slashes
        breaks = np.flatnonzero(np.diff(slashes) != 1)
        starts = np.concatenate(([slashes[0]], slashes[breaks + 1]))
        ends = np.concatenate((slashes[breaks], [slashes[-1]]))
        lengths = ends - starts + 1
        if starts[0] == 0:
            lengths[0] += self.backslashes
        return ends, lengths


JSON_PIECE_BYTES = 1 << 20
"""Bytes of JSON text checked at a time (the check's arrays take some 40 bytes a byte)."""


def loads_json(text: bytes | str, where: str) -> Any:
    """``json.loads(text)`` once the text is known to nest at most :data:`MAX_JSON_DEPTH` levels; ``where`` names
    the file (and entry) in the error."""
    data = text.encode() if isinstance(text, str) else bytes(text)
    depth = JsonDepth()
    for start in range(0, len(data), JSON_PIECE_BYTES):
        at = depth.feed(data[start : start + JSON_PIECE_BYTES])
        if at is not None:
            raise LimitError(f"{where}: JSON nested more than {MAX_JSON_DEPTH} levels deep (at byte {at:,})")
    return json.loads(text)


def recording_bytes(n_vehicles: int, total_steps: int, window_steps: int | None) -> int:
    """The memory one ring's rollout records: every step of every vehicle (``window_steps`` None, a full
    trajectory), or the metric window's ``window_steps`` and the speed summary of every step."""
    if window_steps is None:
        return n_vehicles * (total_steps + 1) * RECORDED_BYTES_PER_VEHICLE_STEP
    return n_vehicles * (
        (window_steps + 2) * RECORDED_BYTES_PER_VEHICLE_STEP + (total_steps + 1) * SUMMARY_BYTES_PER_VEHICLE_STEP
    )
