"""I-24 MOTION: reader on the real fixtures, bad files, the filter on a hand-made scene, the stand-in day."""

import json
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from carl_lib.config import I24Config
from carl_lib.i24 import FEET_TO_M
from carl_lib.i24.cf_filter import OUTPUT_COLUMNS, filter_day
from carl_lib.i24.pipeline import run_filter
from carl_lib.i24.reader import I24FormatError, iter_documents, validate
from carl_lib.i24.staging import kinematics
from carl_lib.i24.synthetic import SyntheticDay, write_day

FIXTURES = Path(__file__).resolve().parent / "data" / "i24"  # two real documents (I-24 MOTION Data Use Agreement)
CFG = I24Config()


def fixture(name):
    return FIXTURES / name


@pytest.mark.parametrize(
    "name, n, speed_range",
    [
        ("i24motion_inception_2022-11-22_traj_638bb843.json", 278, (13.0, 17.7)),
        ("i24motion_2022-11-15_traj_648f27a5.json", 665, (21.1, 29.8)),
    ],
)
def test_reader_on_the_real_fixtures(name, n, speed_range):
    (doc,) = list(iter_documents(fixture(name)))
    assert len(doc["timestamp"]) == n and doc["direction"] == -1
    assert np.median(np.diff(doc["timestamp"])) == pytest.approx(0.04, abs=1e-4)  # 25 Hz
    assert doc["x_position"][-1] < doc["x_position"][0]  # westbound moves toward decreasing x
    kin = kinematics(doc, CFG)
    lo, hi = speed_range
    assert kin["speed"].min() > lo - 1.5 and kin["speed"].max() < hi + 1.5  # feet -> m, positive along travel
    assert np.abs(kin["accel"]).max() < 3.0


def docs_file(tmp_path, docs, text=None):
    path = tmp_path / "day.json"
    path.write_text(text if text is not None else json.dumps(docs))
    return path


def make_doc(
    oid,
    direction,
    x0_ft,
    speed_mps,
    y_ft,
    seconds=20.0,
    cls=0,
    length_ft=15.0,
    t0=1669118400.0,
    lane_change=None,
    lost=None,
):
    t = t0 + np.arange(int(seconds / 0.04)) * 0.04
    x = x0_ft + direction * speed_mps * (t - t0) / FEET_TO_M
    y = np.full(len(t), y_ft)
    if lane_change:
        y[t - t0 >= lane_change[0]] = lane_change[1]
    keep = np.ones(len(t), dtype=bool)
    if lost:
        keep &= ~((t - t0 >= lost[0]) & (t - t0 < lost[1]))
    t, x, y = t[keep], x[keep], y[keep]
    return {
        "_id": {"$oid": oid},
        "timestamp": t.tolist(),
        "x_position": x.tolist(),
        "y_position": y.tolist(),
        "direction": direction,
        "coarse_vehicle_class": cls,
        "length": length_ft,
        "width": 6.0,
        "height": 5.0,
        "first_timestamp": float(t[0]),
        "last_timestamp": float(t[-1]),
    }


def test_bad_documents_and_truncated_files_say_where_and_why(tmp_path):
    good = make_doc("a" * 24, -1, 1000.0, 20.0, 30.0, seconds=2)
    bad = dict(good)
    bad.pop("direction")
    with pytest.raises(I24FormatError, match=r"document 1 .*missing field 'direction'"):
        list(iter_documents(docs_file(tmp_path, [good, bad])))
    text = json.dumps([good, good, good])
    with pytest.raises(I24FormatError, match=r"document 2 .*truncated"):
        list(iter_documents(docs_file(tmp_path, None, text[: len(text) - 200])))
    assert validate(dict(good, direction=0)) == "direction must be -1 or 1, got 0"
    assert "differ in length" in validate(dict(good, x_position=[1.0]))


