"""Streaming reader of I-24 MOTION day files (a JSON array of trajectory documents).

The file is read in blocks of whole documents (cut at a document's opening, :data:`SPLIT_PATTERN`), each decoded
by msgspec into typed structs (:class:`Trajectory`: the schema's types checked as it decodes, in compiled code) and
then checked as arrays (lengths, direction, increasing and finite time stamps): from the whole file or from a byte
span of it that starts and ends at a document boundary (:func:`split_offset`, for the filter's two processes).
:func:`flatten` and :func:`iter_chunks` give ``carl_compat`` its point chunks.

A block that fails to decode or to pass the checks is read again, from its first document to the end, with ijson
and :func:`validate` one document at a time: a malformed document or a truncated file raises
:class:`I24FormatError` with the document index, byte offset and reason (the filter keeps the chunks it staged
before it), and a cut that fell inside a document (a nested object opening with ``"_id"``) costs speed, not data.
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from carl_lib.limits import MAX_JSON_DEPTH, JsonDepth

REQUIRED = {
    "_id": dict,
    "timestamp": list,
    "x_position": list,
    "y_position": list,
    "direction": int,
    "coarse_vehicle_class": int,
    "length": (int, float),
    "width": (int, float),
    "height": (int, float),
    "first_timestamp": (int, float),
    "last_timestamp": (int, float),
}


class I24FormatError(ValueError):
    """A document or the file is not valid I-24 MOTION data; says where and why."""

    def __init__(self, reason: str, document: int, offset: int | None) -> None:
        where = f"document {document}" + (f" (near byte {offset})" if offset is not None else "")
        super().__init__(f"{where}: {reason}")
        self.document, self.offset, self.reason = document, offset, reason

    def __reduce__(self):  # rebuilt from its parts in the process it is sent to (a staging worker's error)
        return type(self), (self.reason, self.document, self.offset)


def validate(doc: Any) -> str | None:
    """Why ``doc`` is not a valid trajectory document, or None if it is (its samples then become float arrays)."""
    if not isinstance(doc, dict):
        return f"expected a trajectory object, got {type(doc).__name__}"
    for key, kind in REQUIRED.items():
        if key not in doc:
            return f"missing field {key!r}"
        if not isinstance(doc[key], kind) or isinstance(doc[key], bool):
            return f"field {key!r} has type {type(doc[key]).__name__}"
    if not isinstance(doc["_id"].get("$oid"), str):
        return "field '_id' has no '$oid' string"
    n = len(doc["timestamp"])
    if n == 0:
        return "empty trajectory"
    if len(doc["x_position"]) != n or len(doc["y_position"]) != n:
        lengths = f"{n}, {len(doc['x_position'])}, {len(doc['y_position'])}"
        return f"timestamp, x_position and y_position differ in length ({lengths})"
    if doc["direction"] not in (-1, 1):
        return f"direction must be -1 or 1, got {doc['direction']}"
    for key in ("timestamp", "x_position", "y_position"):  # converted once here, used as arrays downstream
        kinds = set(map(type, doc[key]))
        if not kinds <= {float, int}:  # ijson gives floats; "12.5" or true must not pass as numbers
            other = sorted(k.__name__ for k in kinds - {float, int})
            return f"field {key!r} holds {', '.join(other)} where numbers belong"
        doc[key] = np.asarray(doc[key], dtype=float)
    return _samples_reason(doc["timestamp"], doc["x_position"], doc["y_position"])


def _samples_reason(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> str | None:
    """Why a document's sample arrays are not valid (time not strictly increasing, a sample not finite), or None."""
    if not np.all(np.diff(t) > 0):
        return "timestamps are not strictly increasing"
    if not (np.isfinite(t).all() and np.isfinite(x).all() and np.isfinite(y).all()):
        return "non-finite sample"
    return None


GZIP_MAGIC = b"\x1f\x8b"


def _check_start(f, path: Path) -> None:
    """The file must be a JSON array (I-24 MOTION day files are), not gzip and not one object."""
    head = f.read(4096)
    f.seek(0)
    if head.startswith(GZIP_MAGIC):
        raise I24FormatError(f"{path} is gzip-compressed: decompress it first (gunzip -k {path.name})", 0, 0)
    first = head.lstrip()[:1]
    if first != b"[":
        found = first.decode("ascii", "replace") or "nothing"
        raise I24FormatError(f"the file must hold a JSON array of trajectory documents; it starts with {found!r}", 0, 0)


