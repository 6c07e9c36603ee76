"""A synthetic stand-in for an I-24 MOTION day file, generated from a SUMO freeway. It is NOT real data.

Both directions of a straight multi-lane freeway end in a lane drop, so queues and stop-and-go waves form
upstream. Drivers are heterogeneous: every vehicle class has several driver types with their own IDM
parameters and desired-speed spread. Vehicles are recorded at 25 Hz and written in the INCEPTION schema (feet,
back-centre positions, westbound toward decreasing x, lanes as bands in y, coarse classes), with position
errors of the size the dataset reports (a smooth Gaussian process, sd 2.6 ft) and fragmented tracks. Every
document carries ``"synthetic": true`` and ``compute_node_id: "synthetic"``.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carl_lib.artifacts import write_text_atomic
from carl_lib.i24 import FEET_TO_M, FRAME_S
from carl_lib.limits import MAX_SYNTHETIC_MINUTES

T0_UNIX = 1669118400.0
"""2022-11-22 06:00 CST, the start of the day CARL used."""
X_ORIGIN_FT = 309804.0625
"""The MVT frame's origin (Mill Creek Bridge), so that x values look like the dataset's."""
LANE_WIDTH_FT = 12.0
FIRST_LANE_Y_FT = 18.0
"""Centre of the leftmost lane; westbound y is positive, eastbound negative (as in the released files)."""

# coarse class: (share, length ft, width ft, height ft, accel range, decel range, tau range, speed factor)
CLASSES = {
    0: (0.42, 15.5, 6.0, 4.8, (1.2, 2.6), (2.5, 4.5), (0.8, 1.6), 1.05),  # sedan
    1: (0.28, 16.5, 6.4, 5.8, (1.0, 2.4), (2.5, 4.5), (0.8, 1.6), 1.02),  # midsize
    2: (0.10, 19.0, 6.8, 6.2, (1.0, 2.2), (2.5, 4.0), (0.9, 1.7), 1.00),  # pickup
    3: (0.08, 17.5, 6.6, 7.0, (0.9, 2.0), (2.5, 4.0), (1.0, 1.8), 0.98),  # van
    4: (0.07, 65.0, 8.5, 13.5, (0.4, 1.0), (1.5, 3.0), (1.4, 2.2), 0.90),  # semi
    5: (0.05, 30.0, 8.0, 11.0, (0.5, 1.2), (1.5, 3.0), (1.2, 2.0), 0.92),  # truck
}


@dataclass(frozen=True)
class SyntheticDay:
    """Settings of the stand-in day."""

    minutes: float = 10.0
    road_length_m: float = 1800.0
    bottleneck_length_m: float = 300.0
    lanes: int = 4
    bottleneck_lanes: int = 2
    demand_vph: float = 4200.0
    """Vehicles per hour entering each direction."""
    drivers_per_class: int = 6
    warmup_s: float = 180.0
    """Simulated before recording starts, so that the queues have formed."""
    position_noise_ft: float = 2.6
    """sd of the position error (dataset paper, Table VI)."""
    noise_correlation_s: float = 2.0
    lateral_noise_ft: float = 0.5
    fragment_probability: float = 0.1
    """Share of tracks split into two documents with lost samples between them."""

    def __post_init__(self) -> None:
        check_minutes(self.minutes)


def check_minutes(minutes: float) -> float:
    """``minutes`` if a stand-in day can last that long: more than 0, at most :data:`MAX_SYNTHETIC_MINUTES`
    (NaN, a negative or zero length would write a day of nothing, or simulate without end)."""
    if not 0 < minutes <= MAX_SYNTHETIC_MINUTES:
        raise ValueError(
            f"a synthetic day lasts more than 0 and at most {MAX_SYNTHETIC_MINUTES:,} minutes, got {minutes}"
        )
    return minutes


def _network(folder: Path, day: SyntheticDay) -> Path:
    from carl_lib.sim.sumo_ring import sumo_binary

    L, B = day.road_length_m, day.bottleneck_length_m
    (folder / "fw.nod.xml").write_text(
        "<nodes>\n"
        f'  <node id="w_end" x="0" y="0"/><node id="w_drop" x="{B}" y="0"/>\n'
        f'  <node id="e_drop" x="{L - B}" y="0"/><node id="e_end" x="{L}" y="0"/>\n'
        "</nodes>\n"
    )
    sp = 31.29  # 70 mph
    (folder / "fw.edg.xml").write_text(
        "<edges>\n"
        f'  <edge id="eb" from="w_end" to="e_drop" numLanes="{day.lanes}" speed="{sp}"/>\n'
        f'  <edge id="eb_drop" from="e_drop" to="e_end" numLanes="{day.bottleneck_lanes}" speed="{sp}"/>\n'
        f'  <edge id="wb" from="e_end" to="w_drop" numLanes="{day.lanes}" speed="{sp}" shape="{L},40 {B},40"/>\n'
        f'  <edge id="wb_drop" from="w_drop" to="w_end" numLanes="{day.bottleneck_lanes}" speed="{sp}" '
        f'shape="{B},40 0,40"/>\n'
        "</edges>\n"
    )
    net = folder / "fw.net.xml"
    subprocess.run(
        [
            sumo_binary("netconvert"),
            "-n",
            str(folder / "fw.nod.xml"),
            "-e",
            str(folder / "fw.edg.xml"),
            "-o",
            str(net),
            "--no-turnarounds",
            "true",
            "--no-warnings",
            "true",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return net


def _routes(folder: Path, day: SyntheticDay, rng: np.random.Generator) -> Path:
    types = []
    for cls, (share, length, _w, _h, acc, dec, tau, speed) in CLASSES.items():
        for k in range(day.drivers_per_class):
            types.append(
                f'    <vType id="c{cls}_d{k}" probability="{share / day.drivers_per_class:.6f}" carFollowModel="IDM" '
                f'length="{length * FEET_TO_M:.3f}" minGap="{rng.uniform(1.5, 3.0):.2f}" '
                f'accel="{rng.uniform(*acc):.2f}" decel="{rng.uniform(*dec):.2f}" tau="{rng.uniform(*tau):.2f}" '
                f'speedFactor="normc({speed * rng.uniform(0.95, 1.08):.3f},0.08,0.6,1.4)" delta="4" '
                f'lcSpeedGain="{rng.uniform(0.5, 2.0):.2f}" lcAssertive="{rng.uniform(0.8, 1.5):.2f}"/>'
            )
    end = day.warmup_s + day.minutes * 60.0
    flows = "".join(
        f'  <flow id="{d}" type="drivers" route="r_{d}" begin="0" end="{end}" vehsPerHour="{day.demand_vph}" '
        f'departLane="random" departSpeed="desired"/>\n'
        for d in ("eb", "wb")
    )
    path = folder / "fw.rou.xml"
    path.write_text(
        '<routes>\n  <vTypeDistribution id="drivers">\n' + "\n".join(types) + "\n  </vTypeDistribution>\n"
        '  <route id="r_eb" edges="eb eb_drop"/>\n  <route id="r_wb" edges="wb wb_drop"/>\n' + flows + "</routes>\n"
    )
    return path


def _smooth_noise(rng: np.random.Generator, n: int, sd: float, correlation_s: float) -> np.ndarray:
    """Smooth position error on the 25 Hz grid: white noise convolved with a Gaussian kernel of width
    ``correlation_s``, scaled to sd ``sd`` (the reconciled data are smooth, so their errors are too)."""
    width = max(1, int(round(correlation_s / FRAME_S)))
    kernel = np.exp(-0.5 * (np.arange(-4 * width, 4 * width + 1) / width) ** 2)
    white = rng.normal(size=n + len(kernel) - 1)
    smooth = np.convolve(white, kernel / np.sqrt((kernel**2).sum()), mode="valid")
    return sd * smooth


def simulate_tracks(day: SyntheticDay, seed: int) -> list[dict]:
    """Run the freeway in SUMO at 25 Hz; returns per vehicle: class, direction, frames, x (m), lane index."""
    import libsumo as sim

    rng = np.random.default_rng(seed)
    tracks: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="carl_i24_") as tmp:
        folder = Path(tmp)
        net, routes = _network(folder, day), _routes(folder, day, rng)
        sim.start(
            [
                "sumo",
                "-n",
                str(net),
                "-r",
                str(routes),
                "--step-length",
                repr(FRAME_S),
                "--no-step-log",
                "true",
                "--no-warnings",
                "true",
                "--seed",
                str(seed % 2**31),
                "--time-to-teleport",
                "-1",
            ]
        )
        try:
            tc = sim.constants
            warm = int(round(day.warmup_s / FRAME_S))
            total = warm + int(round(day.minutes * 60.0 / FRAME_S))
            for step in range(total):
                sim.simulationStep()
                for vid in sim.simulation.getDepartedIDList():
                    sim.vehicle.subscribe(vid, (tc.VAR_POSITION, tc.VAR_LANE_INDEX, tc.VAR_ROAD_ID))
                if step < warm:
                    continue
                frame = step - warm
                for vid, res in sim.vehicle.getAllSubscriptionResults().items():
                    tr = tracks.get(vid)
                    if tr is None:
                        vtype = sim.vehicle.getTypeID(vid)
                        tr = tracks[vid] = {
                            "cls": int(vtype[1]),
                            "dir": 1 if vid.startswith("eb") else -1,
                            "frames": [],
                            "x": [],
                            "lane": [],
                            "lanes_here": [],
                        }
                    road = res[tc.VAR_ROAD_ID]
                    tr["frames"].append(frame)
                    tr["x"].append(res[tc.VAR_POSITION][0])
                    tr["lane"].append(res[tc.VAR_LANE_INDEX])
                    tr["lanes_here"].append(day.bottleneck_lanes if road.endswith("_drop") else day.lanes)
        finally:
            sim.close()
    return [dict(tr, id=vid) for vid, tr in tracks.items() if len(tr["frames"]) >= 25]


def _oid(rng: np.random.Generator) -> str:
    return rng.bytes(12).hex()


def to_documents(tracks: list[dict], day: SyntheticDay, seed: int) -> list[dict]:
    """INCEPTION-schema documents from SUMO tracks, with position errors and fragments."""
    rng = np.random.default_rng([seed, 1])
    docs = []
    for tr in tracks:
        cls = tr["cls"]
        _share, length_ft, width_ft, height_ft = CLASSES[cls][:4]
        frames = np.asarray(tr["frames"])
        d = tr["dir"]
        front_m = np.asarray(tr["x"])
        back_ft = X_ORIGIN_FT + front_m / FEET_TO_M - d * length_ft
        back_ft = back_ft + _smooth_noise(rng, len(frames), day.position_noise_ft, day.noise_correlation_s)
        # lanes numbered from the left: SUMO's index 0 is the rightmost lane
        from_left = np.asarray(tr["lanes_here"]) - 1 - np.asarray(tr["lane"])
        y_ft = d * -1 * (FIRST_LANE_Y_FT + LANE_WIDTH_FT * from_left) + rng.normal(0, day.lateral_noise_ft, len(frames))
        pieces = [slice(0, len(frames))]
        if len(frames) > 200 and rng.random() < day.fragment_probability:
            cut = int(rng.integers(50, len(frames) - 100))
            lost = int(rng.integers(5, 50))
            pieces = [slice(0, cut), slice(cut + lost, len(frames))]
        ids = [_oid(rng) for _ in pieces]
        for k, piece in enumerate(pieces):
            t = T0_UNIX + frames[piece] * FRAME_S
            x = back_ft[piece]
            docs.append(
                {
                    "_id": {"$oid": ids[k]},
                    "timestamp": [round(v, 7) for v in t.tolist()],
                    "x_position": [round(v, 4) for v in x.tolist()],
                    "y_position": [round(v, 4) for v in y_ft[piece].tolist()],
                    "first_timestamp": round(float(t[0]), 7),
                    "last_timestamp": round(float(t[-1]), 7),
                    "starting_x": round(float(x[0]), 4),
                    "ending_x": round(float(x[-1]), 4),
                    "length": length_ft,
                    "width": width_ft,
                    "height": height_ft,
                    "direction": d,
                    "coarse_vehicle_class": cls,
                    "fine_vehicle_class": -1,
                    "configuration_id": -1,
                    "road_segment_ids": [-1],
                    "flags": ["Lost"] if k < len(pieces) - 1 else ["Exit FOV"],
                    "merged_ids": [[{"$oid": i} for i in ids]],
                    "fragment_ids": [{"$oid": i} for i in ids],
                    "local_fragment_id": [[int(rng.integers(1, 10**6))]],
                    "compute_node_id": "synthetic",
                    "x_score": round(float(rng.uniform(1, 4)), 3),
                    "y_score": round(float(rng.uniform(0.1, 1)), 3),
                    "synthetic": True,
                }
            )
    docs.sort(key=lambda doc: doc["_id"]["$oid"])  # day files come in ObjectId order
    return docs


def write_day(path: Path, day: SyntheticDay, seed: int) -> dict:
    """Simulate and write a stand-in day file (atomically); returns counts."""
    docs = to_documents(simulate_tracks(day, seed), day, seed)
    write_text_atomic(Path(path), "[" + ",\n".join(json.dumps(d, separators=(", ", ": ")) for d in docs) + "]\n")
    return {"documents": len(docs), "points": sum(len(d["timestamp"]) for d in docs), "synthetic": True}