def test_chunks_read_before_an_error_are_kept(tmp_path):
    docs = [make_doc(f"{k:024x}", -1, 1000.0 + 200 * k, 20.0, 30.0, seconds=3) for k in range(4)]
    text = json.dumps(docs)
    path = docs_file(tmp_path, None, text[: len(text) - 300])
    out = tmp_path / "samples.parquet"
    with pytest.raises(I24FormatError, match=r"document 3 .*kept in .*samples.parquet.partial"):
        filter_day(path, out, I24Config(chunk_points=1), progress=False)
    assert len(list((tmp_path / "samples.parquet.partial").glob("part-*.parquet"))) == 3
    assert not out.exists()
    A = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0)
    B = make_doc("b" * 24, -1, 10000.0 - 30 / FEET_TO_M, 20.0, 30.0)
    filter_day(docs_file(tmp_path, [A, B]), out, I24Config(chunk_points=1), progress=False)  # a good file
    assert out.exists() and not (tmp_path / "samples.parquet.partial").exists()


def test_an_error_before_any_chunk_keeps_no_empty_folder(tmp_path):
    out = tmp_path / "samples.parquet"
    with pytest.raises(I24FormatError) as err:
        filter_day(docs_file(tmp_path, None, '[{"_id": 3}]'), out, CFG, progress=False)
    assert "kept in" not in str(err.value)
    assert not (tmp_path / "samples.parquet.partial").exists() and not out.exists()


def test_filter_out_an_existing_folder_is_refused(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    A = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0)
    with pytest.raises(IsADirectoryError, match=r"results is a folder: give the samples file's path"):
        run_filter(docs_file(tmp_path, [A]), folder, CFG)
    assert not any(folder.iterdir())


def test_filter_finds_the_leader_ahead_in_both_directions(tmp_path):
    # westbound: B 30 m ahead of A (lower x), C 25 m behind A; A leaves for lane 3 at 10 s; C loses 0.5 s at 8 s
    A = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0, lane_change=(10.0, 42.0))
    B = make_doc("b" * 24, -1, 10000.0 - 30 / FEET_TO_M, 20.0, 30.0, length_ft=16.0)
    C = make_doc("c" * 24, -1, 10000.0 + 25 / FEET_TO_M, 20.0, 30.0, lost=(8.0, 8.5))
    # eastbound: E 20 m ahead of D (higher x)
    D = make_doc("d" * 24, 1, 20000.0, 15.0, -30.0)
    E = make_doc("e" * 24, 1, 20000.0 + 20 / FEET_TO_M, 15.0, -30.0, cls=4, length_ft=60.0)
    out = tmp_path / "cf.parquet"
    counts = filter_day(docs_file(tmp_path, [A, B, C, D, E]), out, CFG, progress=False)
    df = pq.read_table(out).to_pandas()
    name = {d["_id"]["$oid"]: k for k, d in zip("ABCDE", [A, B, C, D, E])}
    pairs = {(name[v], name[lead]) for v, lead in zip(df.vehicle_id, df.leader_id)}
    assert pairs == {("A", "B"), ("C", "A"), ("C", "B"), ("D", "E")}  # never the vehicle behind
    assert counts["samples"] == len(df)
    a = df[df.vehicle_id == A["_id"]["$oid"]]
    assert a.time_s.max() - A["timestamp"][0] < 10.0  # A has no leader after its lane change
    np.testing.assert_allclose(a.space_gap_m, 30 - 16 * FEET_TO_M, atol=1e-6)
    np.testing.assert_allclose(a.space_headway_m, 30, atol=1e-6)  # front to front
    d = df[df.vehicle_id == D["_id"]["$oid"]]
    np.testing.assert_allclose(d.space_gap_m, 20 - 60 * FEET_TO_M, atol=1e-6)
    assert list(df.columns) == OUTPUT_COLUMNS
    np.testing.assert_allclose(df[df.direction == -1].ego_speed_mps, 20.0, atol=1e-4)  # float time stamps ~1.7e9 s
    np.testing.assert_allclose(df[df.direction == 1].ego_speed_mps, 15.0, atol=1e-4)
    np.testing.assert_allclose(df.accel_mps2, 0.0, atol=1e-3)
    # C behind A: the 0.5 s gap splits its run; the stretch after the gap but before A leaves is < 5 s and dropped
    c = df[(df.vehicle_id == C["_id"]["$oid"]) & (df.leader_id == A["_id"]["$oid"])]
    assert (c.time_s - C["timestamp"][0]).max() < 8.0