class ArraySpan(io.RawIOBase):
    """Bytes ``start`` to ``end`` of a day file read as a JSON array of its own: ``[`` before a span that starts at a
    document, ``]`` after one that ends before a separating comma.

    The bytes pass a :class:`carl_lib.limits.JsonDepth` on their way to the parser: the span ends just before a
    bracket that nests deeper than :data:`carl_lib.limits.MAX_JSON_DEPTH` (ijson's memory grows with the square
    of the depth), and ``too_deep`` holds that bracket's file offset, so that the parser stops at it as at a
    truncated file, after every document before it."""

    def __init__(self, f, start: int, end: int) -> None:
        self.f, self.end = f, end
        f.seek(start)
        self.head = b"[" if start else b""
        self.tail = b"]" if end < os.fstat(f.fileno()).st_size else b""
        self.depth, self.too_deep = JsonDepth(), None

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        if not len(buffer) or self.too_deep is not None:
            return 0
        at = self.f.tell()
        if self.head:
            data, self.head = self.head, b""
        else:
            data = self.f.read(min(len(buffer), self.end - at))
            if not data:
                data, self.tail = self.tail, b""
        fed = self.depth.offset
        cut = self.depth.feed(data)
        if cut is not None:  # only the bytes before the bracket reach the parser
            data = data[: cut - fed]
            self.too_deep = at + len(data)
        buffer[: len(data)] = data
        return len(data)

    def tell(self) -> int:
        return self.f.tell()


SPLIT_PATTERN = re.compile(rb',\s*(\{\s*"_id"\s*:)')
"""A comma, then a document's opening (trajectory documents begin with their ``_id``)."""


def split_offset(path: Path, at: float = 0.5, window: int = 1 << 20) -> int | None:
    """Offset of the separating comma of the first document that starts after fraction ``at`` of the file, or
    None. A JSON string cannot hold the pattern's unescaped quotes, but a nested object inside a document can:
    the first half then ends inside that document and fails to parse as an array, which :func:`iter_documents`
    reports, and the caller reads the file whole instead."""
    size = Path(path).stat().st_size
    with open(path, "rb") as f:
        pos = int(size * at)
        while pos < size:
            f.seek(pos)
            chunk = f.read(window + 64)  # overlap: a pattern across the window's edge is found whole
            hit = SPLIT_PATTERN.search(chunk)
            if hit and hit.start() < window:
                return pos + hit.start()
            pos += window
    return None


class ObjectId(msgspec.Struct):
    oid: str = msgspec.field(name="$oid")


class Trajectory(msgspec.Struct):
    """A trajectory document as msgspec decodes it: :data:`REQUIRED`'s fields and types (a number where a float
    belongs, never a boolean or a string), other fields skipped."""

    id: ObjectId = msgspec.field(name="_id")
    timestamp: list[float]
    x_position: list[float]
    y_position: list[float]
    direction: int
    coarse_vehicle_class: int
    length: float
    width: float
    height: float
    first_timestamp: float
    last_timestamp: float
    synthetic: bool = False


BLOCK_BYTES = 4 << 20
"""Bytes read and decoded at a time (then cut back to the last whole document)."""

_DECODER = msgspec.json.Decoder(list[Trajectory])


def _as_document(t: Trajectory) -> dict | None:
    """The document as :func:`validate` leaves a valid one (arrays of floats), or None if a check fails."""
    n = len(t.timestamp)
    if not n or len(t.x_position) != n or len(t.y_position) != n or t.direction not in (-1, 1):
        return None
    ts, x, y = (np.array(v, dtype=float) for v in (t.timestamp, t.x_position, t.y_position))
    if _samples_reason(ts, x, y):
        return None
    return {
        "_id": {"$oid": t.id.oid},
        "timestamp": ts,
        "x_position": x,
        "y_position": y,
        "direction": t.direction,
        "coarse_vehicle_class": t.coarse_vehicle_class,
        "length": t.length,
        "width": t.width,
        "height": t.height,
        "first_timestamp": t.first_timestamp,
        "last_timestamp": t.last_timestamp,
        "synthetic": t.synthetic,
    }


def _last_opening(data: bytes) -> int | None:
    """Offset in ``data`` of the last separating comma before a document's opening, or None."""
    hi = len(data)
    while True:
        k = data.rfind(b'"_id"', 0, hi)
        if k < 0:
            return None
        for hit in SPLIT_PATTERN.finditer(data, max(0, k - 256), k + 64):  # the comma, brace and spaces around it
            if hit.start(1) + hit.group(1).index(b'"_id"') == k:
                return hit.start()
        hi = k


