"""The car-following filter (paper §Data processing), corrected mode, streaming over a whole day file.

1. Kinematics per document: along-travel position s = direction * x (m), so that speeds are positive in both
   directions; frames on the native 25 Hz grid; speed and acceleration from a Savitzky-Golay fit (window
   ``smoothing_window_s``, order ``smoothing_order``) over each gap-free stretch of the track (stretches shorter
   than the window are dropped); lane from the |y| bands. Written in chunk files, sorted by frame.
2. Leaders per time bucket: in each (direction, lane, frame), the leader is the nearest vehicle *ahead* (larger
   s), of any class; space headway front to front (back-centre positions), gap = headway minus the leader's
   length (:data:`SAMPLE_COLUMNS`).
3. The paper's criteria: the ego is a car (classes 0, 1) with a leader, speed > 10 % of the limit and headway
   < 124 m, and keeps the same leader and lane for >= 5 s; runs crossing a bucket edge are carried over.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from carl_lib.config import I24Config
from carl_lib.i24 import FEET_TO_M, FRAME_S
from carl_lib.i24.reader import I24FormatError, iter_documents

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


def lane_of(y_ft: np.ndarray, edges_ft: tuple[float, ...]) -> np.ndarray:
    """Lane 1 (leftmost) .. n from |y| bands; -1 outside every band."""
    lane = np.searchsorted(np.asarray(edges_ft), np.abs(y_ft), side="right")
    return np.where((lane >= 1) & (lane < len(edges_ft)), lane, -1).astype(np.int8)


def savgol_kernels(cfg: I24Config) -> tuple[np.ndarray, np.ndarray, int]:
    """Savitzky-Golay convolution kernels for the first and second derivative, and the window length."""
    from scipy.signal import savgol_coeffs

    window = int(round(cfg.smoothing_window_s / FRAME_S)) | 1  # odd
    d1 = savgol_coeffs(window, cfg.smoothing_order, deriv=1, delta=FRAME_S, use="conv")
    d2 = savgol_coeffs(window, cfg.smoothing_order, deriv=2, delta=FRAME_S, use="conv")
    return d1, d2, window


def kinematics(doc: dict, cfg: I24Config, kernels: tuple | None = None) -> dict | None:
    """Per-sample frame, s, speed, acceleration and lane of one document (None if no stretch is long enough).

    Derivatives come from centred Savitzky-Golay windows only: the half window at each end of a gap-free stretch
    is dropped rather than extrapolated.
    """
    d1, d2, window = kernels or savgol_kernels(cfg)
    t = np.asarray(doc["timestamp"], dtype=float)
    frame = np.rint(t / FRAME_S).astype(np.int64)
    s = doc["direction"] * np.asarray(doc["x_position"], dtype=float) * FEET_TO_M
    half = window // 2
    breaks = np.flatnonzero(np.diff(frame) != 1) + 1
    keep, v, a = [], [], []
    for seg in np.split(np.arange(len(t)), breaks):
        if len(seg) < window:
            continue
        keep.append(seg[half:-half])
        v.append(np.convolve(s[seg], d1, mode="valid"))
        a.append(np.convolve(s[seg], d2, mode="valid"))
    if not keep:
        return None
    idx = np.concatenate(keep)
    return {
        "frame": frame[idx],
        "s_m": s[idx],
        "speed": np.concatenate(v),
        "accel": np.concatenate(a),
        "lane": lane_of(np.asarray(doc["y_position"])[idx], cfg.lane_edges_ft),
    }


def stage_points(path: Path, cfg: I24Config, folder: Path, counts: dict, ids: list[str]) -> list[Path]:
    """Stage 1: stream the day file and write kinematics chunks of about ``chunk_points`` rows, sorted by frame.

    Each document is reduced to arrays as soon as it is parsed, so memory holds one chunk of arrays, not of
    parsed documents. Vehicles are numbered in file order (``ids`` receives their ObjectIds), so that matching
    sorts integers.
    """
    kernels = savgol_kernels(cfg)
    parts: list[Path] = []
    names = ("vehicle", "frame", "s_m", "speed", "accel", "lane", "direction", "cls", "length_m")
    cols: dict[str, list] = {n: [] for n in names}
    pending = 0

    def flush() -> None:
        nonlocal cols, pending
        if pending:
            table = pa.table({k: np.concatenate(v) for k, v in cols.items()}).sort_by("frame")
            part = folder / f"part-{len(parts):05d}.parquet"
            # scratch: speed over size (no compression, no dictionaries); frame statistics let the buckets' scans
            # skip the row groups outside them
            pq.write_table(
                table, part, row_group_size=65536, compression="none", use_dictionary=False, write_statistics=["frame"]
            )
            parts.append(part)
            counts["frame_min"] = min(counts.get("frame_min", np.inf), int(table.column("frame")[0].as_py()))
            counts["frame_max"] = max(counts.get("frame_max", -np.inf), int(table.column("frame")[-1].as_py()))
        cols, pending = {n: [] for n in names}, 0

    seen: set[str] = set()
    for doc in iter_documents(path):
        counts["documents"] += 1
        oid = doc["_id"]["$oid"]
        if oid in seen:  # a second document under one id would make the vehicle its own leader: keep the first
            counts["dropped_duplicate_ids"] += 1
            continue
        seen.add(oid)
        number = len(ids)
        ids.append(oid)
        counts["synthetic_documents"] += bool(doc.get("synthetic", False))
        counts["points"] += len(doc["timestamp"])
        kin = kinematics(doc, cfg, kernels)
        if kin is None:
            continue
        n = len(kin["frame"])
        for key in ("frame", "s_m", "speed", "accel", "lane"):
            cols[key].append(kin[key])
        cols["vehicle"].append(np.full(n, number, dtype=np.int32))
        cols["direction"].append(np.full(n, doc["direction"], dtype=np.int8))
        cols["cls"].append(np.full(n, doc["coarse_vehicle_class"], dtype=np.int8))
        cols["length_m"].append(np.full(n, doc["length"] * FEET_TO_M))
        counts["points_with_kinematics"] += n
        pending += n
        if pending >= cfg.chunk_points:
            flush()
    flush()
    return parts


def match_leaders(points: pa.Table) -> dict[str, np.ndarray]:
    """Stage 2 on one bucket: the nearest vehicle ahead in the same direction, lane and frame."""
    p = {name: points.column(name).to_numpy() for name in points.column_names}
    in_lane = p["lane"] >= 0
    p = {k: v[in_lane] for k, v in p.items()}
    order = np.lexsort((p["s_m"], p["frame"], p["lane"], p["direction"]))
    p = {k: v[order] for k, v in p.items()}
    same = np.zeros(len(order), dtype=bool)
    if len(order) > 1:
        same[:-1] = (
            (p["frame"][1:] == p["frame"][:-1])
            & (p["lane"][1:] == p["lane"][:-1])
            & (p["direction"][1:] == p["direction"][:-1])
        )
    ego = np.flatnonzero(same)
    lead = ego + 1
    out = {k: v[ego] for k, v in p.items()}
    out["leader"] = p["vehicle"][lead]
    out["leader_speed"] = p["speed"][lead]
    out["spacing"] = p["s_m"][lead] - p["s_m"][ego]
    out["headway"] = out["spacing"] - p["length_m"][lead]  # the bumper-to-bumper gap, which the criteria use
    out["n_in_lane"] = np.array([len(order)])
    return out


def matched_buckets(parts: list[str], starts: range, bucket: int) -> Iterator[dict[str, np.ndarray]]:
    """The matched bucket of each start, in order. The next bucket is read in a background thread (arrow's scan
    releases the GIL) while this one is matched."""
    from concurrent.futures import ThreadPoolExecutor

    dataset = ds.dataset(list(parts), format="parquet")

    def read(start: int) -> pa.Table:
        return dataset.to_table(filter=(ds.field("frame") >= start) & (ds.field("frame") < start + bucket))

    with ThreadPoolExecutor(1, thread_name_prefix="i24-buckets") as reader:
        ahead = reader.submit(read, starts[0]) if len(starts) else None
        for i in range(len(starts)):
            table = ahead.result()
            ahead = reader.submit(read, starts[i + 1]) if i + 1 < len(starts) else None
            yield match_leaders(table)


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


def copy_with_metadata(source: Path, target: Path, metadata: dict[str, str]) -> None:
    """Rewrite a parquet file with schema metadata, one row group at a time (memory independent of its size)."""
    reader = pq.ParquetFile(source)
    schema = reader.schema_arrow.with_metadata(metadata)
    with pq.ParquetWriter(target, schema) as writer:
        # the staging file has one small row group per time bucket: regroup into groups of ROW_GROUP_ROWS
        for batch in reader.iter_batches(batch_size=ROW_GROUP_ROWS):
            writer.write_table(pa.Table.from_batches([batch], schema=schema), row_group_size=ROW_GROUP_ROWS)


def filter_day(path: Path, out: Path, cfg: I24Config, progress: bool = True) -> dict:
    """Run reader and filter on a day file and write the car-following samples to ``out`` (parquet).

    Returns the counts at each stage.
    """
    from carl_lib.progress import progress_bar as tqdm

    counts = dict.fromkeys(
        (
            "documents",
            "dropped_duplicate_ids",
            "synthetic_documents",
            "points",
            "points_with_kinematics",
            "in_lane",
            "with_leader",
            "dropped_nonpositive_gap",
            "ego_car",
            "above_min_speed",
            "below_max_headway",
            "samples",
        ),
        0,
    )
    min_speed = cfg.min_speed_fraction * cfg.speed_limit_mps
    min_frames = int(round(cfg.min_follow_s / FRAME_S))
    bucket = int(round(cfg.bucket_s / FRAME_S))
    out = Path(out)
    work = Path(tempfile.mkdtemp(prefix=".cf_", dir=out.parent if out.parent.exists() else None))
    matched = None
    try:
        ids: list[str] = []
        try:
            parts = stage_points(Path(path), cfg, work, counts, ids)
            pa.default_memory_pool().release_unused()  # the chunks' buffers, before the buckets need theirs
        except I24FormatError as err:
            kept = out.with_name(out.name + ".partial")
            shutil.rmtree(kept, ignore_errors=True)
            shutil.move(str(work), kept)
            raise I24FormatError(
                f"{err.reason}; the chunks read before it are kept in {kept}", err.document, err.offset
            ) from None
        id_array = pa.array(ids, pa.string())  # taken by index: no Python strings per sample
        tmp_out = work / "samples.parquet"
        schema = pa.schema(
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
        source = "SYNTHETIC stand-in, not I-24 MOTION data" if counts["synthetic_documents"] else "I-24 MOTION"
        writer = pq.ParquetWriter(tmp_out, schema)
        if parts:
            lo, hi = counts.pop("frame_min"), counts.pop("frame_max") + 1
            carry = None
            starts = range(lo, hi, bucket)
            matched = matched_buckets([str(p) for p in parts], starts, bucket)
            for start, m in tqdm(zip(starts, matched), total=len(starts), desc="time buckets", disable=not progress):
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
                order = np.lexsort((rows["frame"], rows["vehicle"]))
                rows = {k: v[order] for k, v in rows.items()}
                run = _runs(rows["vehicle"], rows["frame"], rows["leader"], rows["lane"])
                last = end - 1 if end < hi else None
                n_runs = run[-1] + 1 if len(run) else 0
                run_len = np.bincount(run, minlength=n_runs)
                run_last = np.full(n_runs, -1, dtype=np.int64)
                np.maximum.at(run_last, run, rows["frame"])
                open_run = (run_last == last) if last is not None else np.zeros(n_runs, dtype=bool)
                done = (~open_run)[run]
                good = done & (run_len[run] >= min_frames)
                carry = {k: v[~done] for k, v in rows.items()}
                if good.any():
                    g = {k: v[good] for k, v in rows.items()}
                    counts["samples"] += int(good.sum())
                    writer.write_table(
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
                            schema=schema,
                        )
                    )
        writer.close()
        pa.default_memory_pool().release_unused()  # the buckets' buffers, before the copy needs its own
        check_samples(counts)  # nothing is published (an older result stays) when there is nothing to publish
        # the counts are known only now: the metadata of the file says what every stage kept
        final = work / "final.parquet"
        copy_with_metadata(tmp_out, final, {"source": source, "counts": json.dumps(counts)})
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(final), out)
        shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)  # an earlier failure's chunks
    finally:
        if matched is not None:
            matched.close()  # waits for the bucket being read ahead before its chunk files go
        shutil.rmtree(work, ignore_errors=True)
    return counts