def test_samples_do_not_depend_on_chunk_or_bucket_sizes(tmp_path):
    """Many scratch chunks scanned bucket by bucket through their frame statistics, runs carried over bucket
    edges: the same samples as one chunk and one bucket."""
    docs = [
        make_doc("a" * 24, -1, 10000.0, 20.0, 30.0, seconds=30),
        make_doc("b" * 24, -1, 10000.0 - 30 / FEET_TO_M, 20.0, 30.0, seconds=30),
        make_doc("c" * 24, -1, 10000.0 + 25 / FEET_TO_M, 20.0, 30.0, seconds=30, lost=(8.0, 8.5)),
    ]
    day = docs_file(tmp_path, docs)
    tables = {}
    for name, cfg in {"one": I24Config(), "many": I24Config(chunk_points=200, bucket_s=7.0)}.items():
        counts = filter_day(day, tmp_path / f"{name}.parquet", cfg, progress=False)
        tables[name] = pq.read_table(tmp_path / f"{name}.parquet").to_pandas()
        assert counts["samples"] == len(tables[name]) > 1000
    one, many = (t.sort_values(["vehicle_id", "time_s"]).reset_index(drop=True) for t in tables.values())
    assert one.equals(many)


def test_carl_compat_reproduces_the_originals_wrong_side_leader(tmp_path):
    A = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0)
    B = make_doc("b" * 24, -1, 10000.0 - 30 / FEET_TO_M, 20.0, 30.0)
    out = tmp_path / "compat.parquet"
    run_filter(docs_file(tmp_path, [A, B]), out, CFG, "carl_compat")
    df = pq.read_table(out).to_pandas()
    # westbound: the original's "leader" of B is A, which is behind it; speeds come out negative
    assert set(zip(df.vehicle_id, df.leader_id)) == {(B["_id"]["$oid"], A["_id"]["$oid"])}
    assert (df.ego_speed_mps < 0).all()
    assert list(df.columns) == OUTPUT_COLUMNS
    np.testing.assert_allclose(df.space_headway_m - df.space_gap_m, 15 * FEET_TO_M)
    steps = np.round(np.diff(np.sort(df.time_s.to_numpy())), 2)
    assert set(steps) <= {0.08, 0.12}


@pytest.mark.sumo
def test_stand_in_day_is_seeded_and_in_the_schema(tmp_path):
    day = SyntheticDay(minutes=0.2, warmup_s=30.0, road_length_m=600.0, bottleneck_length_m=100.0, demand_vph=3000)
    write_day(tmp_path / "a.json", day, 1)
    write_day(tmp_path / "b.json", day, 1)
    write_day(tmp_path / "c.json", day, 2)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert (tmp_path / "a.json").read_bytes() != (tmp_path / "c.json").read_bytes()
    docs = list(iter_documents(tmp_path / "a.json"))
    assert len(docs) > 10 and all(d["synthetic"] for d in docs)
    counts = filter_day(tmp_path / "a.json", tmp_path / "a.parquet", CFG, progress=False)
    assert counts["synthetic_documents"] == len(docs)
    assert pq.read_schema(tmp_path / "a.parquet").metadata[b"source"].startswith(b"SYNTHETIC")
    assert {d["direction"] for d in docs} == {-1, 1}
    for d in docs:
        assert np.allclose(np.diff(d["timestamp"]), 0.04, atol=1e-5)
        assert np.sign(d["y_position"]).mean() == -d["direction"]  # westbound y > 0
        assert np.sign(np.diff(d["x_position"])).mean() * d["direction"] > 0.5  # moves in its direction