def _blocks(f, start: int, end: int) -> Iterator[tuple[int, bytes, bool]]:
    """(file offset, bytes, last) of consecutive runs of whole documents of bytes [start, end), each without the
    comma after it; the last holds the rest (with the array's closing bracket, when the span ends the file)."""
    f.seek(start)
    pending, at = b"", start
    while True:
        data = pending + f.read(min(BLOCK_BYTES, end - f.tell()))
        if f.tell() >= end:
            yield at, data, True
            return
        cut = _last_opening(data)
        if cut is None:
            pending = data
            continue
        yield at, data[:cut], False
        pending, at = data[cut + 1 :], at + cut + 1


def iter_documents(path: Path, span: tuple[int, int] | None = None) -> Iterator[dict]:
    """Validated trajectory documents of ``path``, one at a time; of bytes ``span`` = (start, end) only, when
    given: a document's opening brace to a separating comma (see :func:`split_offset`)."""
    with open(path, "rb") as f:
        _check_start(f, Path(path))
        size = os.fstat(f.fileno()).st_size
        start, end = span or (0, size)
        if not start:  # past the array's opening bracket
            start = f.read(4096).index(b"[") + 1
        index = 0
        for at, data, last in _blocks(f, start, end):
            if last and end == size:
                data = data.rstrip()
                if not data.endswith(b"]"):  # truncated: ijson below says where
                    break
                data = data[:-1]
            docs = _decoded(data)
            if docs is None:
                break
            yield from docs
            index += len(docs)
        else:
            return
        yield from _documents_one_by_one(f, at, end, index)


def _decoded(data: bytes) -> list[dict] | None:
    """The block's documents, or None if one fails to decode or to pass the checks."""
    try:
        structs = _DECODER.decode(b"[" + data + b"]")
    except (msgspec.DecodeError, RecursionError):  # msgspec's own bound on nesting: ijson's reading says where
        return None
    docs = [_as_document(t) for t in structs]
    return None if any(d is None for d in docs) else docs


def _documents_one_by_one(raw, start: int, end: int, index: int) -> Iterator[dict]:
    """Documents of bytes [start, end) (from a document's opening) by ijson and :func:`validate`, numbered from
    ``index``: the exact reason and place of a bad one."""
    import ijson

    f = ArraySpan(raw, start, end)
    try:
        for doc in ijson.items(f, "item", use_float=True):
            reason = validate(doc)
            if reason:
                raise I24FormatError(reason, index, f.tell())
            yield doc
            index += 1
    except ijson.common.JSONError as err:
        if f.too_deep is not None:  # the parser stopped where the span was cut
            reason = f"arrays and objects nested more than {MAX_JSON_DEPTH} deep (a trajectory document nests three)"
            raise I24FormatError(reason, index, f.too_deep) from None
        incomplete = isinstance(err, ijson.common.IncompleteJSONError)
        what = "truncated or malformed JSON" if incomplete else "malformed JSON"
        raise I24FormatError(f"{what} ({_one_line(err)})", index, f.tell()) from None


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


@dataclass
class PointChunk:
    """Flattened samples of several documents; positions still in feet, as in the file."""

    vehicle_id: np.ndarray
    timestamp: np.ndarray
    x_ft: np.ndarray
    y_ft: np.ndarray
    direction: np.ndarray
    vehicle_class: np.ndarray
    length_ft: np.ndarray
    n_documents: int

    def __len__(self) -> int:
        return len(self.timestamp)


def flatten(docs: list[dict]) -> PointChunk:
    """One row per sample of every document."""
    sizes = [len(d["timestamp"]) for d in docs]
    rep = lambda values, dtype: np.repeat(np.asarray(values, dtype=dtype), sizes)  # noqa: E731
    return PointChunk(
        vehicle_id=rep([d["_id"]["$oid"] for d in docs], object),
        timestamp=np.concatenate([np.asarray(d["timestamp"], float) for d in docs]),
        x_ft=np.concatenate([np.asarray(d["x_position"], float) for d in docs]),
        y_ft=np.concatenate([np.asarray(d["y_position"], float) for d in docs]),
        direction=rep([d["direction"] for d in docs], np.int8),
        vehicle_class=rep([d["coarse_vehicle_class"] for d in docs], np.int8),
        length_ft=rep([d["length"] for d in docs], float),
        n_documents=len(docs),
    )


def iter_chunks(path: Path, chunk_documents: int = 2000) -> Iterator[list[dict]]:
    """Lists of up to ``chunk_documents`` validated documents."""
    batch: list[dict] = []
    for doc in iter_documents(path):
        batch.append(doc)
        if len(batch) == chunk_documents:
            yield batch
            batch = []
    if batch:
        yield batch
