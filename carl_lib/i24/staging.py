"""Stage 1 of the car-following filter: each document's kinematics, staged in scratch chunk files.

Kinematics per document: along-travel position s = direction * x (m), so that speeds are positive in both
directions; frames on the native 25 Hz grid; speed and acceleration from a Savitzky-Golay fit (window
``smoothing_window_s``, order ``smoothing_order``; exact taps summed tap by tap, the same bits on every CPU) over
each gap-free stretch of the track (stretches shorter than the window are dropped); lane from the |y| bands. They
are written in chunk files, one per direction, sorted by frame, so that the stages after it can take the two
directions apart.

A large day file is staged in two processes: split at a document boundary, each half by one process, then
joined so that the counts and the order of the vehicles are one pass's (a duplicate dropped across the halves
leaves its number unused). If a half fails to parse, or no boundary is found, the file is staged in one pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from carl_lib.config import I24Config
from carl_lib.i24 import FEET_TO_M, FRAME_S
from carl_lib.i24.reader import I24FormatError
from carl_lib.i24.smoothing import correlate_valid, savgol_taps
from carl_lib.i24.sources import get_source

DIRECTIONS = (-1, 1)
"""Westbound, eastbound: no vehicle follows one of the other direction."""


def lane_of(y_ft: np.ndarray, edges_ft: tuple[float, ...]) -> np.ndarray:
    """Lane 1 (leftmost) .. n from |y| bands; -1 outside every band."""
    lane = np.searchsorted(np.asarray(edges_ft), np.abs(y_ft), side="right")
    return np.where((lane >= 1) & (lane < len(edges_ft)), lane, -1).astype(np.int8)


def savgol_kernels(cfg: I24Config) -> tuple[np.ndarray, int]:
    """Savitzky-Golay taps of the first and second derivative (two rows, correlation order), and the window."""
    window = int(round(cfg.smoothing_window_s / FRAME_S)) | 1  # odd
    taps = np.stack([savgol_taps(window, cfg.smoothing_order, deriv, FRAME_S) for deriv in (1, 2)])
    return taps, window


def kinematics(doc: dict, cfg: I24Config, kernels: tuple | None = None) -> dict | None:
    """Per-sample frame, s, speed, acceleration and lane of one document (None if no stretch is long enough).

    Derivatives come from centred Savitzky-Golay windows only: the half window at each end of a gap-free stretch
    is dropped rather than extrapolated.
    """
    taps, window = kernels or savgol_kernels(cfg)
    t = np.asarray(doc["timestamp"], dtype=float)
    frame = np.rint(t / FRAME_S).astype(np.int64)
    s = doc["direction"] * np.asarray(doc["x_position"], dtype=float) * FEET_TO_M
    half = window // 2
    breaks = np.flatnonzero(np.diff(frame) != 1) + 1
    keep = [seg[half:-half] for seg in np.split(np.arange(len(t)), breaks) if len(seg) >= window]
    if not keep:
        return None
    idx = np.concatenate(keep)
    # over the whole track at once: a centre whose window lies inside one stretch sums only that stretch's points
    v, a = correlate_valid(s, taps)[:, idx - half]
    return {
        "frame": frame[idx],
        "s_m": s[idx],
        "speed": v,
        "accel": a,
        "lane": lane_of(np.asarray(doc["y_position"])[idx], cfg.lane_edges_ft),
    }


@dataclass
class Staged:
    """What stage 1 made of a day file, or of a span of it: its chunk files by direction and, per vehicle
    (numbered in file order from 0; a second document under one id is counted and skipped), what it contributed."""

    parts: dict[int, list[str]] = field(default_factory=lambda: {d: [] for d in DIRECTIONS})
    ids: list[str] = field(default_factory=list)
    """ObjectIds, by vehicle number."""
    documents: int = 0
    duplicates: int = 0
    synthetic: list[bool] = field(default_factory=list)
    points: list[int] = field(default_factory=list)
    kinematic_points: list[int] = field(default_factory=list)
    first_frame: list[int] = field(default_factory=list)
    last_frame: list[int] = field(default_factory=list)
    """Frame range of each vehicle's kinematics (0, 0 without any)."""


CHUNK_COLUMNS = ("vehicle", "frame", "s_m", "speed", "accel", "lane", "direction", "cls", "length_m")