def test_the_file_must_be_an_uncompressed_json_array(tmp_path):
    good = make_doc("a" * 24, -1, 1000.0, 20.0, 30.0, seconds=2)
    with pytest.raises(I24FormatError, match="must hold a JSON array .* starts with '{'"):
        list(iter_documents(docs_file(tmp_path, None, json.dumps(good))))
    import gzip

    packed = tmp_path / "day.json.gz"
    packed.write_bytes(gzip.compress(json.dumps([good]).encode()))
    with pytest.raises(I24FormatError, match="gzip-compressed: decompress it first"):
        list(iter_documents(packed))


@pytest.mark.parametrize("bad", ["12.5", True])
def test_numbers_must_be_numbers(bad):
    doc = make_doc("a" * 24, -1, 1000.0, 20.0, 30.0, seconds=2)
    doc["x_position"][3] = bad
    assert validate(doc) == f"field 'x_position' holds {type(bad).__name__} where numbers belong"


def test_impossible_pairs_are_dropped_and_counted(tmp_path):
    A = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0)
    B = make_doc("b" * 24, -1, 10000.0 - 30 / FEET_TO_M, 20.0, 30.0, length_ft=16.0)
    ghost = dict(make_doc("f" * 24, -1, 10000.0 - 1 / FEET_TO_M, 20.0, 30.0), _id={"$oid": "f" * 24})  # A again
    twin = dict(B)  # the same id twice
    out = tmp_path / "cf.parquet"
    counts = filter_day(docs_file(tmp_path, [A, B, ghost, twin]), out, CFG, progress=False)
    df = pq.read_table(out).to_pandas()
    assert counts["dropped_duplicate_ids"] == 1 and counts["dropped_nonpositive_gap"] > 0
    assert (df.space_gap_m > 0).all() and (df.vehicle_id != df.leader_id).all()
    assert json.loads(pq.read_schema(out).metadata[b"counts"]) == counts  # the file says what each stage kept


def test_a_filter_that_keeps_nothing_says_why_and_keeps_the_old_result(tmp_path):
    from carl_lib.i24.cf_filter import NoSamplesError

    out = tmp_path / "cf.parquet"
    out.write_bytes(b"an older result")
    alone = make_doc("a" * 24, -1, 10000.0, 20.0, 30.0)
    with pytest.raises(NoSamplesError, match=r"no leader-follower pairs .*with_leader = 0"):
        run_filter(docs_file(tmp_path, [alone]), out, CFG)
    assert out.read_bytes() == b"an older result"


def test_carl_compat_on_a_real_fixture_says_why_it_keeps_nothing(tmp_path):
    from carl_lib.i24.cf_filter import NoSamplesError

    path = fixture("i24motion_inception_2022-11-22_traj_638bb843.json")
    with pytest.raises(NoSamplesError, match="no sedan or midsize car"):
        run_filter(path, tmp_path / "c.parquet", CFG, "carl_compat")


def stand_in_with_duplicates(tmp_path):
    """A stand-in day whose second half repeats two ids of the first half (one of them twice) and one of its own."""
    day = SyntheticDay(minutes=0.3, warmup_s=30.0, road_length_m=600.0, bottleneck_length_m=100.0, demand_vph=3000)
    write_day(tmp_path / "base.json", day, 3)
    docs = json.loads((tmp_path / "base.json").read_text())
    moved = dict(docs[0], x_position=[x + 40 for x in docs[0]["x_position"]])
    docs += [moved, docs[1], docs[-1], moved]
    path = tmp_path / "day.json"
    path.write_text("[" + ",\n".join(json.dumps(d) for d in docs) + "]\n")
    return path, docs


