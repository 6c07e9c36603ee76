"""The car-following filter (paper §Data processing), corrected mode, streaming over a whole day file.

1. Kinematics per document, staged in chunk files by direction (:mod:`carl_lib.i24.staging`).
2. Leaders per time bucket: in each (direction, lane, frame), the leader is the nearest vehicle *ahead* (larger
   s), of any class; space headway front to front (back-centre positions), gap = headway minus the leader's
   length (:data:`SAMPLE_COLUMNS`).
3. The paper's criteria: the ego is a car (classes 0, 1) with a leader, speed > 10 % of the limit and headway
   < 124 m, and keeps the same leader and lane for >= 5 s; runs crossing a bucket edge are carried over.

No vehicle follows one of the other direction, so stages 2 and 3 run per direction (on a large day, the two in
two processes, as stage 1's halves), and the samples of both are merged bucket by bucket into the order one
pass gives them.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import ExitStack, nullcontext
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from carl_lib.config import I24Config
from carl_lib.i24 import FRAME_S
from carl_lib.i24.reader import I24FormatError
from carl_lib.i24.staging import DIRECTIONS, Source, stage_day

PARALLEL_MIN_BYTES = 24 * 1024**2
"""Day files from this size run on two processes: measured on 2 cores, a 31 MB day gains (1.8 s against 1.9 s),
a 15 MB one loses (1.6 s against 1.4 s) to the second process's start-up."""

SAMPLE_COLUMNS = {
    "vehicle_id": "the following vehicle (the file's ObjectId)",
    "leader_id": "its leader, the nearest vehicle ahead in the same lane",
    "time_s": "time (s, the file's clock)",
    "ego_speed_mps": "the follower's speed along its direction of travel",
    "leader_speed_mps": "the leader's speed along the same direction",
    "space_headway_m": "front to front (equally back to back) distance to the leader",
    "space_gap_m": "bumper to bumper gap: the headway minus the leader's length",
    "accel_mps2": "the follower's acceleration",
    "lane": "lane, 1 = leftmost",
    "direction": "1 eastbound, -1 westbound",
}
"""The one schema of the car-following samples (both filter modes write it)."""
OUTPUT_COLUMNS = list(SAMPLE_COLUMNS)