def stage_points(
    path: Path,
    cfg: I24Config,
    folder: Path,
    span: tuple[int, int] | None = None,
    prefix: str = "part",
    kernels: tuple | None = None,
) -> Staged:
    """Stream the day file (bytes ``span`` of it, when given) and write kinematics chunks of about
    ``chunk_points`` rows, each direction's sorted by frame, as ``<prefix>-NNNNN-<direction>.parquet``.

    Each document is reduced to arrays as soon as it is parsed, so memory holds one chunk of arrays, not of
    parsed documents. Vehicles are numbered in file order, so that matching sorts integers.
    """
    kernels = kernels or savgol_kernels(cfg)
    staged = Staged()
    cols: dict[int, dict[str, list]] = {}
    pending = n_chunks = 0

    def flush() -> None:
        nonlocal cols, pending, n_chunks
        if pending:
            for direction, arrays in cols.items():
                # arrow's sort_by("frame") order (both sorts are stable), faster on the documents' sorted runs
                order = np.argsort(np.concatenate(arrays["frame"]), kind="stable")
                # column by column, each document's pieces let go as soon as its column is built
                table = pa.table({k: np.concatenate(arrays.pop(k))[order] for k in list(arrays)})
                part = Path(folder) / f"{prefix}-{n_chunks:05d}-{'we'[direction > 0]}.parquet"
                # scratch: speed over size (no compression, no dictionaries); frame statistics let the buckets'
                # scans skip the row groups outside them
                pq.write_table(
                    table,
                    part,
                    row_group_size=65536,
                    compression="none",
                    use_dictionary=False,
                    write_statistics=["frame"],
                )
                staged.parts[direction].append(str(part))
            n_chunks += 1
        cols, pending = {}, 0

    seen: set[str] = set()
    for doc in get_source(cfg.source).documents(path, span):
        staged.documents += 1
        oid = doc["_id"]["$oid"]
        if oid in seen:  # a second document under one id would make the vehicle its own leader: keep the first
            staged.duplicates += 1
            continue
        seen.add(oid)
        number = len(staged.ids)
        staged.ids.append(oid)
        staged.synthetic.append(bool(doc.get("synthetic", False)))
        staged.points.append(len(doc["timestamp"]))
        kin = kinematics(doc, cfg, kernels)
        n = 0 if kin is None else len(kin["frame"])
        staged.kinematic_points.append(n)
        staged.first_frame.append(int(kin["frame"].min()) if n else 0)
        staged.last_frame.append(int(kin["frame"].max()) if n else 0)
        if not n:
            continue
        arrays = cols.setdefault(doc["direction"], {name: [] for name in CHUNK_COLUMNS})
        for key in ("frame", "s_m", "speed", "accel", "lane"):
            arrays[key].append(kin[key])
        arrays["vehicle"].append(np.full(n, number, dtype=np.int32))
        arrays["direction"].append(np.full(n, doc["direction"], dtype=np.int8))
        arrays["cls"].append(np.full(n, doc["coarse_vehicle_class"], dtype=np.int8))
        arrays["length_m"].append(np.full(n, doc["length"] * FEET_TO_M))
        pending += n
        if pending >= cfg.chunk_points:
            flush()
    flush()
    return staged


@dataclass(frozen=True)
class Source:
    """Chunk files of one span by direction, the number of its first vehicle in the whole file, and its vehicles
    (by their numbers within the span) whose ids an earlier span holds already."""

    parts: dict[int, list[str]]
    offset: int = 0
    dropped: tuple[int, ...] = ()


def stage_day(path: Path, cfg: I24Config, folder: Path, pool=None) -> tuple[list[Source], dict, list[str]]:
    """Stage 1 of the whole day file, in two processes when ``pool`` (a :func:`~carl_lib.parallel.process_pool`)
    is given: the file is split at a document boundary, this process stages the first half and the pool's worker
    the second. If either half fails to parse, or no boundary is found, the file is staged in one pass, which
    reports an error as it stands.

    Returns the chunk sources in file order, the stage counts (with the frame range of the kept kinematics) and the
    ObjectIds by vehicle number.
    """
    size = Path(path).stat().st_size
    comma = get_source(cfg.source).split(path) if pool is not None else None
    kernels = savgol_kernels(cfg)  # computed here: the worker need not import scipy
    if comma is not None:
        later = pool.submit(stage_points, Path(path), cfg, Path(folder), (comma + 1, size), "b", kernels)
        try:
            first = stage_points(path, cfg, folder, (0, comma), "a", kernels)
        except I24FormatError:
            first = None
        try:
            second = later.result()
        except I24FormatError:
            second = None
        if first is not None and second is not None:
            return joined([first, second])
        for part in Path(folder).glob("*.parquet"):
            part.unlink()
    return joined([stage_points(path, cfg, folder, kernels=kernels)])


def joined(spans: list[Staged]) -> tuple[list[Source], dict, list[str]]:
    """Sources, counts and ids of consecutive spans of one file. The counts are one pass's; vehicles are numbered
    in file order, each span's from the end of the one before, so a vehicle dropped as another span's duplicate
    leaves its number unused (its rows are filtered out): the order is one pass's, the numbers need not be."""
    sources, ids, kept = [], [], []
    seen: set[str] = set()
    for span in spans:
        dropped = tuple(j for j, oid in enumerate(span.ids) if oid in seen)  # an earlier span's id: keep that one
        seen.update(span.ids)
        sources.append(Source(span.parts, len(ids), dropped))
        ids.extend(span.ids)
        mask = np.ones(len(span.ids), dtype=bool)
        mask[list(dropped)] = False
        kept.append(mask)
    keep = np.concatenate(kept) if kept else np.zeros(0, dtype=bool)
    column = lambda name: np.concatenate([np.asarray(getattr(s, name), dtype=np.int64) for s in spans])  # noqa: E731
    kinematic = column("kinematic_points")[keep]
    counts = {
        "documents": sum(s.documents for s in spans),
        "dropped_duplicate_ids": sum(s.duplicates for s in spans) + int((~keep).sum()),
        "synthetic_documents": int(column("synthetic")[keep].sum()),
        "points": int(column("points")[keep].sum()),
        "points_with_kinematics": int(kinematic.sum()),
    }
    if kinematic.any():
        counts["frame_min"] = int(column("first_frame")[keep][kinematic > 0].min())
        counts["frame_max"] = int(column("last_frame")[keep][kinematic > 0].max())
    return sources, counts, ids