@pytest.mark.sumo  # the stand-in day is simulated
def test_two_process_staging_writes_the_one_pass_file_byte_for_byte(tmp_path, monkeypatch):
    """The day split at a document boundary and staged in two processes: the same samples, row order, counts and
    metadata as one pass, duplicate ids across the halves included."""
    import carl_lib.i24.cf_filter as cf
    import carl_lib.i24.staging as staging
    from carl_lib.i24.reader import split_offset

    day, docs = stand_in_with_duplicates(tmp_path)
    comma = split_offset(day)
    first = list(iter_documents(day, (0, comma)))
    second = list(iter_documents(day, (comma + 1, day.stat().st_size)))
    assert len(first) + len(second) == len(docs) and first and second
    assert [d["_id"] for d in first + second] == [d["_id"] for d in docs]
    assert {d["_id"]["$oid"] for d in first} & {d["_id"]["$oid"] for d in second[-3:]}  # repeats across the split
    one = filter_day(day, tmp_path / "one.parquet", CFG, progress=False)
    monkeypatch.setattr(cf, "PARALLEL_MIN_BYTES", 0)
    calls, join = [], staging.joined
    monkeypatch.setattr(staging, "joined", lambda spans: calls.append(len(spans)) or join(spans))
    two = filter_day(day, tmp_path / "two.parquet", CFG, progress=False)
    assert calls == [2]  # really two halves
    assert one == two and one["dropped_duplicate_ids"] == 4 and one["samples"] > 100
    assert (tmp_path / "one.parquet").read_bytes() == (tmp_path / "two.parquet").read_bytes()


@pytest.mark.sumo  # the stand-in day is simulated
def test_a_bad_second_half_is_reported_as_one_pass_reports_it(tmp_path, monkeypatch):
    import carl_lib.i24.cf_filter as cf
    from carl_lib.i24.reader import split_offset

    day, docs = stand_in_with_duplicates(tmp_path)
    docs[-2] = dict(docs[-2], direction=3)
    day.write_text("[" + ",\n".join(json.dumps(d) for d in docs) + "]\n")
    assert split_offset(day) is not None  # the two-process pass is tried, and its bad half sends it to one pass
    errors = {}
    for name, threshold in (("one", 1 << 40), ("two", 0)):
        monkeypatch.setattr(cf, "PARALLEL_MIN_BYTES", threshold)
        with pytest.raises(I24FormatError) as err:
            filter_day(day, tmp_path / f"{name}.parquet", I24Config(chunk_points=1000), progress=False)
        errors[name] = str(err.value).replace(f"{name}.parquet", "")
        assert err.value.document == len(docs) - 2
        assert not (tmp_path / f"{name}.parquet").exists()
        assert list((tmp_path / f"{name}.parquet.partial").glob("part-*.parquet"))  # the one pass's chunks
    assert errors["one"] == errors["two"]


@pytest.mark.sumo  # the stand-in day is simulated
def test_a_split_inside_a_document_falls_back_to_one_pass(tmp_path, monkeypatch):
    """The split pattern can match inside a document (a nested object with an "_id"): both halves then fail to
    parse, and the file is read in one pass, with the one-pass result."""
    import carl_lib.i24.cf_filter as cf
    import carl_lib.i24.staging as staging
    from carl_lib.i24.reader import split_offset

    day, docs = stand_in_with_duplicates(tmp_path)
    middle = len(docs) // 2
    docs[middle] = dict(docs[middle], fragments=[{"_id": k} for k in range(20000)])  # where the split falls
    day.write_text("[" + ",\n".join(json.dumps(d) for d in docs) + "]\n")
    comma = split_offset(day)
    text = day.read_bytes()
    assert text.index(b'"fragments"') < comma < text.index(b'"fragments"') + 200_000  # inside that document
    one = filter_day(day, tmp_path / "one.parquet", CFG, progress=False)
    monkeypatch.setattr(cf, "PARALLEL_MIN_BYTES", 0)
    calls, join = [], staging.joined
    monkeypatch.setattr(staging, "joined", lambda spans: calls.append(len(spans)) or join(spans))
    assert filter_day(day, tmp_path / "two.parquet", CFG, progress=False) == one
    assert calls == [1]  # the halves were given up for one pass
    assert (tmp_path / "one.parquet").read_bytes() == (tmp_path / "two.parquet").read_bytes()