def bucket_order(s_m: np.ndarray, frame: np.ndarray, lane: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """``np.lexsort((s_m, frame, lane, direction))`` in two passes of the sort instead of four: direction, lane
    (0-127) and frame offset packed into one integer, the offset in its lowest 32 bits (a bucket spans far fewer
    frames; if not, the four keys are sorted apart)."""
    if not len(frame) or frame.max() - frame.min() >= 1 << 32:
        return np.lexsort((s_m, frame, lane, direction))
    packed = (((direction > 0).astype(np.int64) << 7) + lane.astype(np.int64)) << 32 | (frame - frame.min())
    return np.lexsort((s_m, packed))


def match_leaders(points: pa.Table) -> dict[str, np.ndarray]:
    """Stage 2 on one bucket: the nearest vehicle ahead in the same direction, lane and frame."""
    p = {name: points.column(name).to_numpy() for name in points.column_names}
    rows = np.flatnonzero(p["lane"] >= 0)
    keys = {k: p[k][rows] for k in ("s_m", "frame", "lane", "direction")}
    rows = rows[bucket_order(keys["s_m"], keys["frame"], keys["lane"], keys["direction"])]  # in lane, sorted
    frame, lane, direction = p["frame"][rows], p["lane"][rows], p["direction"][rows]
    same = np.zeros(len(rows), dtype=bool)
    if len(rows) > 1:
        same[:-1] = (frame[1:] == frame[:-1]) & (lane[1:] == lane[:-1]) & (direction[1:] == direction[:-1])
    ego = rows[np.flatnonzero(same)]  # each column is gathered once, straight from the bucket
    lead = rows[np.flatnonzero(same) + 1]
    out = {k: v[ego] for k, v in p.items()}
    out["leader"] = p["vehicle"][lead]
    out["leader_speed"] = p["speed"][lead]
    out["spacing"] = p["s_m"][lead] - p["s_m"][ego]
    out["headway"] = out["spacing"] - p["length_m"][lead]  # the bumper-to-bumper gap, which the criteria use
    out["n_in_lane"] = np.array([len(rows)])
    return out


def matched_buckets(
    sources: list[Source], direction: int, starts: range, bucket: int
) -> Iterator[dict[str, np.ndarray]]:
    """The matched bucket of each start, in order, of one direction's points read from the sources in file order.
    The next bucket is read in a background thread (arrow's scan releases the GIL) while this one is matched."""
    from concurrent.futures import ThreadPoolExecutor

    import pyarrow.compute as pc
    import pyarrow.dataset as ds

    datasets = [(ds.dataset(s.parts[direction], format="parquet"), s) for s in sources if s.parts[direction]]

    def read(start: int) -> pa.Table:
        window = (ds.field("frame") >= start) & (ds.field("frame") < start + bucket)
        tables = []
        for dataset, source in datasets:
            keep = window & ~ds.field("vehicle").isin(source.dropped) if source.dropped else window
            table = dataset.to_table(filter=keep)
            if source.offset:  # the span's vehicle numbers, as the whole file numbers them
                at = table.schema.get_field_index("vehicle")
                numbers = pc.add(table.column(at), pa.scalar(source.offset, pa.int32()))
                table = table.set_column(at, "vehicle", numbers)
            tables.append(table)
        return pa.concat_tables(tables)

    with ThreadPoolExecutor(1, thread_name_prefix="i24-buckets") as reader:
        ahead = reader.submit(read, starts[0]) if len(starts) else None
        for i in range(len(starts)):
            table = ahead.result()
            ahead = reader.submit(read, starts[i + 1]) if i + 1 < len(starts) else None
            matched = match_leaders(table)
            del table  # not held while the caller works on this bucket
            yield matched
            del matched  # nor while the next one is matched


def vehicle_frame_order(vehicle: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """``np.lexsort((frame, vehicle))`` in one stable sort of vehicle and frame offset packed into one integer
    (vehicle numbers below 2^31 above 32 bits of offset; if the frames span more, the two keys are sorted apart)."""
    if not len(frame) or frame.max() - frame.min() >= 1 << 32 or vehicle.min() < 0:
        return np.lexsort((frame, vehicle))
    return np.argsort(vehicle.astype(np.int64) << 32 | (frame - frame.min()), kind="stable")


def _runs(vehicle: np.ndarray, frame: np.ndarray, leader: np.ndarray, lane: np.ndarray) -> np.ndarray:
    """Run index of each row (rows sorted by vehicle, frame): a new run wherever vehicle, leader or lane change or
    a frame is skipped."""
    new = np.ones(len(frame), dtype=bool)
    new[1:] = (
        (vehicle[1:] != vehicle[:-1]) | (leader[1:] != leader[:-1]) | (lane[1:] != lane[:-1]) | (np.diff(frame) != 1)
    )
    return np.cumsum(new) - 1


class NoSamplesError(ValueError):
    """The filter kept no car-following sample; the message names the stage that emptied it."""


STAGE_NAMES = {
    "documents": "no trajectory document in the file",
    "points_with_kinematics": "no track long enough for the smoothing window",
    "in_lane": "no sample inside the lane bands",
    "with_leader": "no leader-follower pairs (no two vehicles in one lane at one time)",
    "ego_car": "no leader-follower pair with a car (class 0 or 1) following",
    "above_min_speed": "no follower above the minimum speed",
    "below_max_headway": "no pair within the maximum headway",
    "samples": "no pair kept its leader and lane for the minimum following time",
}


def check_samples(counts: dict) -> None:
    """Raise :class:`NoSamplesError` naming the first stage that kept nothing, if the filter kept no sample."""
    if counts.get("samples", 0) > 0:
        return
    for stage, reason in STAGE_NAMES.items():
        if counts.get(stage, 1) == 0:
            raise NoSamplesError(f"no car-following samples: {reason} ({stage} = 0)")
    raise NoSamplesError("no car-following samples")


ROW_GROUP_ROWS = 1 << 20
"""Rows per row group of the samples file (pyarrow's default)."""

CRITERIA_COUNTS = (
    "in_lane",
    "with_leader",
    "dropped_nonpositive_gap",
    "ego_car",
    "above_min_speed",
    "below_max_headway",
    "samples",
)
"""What stages 2 and 3 count, in the order the samples file's metadata lists them (after stage 1's counts)."""

FOLLOWED_SCHEMA = pa.schema(
    [
        ("vehicle", pa.int32()),
        ("leader", pa.int32()),
        ("frame", pa.int64()),
        ("speed", pa.float64()),
        ("leader_speed", pa.float64()),
        ("spacing", pa.float64()),
        ("headway", pa.float64()),
        ("accel", pa.float64()),
        ("lane", pa.int8()),
        ("direction", pa.int8()),
    ]
)
"""One direction's samples before the merge: vehicles by number, time by frame."""

SAMPLES_SCHEMA = pa.schema(
    [
        ("vehicle_id", pa.string()),
        ("leader_id", pa.string()),
        ("time_s", pa.float64()),
        ("ego_speed_mps", pa.float64()),
        ("leader_speed_mps", pa.float64()),
        ("space_headway_m", pa.float64()),
        ("space_gap_m", pa.float64()),
        ("accel_mps2", pa.float64()),
        ("lane", pa.int8()),
        ("direction", pa.int8()),
    ]
)


def follow(
    sources: list[Source], direction: int, frames: tuple[int, int], cfg: I24Config, out: Path, progress: bool = False
) -> tuple[dict[str, int], list[int]]:
    """Stages 2 and 3 for one direction, bucket by bucket over ``frames`` = (first, last + 1). Writes its samples
    to ``out`` (:data:`FOLLOWED_SCHEMA`), one row group per bucket that kept some; returns the counts of
    :data:`CRITERIA_COUNTS` and the bucket index of each row group."""
    from carl_lib.progress import progress_bar as tqdm

    min_speed = cfg.min_speed_fraction * cfg.speed_limit_mps
    min_frames = int(round(cfg.min_follow_s / FRAME_S))
    bucket = int(round(cfg.bucket_s / FRAME_S))
    lo, hi = frames
    starts = range(lo, hi, bucket)
    counts = dict.fromkeys(CRITERIA_COUNTS, 0)
    groups: list[int] = []
    if not any(s.parts[direction] for s in sources):
        return counts, groups
    carry = None
    matched = matched_buckets(sources, direction, starts, bucket)
    try:
        # scratch, read once by the merge: no compression, dictionaries or statistics
        with pq.ParquetWriter(
            out, FOLLOWED_SCHEMA, compression="none", use_dictionary=False, write_statistics=False
        ) as writer:
            bar = tqdm(total=len(starts), desc="time buckets", disable=not progress)
            for index, start in enumerate(starts):
                m = next(matched)  # pulled by hand: no loop machinery keeps the last bucket alive
                end = start + bucket
                counts["in_lane"] += int(m.pop("n_in_lane")[0])
                counts["with_leader"] += len(m["frame"])
                # overlapping fragments of one vehicle under other ids give a "leader" at or behind the ego
                physical = m["headway"] > 0
                counts["dropped_nonpositive_gap"] += int((~physical).sum())
                keep = physical & np.isin(m["cls"], cfg.ego_classes)
                counts["ego_car"] += int(keep.sum())
                keep &= m["speed"] > min_speed
                counts["above_min_speed"] += int(keep.sum())
                keep &= m["headway"] < cfg.max_headway_m
                counts["below_max_headway"] += int(keep.sum())
                rows = {k: v[keep] for k, v in m.items()}
                if carry is not None:
                    rows = {k: np.concatenate([carry[k], rows[k]]) for k in rows}
                order = vehicle_frame_order(rows["vehicle"], rows["frame"])
                rows = {k: v[order] for k, v in rows.items()}
                run = _runs(rows["vehicle"], rows["frame"], rows["leader"], rows["lane"])
                last = end - 1 if end < hi else None
                n_runs = run[-1] + 1 if len(run) else 0
                run_len = np.bincount(run, minlength=n_runs)
                # a run's frames step by one: its last row holds its last frame
                run_last = rows["frame"][np.cumsum(run_len) - 1] if n_runs else np.zeros(0, dtype=np.int64)
                open_run = (run_last == last) if last is not None else np.zeros(n_runs, dtype=bool)
                done = (~open_run)[run]
                good = done & (run_len[run] >= min_frames)
                carry = {k: v[~done] for k, v in rows.items()}
                if good.any():
                    g = {k: v[good] for k, v in rows.items()}
                    counts["samples"] += len(g["frame"])
                    writer.write_table(
                        pa.table({name: g[name] for name in FOLLOWED_SCHEMA.names}, schema=FOLLOWED_SCHEMA),
                        row_group_size=len(g["frame"]),  # one row group per bucket: the merge reads it whole
                    )
                    groups.append(index)
                    del g
                del m, rows  # this bucket's arrays go before the next one is matched
                bar.update()
            bar.close()
    finally:
        matched.close()  # waits for the bucket being read ahead before its chunk files go
    return counts, groups


def write_samples(followed: list[tuple[Path, list[int]]], ids: list[str], out: Path, metadata: dict) -> None:
    """Merge the directions' samples bucket by bucket, each bucket's rows ordered by vehicle and frame (as one pass
    over both directions orders them), into ``out`` (:data:`SAMPLES_SCHEMA`) in row groups of
    :data:`ROW_GROUP_ROWS`, with ``metadata``."""
    id_array = pa.array(ids, pa.string())  # taken by index: no Python strings per sample
    held: list[pa.Table] = []
    n_held = 0
    floats = [f.name for f in SAMPLES_SCHEMA if pa.types.is_floating(f.type)]
    # dictionaries for the ids, lanes and directions only (the floats' cost time and fall back to plain); the
    # floats' bytes split by significance, which LZ4 then packs a third smaller than snappy packs them whole
    with (
        ExitStack() as opened,
        pq.ParquetWriter(
            out,
            SAMPLES_SCHEMA.with_metadata(metadata),
            compression="lz4",
            use_dictionary=[f.name for f in SAMPLES_SCHEMA if f.name not in floats],
            use_byte_stream_split=floats,
        ) as writer,
    ):
        files = [
            (opened.enter_context(pq.ParquetFile(path)), {b: i for i, b in enumerate(groups)})
            for path, groups in followed
            if groups
        ]

        def write(n: int) -> None:
            nonlocal held, n_held
            rows = pa.concat_tables(held)
            writer.write_table(rows.slice(0, n).combine_chunks(), row_group_size=ROW_GROUP_ROWS)
            held, n_held = [rows.slice(n)], n_held - n

        for bucket in sorted(set().union(*(at for _, at in files))):
            parts = [f.read_row_group(at[bucket]) for f, at in files if bucket in at]
            part = pa.concat_tables(parts)
            g = {name: part.column(name).to_numpy() for name in FOLLOWED_SCHEMA.names}
            if len(parts) > 1:
                # each part is ordered by (vehicle, frame) and no vehicle is in both: a stable sort by vehicle
                # gives the (vehicle, frame) order of one pass
                order = np.argsort(g["vehicle"], kind="stable")
                g = {k: v[order] for k, v in g.items()}
            held.append(
                pa.table(
                    {
                        "vehicle_id": id_array.take(g["vehicle"]),
                        "leader_id": id_array.take(g["leader"]),
                        "time_s": g["frame"] * FRAME_S,
                        "ego_speed_mps": g["speed"],
                        "leader_speed_mps": g["leader_speed"],
                        "space_headway_m": g["spacing"],
                        "space_gap_m": g["headway"],
                        "accel_mps2": g["accel"],
                        "lane": g["lane"],
                        "direction": g["direction"],
                    },
                    schema=SAMPLES_SCHEMA,
                )
            )
            n_held += len(g["frame"])
            while n_held >= ROW_GROUP_ROWS:
                write(ROW_GROUP_ROWS)
        if n_held:
            write(n_held)


def filter_day(path: Path, out: Path, cfg: I24Config, progress: bool = True) -> dict:
    """Run reader and filter on a day file and write the car-following samples to ``out`` (parquet).

    A day file of ``PARALLEL_MIN_BYTES`` or more runs on two processes (stage 1 by halves of the file, stages 2
    and 3 by direction); the result is the same file. Returns the counts at each stage.
    """
    out = Path(out)
    work = Path(tempfile.mkdtemp(prefix=".cf_", dir=out.parent if out.parent.exists() else None))
    large = Path(path).stat().st_size >= PARALLEL_MIN_BYTES
    try:
        if large:
            from carl_lib.i24.sources import worker_modules
            from carl_lib.parallel import process_pool

            workers = process_pool(1, worker_modules(cfg.source))  # a plugin's source: the worker imports it
        else:
            workers = nullcontext()
        with workers as pool:
            try:
                sources, counts, ids = stage_day(Path(path), cfg, work, pool)
                pa.default_memory_pool().release_unused()  # the chunks' buffers, before the buckets need theirs
            except I24FormatError as err:
                kept = out.with_name(out.name + ".partial")
                shutil.rmtree(kept, ignore_errors=True)
                if not any(work.glob("*.parquet")):  # nothing was staged before the error: nothing to keep
                    raise
                shutil.move(str(work), kept)
                raise I24FormatError(
                    f"{err.reason}; the chunks read before it are kept in {kept}", err.document, err.offset
                ) from None
            frames = (counts.pop("frame_min"), counts.pop("frame_max") + 1) if "frame_min" in counts else None
            counts.update(dict.fromkeys(CRITERIA_COUNTS, 0))
            files = {d: work / f"followed{d:+d}.parquet" for d in DIRECTIONS}
            followed = []
            if frames:
                later = pool.submit(follow, sources, DIRECTIONS[1], frames, cfg, files[DIRECTIONS[1]]) if pool else None
                for d in DIRECTIONS if later is None else DIRECTIONS[:1]:
                    followed.append((d, *follow(sources, d, frames, cfg, files[d], progress)))
                if later is not None:
                    followed.append((DIRECTIONS[1], *later.result()))
            for _, direction_counts, _ in followed:
                for key, n in direction_counts.items():
                    counts[key] += n
        pa.default_memory_pool().release_unused()  # the buckets' buffers, before the merge needs its own
        check_samples(counts)  # nothing is published (an older result stays) when there is nothing to publish
        # the counts are known only now: the metadata of the file says what every stage kept
        source = "SYNTHETIC stand-in, not I-24 MOTION data" if counts["synthetic_documents"] else "I-24 MOTION"
        if cfg.source != "i24_motion":  # another data set's converter: say which
            source = f"{source} (read by trajectory source {cfg.source!r})"
        final = work / "final.parquet"
        merged = [(files[d], groups) for d, _, groups in followed]
        write_samples(merged, ids, final, {"source": source, "counts": json.dumps(counts)})
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(final), out)
        shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)  # an earlier failure's chunks
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return counts
