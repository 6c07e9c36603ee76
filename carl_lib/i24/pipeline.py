"""One entry point for both filter modes, writing the same parquet schema."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from carl_lib.config import I24Config, choices
from carl_lib.i24.carl_compat import compat_filter
from carl_lib.i24.cf_filter import filter_day

MODES = choices(I24Config, "mode")


def run_filter(day_file: Path, out: Path, cfg: I24Config, mode: str | None = None, progress: bool = False) -> dict:
    """Filter ``day_file`` into ``out`` with the corrected or the carl_compat pipeline; returns stage counts."""
    mode = mode or cfg.mode
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if not Path(day_file).is_file():
        raise FileNotFoundError(f"no day file at {day_file}")
    if Path(out).is_dir():
        example = Path(out) / "samples.parquet"
        raise IsADirectoryError(f"{out} is a folder: give the samples file's path, e.g. {example}")
    if mode == "corrected":
        return filter_day(day_file, out, cfg, progress=progress)
    if cfg.source != "i24_motion":
        raise ValueError(
            f"mode carl_compat is the original notebook's I-24 MOTION parser; i24.source is {cfg.source!r}"
        )
    frame, counts = compat_filter(day_file)
    from carl_lib.artifacts import write_bytes_atomic

    sink = pa.BufferOutputStream()
    table = pa.Table.from_pandas(frame, preserve_index=False)
    source = "SYNTHETIC stand-in, not I-24 MOTION data" if counts["synthetic_documents"] else "I-24 MOTION"
    pq.write_table(table.replace_schema_metadata({"source": source, "mode": "carl_compat"}), sink)
    write_bytes_atomic(Path(out), sink.getvalue().to_pybytes())
    return counts