def test_bucket_order_is_the_four_key_lexsort():
    from carl_lib.i24.cf_filter import bucket_order

    rng = np.random.default_rng(0)
    n = 5000
    s = rng.choice(np.arange(30.0), n)  # many ties in every key
    lane = rng.integers(0, 5, n).astype(np.int8)
    direction = rng.choice(np.array([-1, 1], dtype=np.int8), n)
    for frame in (1_700_000_000 * 25 + rng.integers(0, 50, n), rng.integers(0, 3, n) << 33):  # packed; apart
        expected = np.lexsort((s, frame, lane, direction))
        assert np.array_equal(bucket_order(s, frame, lane, direction), expected)
    assert len(bucket_order(s[:0], frame[:0], lane[:0], direction[:0])) == 0


def test_vehicle_frame_order_is_the_two_key_lexsort():
    from carl_lib.i24.cf_filter import vehicle_frame_order

    rng = np.random.default_rng(1)
    vehicle = rng.integers(0, 40, 5000).astype(np.int32)
    for frame in (1_700_000_000 * 25 + rng.integers(0, 30, 5000), rng.integers(0, 3, 5000) << 33):  # packed; apart
        assert np.array_equal(vehicle_frame_order(vehicle, frame), np.lexsort((frame, vehicle)))


def reference_samples(day, cfg):
    """The corrected filter written plainly with pandas, one bucket for the whole day: every sample of every
    direction, ordered by vehicle (file order) and time, as the filter orders them within a bucket."""
    import pandas as pd

    from carl_lib.i24 import FRAME_S

    rows, seen = [], {}
    for doc in iter_documents(day):
        if doc["_id"]["$oid"] in seen:
            continue
        seen[doc["_id"]["$oid"]] = len(seen)
        kin = kinematics(doc, cfg)
        if kin is not None:
            rows.append(
                pd.DataFrame(
                    {
                        **kin,
                        "vehicle": seen[doc["_id"]["$oid"]],
                        "direction": doc["direction"],
                        "cls": doc["coarse_vehicle_class"],
                        "length": doc["length"] * FEET_TO_M,
                    }
                )
            )
    p = pd.concat(rows, ignore_index=True)
    p = p[p.lane >= 0].sort_values(["direction", "lane", "frame", "s_m"], kind="stable")
    ahead = p.groupby(["direction", "lane", "frame"]).shift(-1)  # the next vehicle ahead in the same lane and frame
    p = p.assign(leader=ahead.vehicle, leader_speed=ahead.speed, spacing=ahead.s_m - p.s_m)
    p = p.assign(gap=p.spacing - ahead.length).dropna(subset=["leader"])
    keep = (p.gap > 0) & p.cls.isin(cfg.ego_classes) & (p.speed > cfg.min_speed_fraction * cfg.speed_limit_mps)
    p = p[keep & (p.gap < cfg.max_headway_m)].sort_values(["vehicle", "frame"], kind="stable")
    new = (p.vehicle.diff() != 0) | (p.leader.diff() != 0) | (p.lane.diff() != 0) | (p.frame.diff() != 1)
    run = new.cumsum()
    p = p[run.map(run.value_counts()) >= round(cfg.min_follow_s / FRAME_S)]
    ids = list(seen)
    return pd.DataFrame(
        {
            "vehicle_id": [ids[v] for v in p.vehicle],
            "leader_id": [ids[int(v)] for v in p.leader],
            "time_s": p.frame.to_numpy() * FRAME_S,
            "ego_speed_mps": p.speed.to_numpy(),
            "leader_speed_mps": p.leader_speed.to_numpy(),
            "space_headway_m": p.spacing.to_numpy(),
            "space_gap_m": p.gap.to_numpy(),
            "accel_mps2": p.accel.to_numpy(),
            "lane": p.lane.to_numpy().astype(np.int8),
            "direction": p.direction.to_numpy().astype(np.int8),
        }
    )


@pytest.mark.sumo  # the stand-in day is simulated
@pytest.mark.parametrize("processes", [1, 2])
def test_the_filter_is_the_plain_reference_in_content_and_order(tmp_path, monkeypatch, processes):
    """Both directions, duplicate ids, the two directions matched apart and merged (on one or two processes): the
    samples of a plain pandas filter, row for row, with one bucket; with buckets of 7 s the same rows."""
    import carl_lib.i24.cf_filter as cf

    monkeypatch.setattr(cf, "PARALLEL_MIN_BYTES", 0 if processes == 2 else 1 << 40)
    day, _ = stand_in_with_duplicates(tmp_path)
    whole = I24Config(bucket_s=1e6)
    expected = reference_samples(day, whole)
    assert len(expected) > 1000 and set(expected.direction) == {-1, 1}
    filter_day(day, tmp_path / "one_bucket.parquet", whole, progress=False)
    got = pq.read_table(tmp_path / "one_bucket.parquet").to_pandas()
    import pandas.testing as pd_testing

    pd_testing.assert_frame_equal(got, expected, check_exact=True)
    filter_day(day, tmp_path / "buckets.parquet", I24Config(bucket_s=7.0), progress=False)
    bucketed = pq.read_table(tmp_path / "buckets.parquet").to_pandas()
    order = ["vehicle_id", "time_s"]
    pd_testing.assert_frame_equal(
        bucketed.sort_values(order, kind="stable").reset_index(drop=True),
        got.sort_values(order, kind="stable").reset_index(drop=True),
        check_exact=True,
    )


def few_documents(k: int = 12) -> list[dict]:
    return [make_doc(f"{i:024x}", (-1, 1)[i % 2], 1000.0 + 150 * i, 20.0, 30.0, seconds=2) for i in range(k)]


def same_documents(a: list[dict], b: list[dict]) -> bool:
    return len(a) == len(b) and all(
        all(np.array_equal(x[key], y[key]) for key in ("timestamp", "x_position", "y_position"))
        and all(x[key] == y[key] for key in ("_id", "direction", "coarse_vehicle_class", "length"))
        for x, y in zip(a, b)
    )


@pytest.mark.parametrize("block_bytes", [200, 3000, 1 << 22])
def test_blocks_cut_anywhere_give_the_documents_ijson_gives(tmp_path, monkeypatch, block_bytes):
    """Typed blocks of any size (a block shorter than a document waits for the next), no slower path taken."""
    import carl_lib.i24.reader as reader

    path = docs_file(tmp_path, few_documents())
    one_by_one = list(reader._documents_one_by_one(open(path, "rb"), 1, path.stat().st_size, 0))
    monkeypatch.setattr(reader, "BLOCK_BYTES", block_bytes)
    monkeypatch.setattr(reader, "_documents_one_by_one", None)  # a valid file never needs it
    typed = list(iter_documents(path))
    assert same_documents(typed, one_by_one) and len(typed) == 12
    size = path.stat().st_size
    comma = reader.split_offset(path)
    halves = list(iter_documents(path, (0, comma))) + list(iter_documents(path, (comma + 1, size)))
    assert same_documents(halves, typed)


@pytest.mark.parametrize(
    "field, bad, reason",
    [
        ("x_position", "12.5", "field 'x_position' holds str where numbers belong"),
        ("timestamp", True, "field 'timestamp' holds bool where numbers belong"),
        ("direction", 1.0, "field 'direction' has type float"),
        ("length", True, "field 'length' has type bool"),
        ("direction", 2, "direction must be -1 or 1, got 2"),
    ],
)
def test_the_typed_decoder_refuses_what_validate_refuses(tmp_path, field, bad, reason):
    docs = few_documents()
    if isinstance(docs[7][field], list):
        docs[7][field][3] = bad
    else:
        docs[7][field] = bad
    with pytest.raises(I24FormatError, match=rf"document 7 .*{re.escape(reason)}"):
        list(iter_documents(docs_file(tmp_path, docs)))
