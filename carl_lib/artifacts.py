"""Where products go, and how they are written: atomically, with their provenance."""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import shutil
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

from carl_lib import numeric_platform
from carl_lib.config import REPO_ROOT, check_profile_name

PRETRAINED_DIR = REPO_ROOT / "carl_lib" / "pretrained"
"""The shipped models: the paper profile's policies and classifier, the original profile's (``original/``), the
authors' converted ones (``authors/``)."""


def pct(penetration: float) -> str:
    """Folder and file tag of a penetration: 0.05 -> ``p05``, 0.2 -> ``p20``."""
    return f"p{round(penetration * 100):02d}"


PROVENANCE_PACKAGES = ("numpy", "eclipse-sumo", "libsumo", "torch", "stable-baselines3", "pandas", "pyarrow")


class MissingArtifactError(FileNotFoundError):
    """An input that an earlier notebook or command writes is not there yet."""


def artifacts_root() -> Path:
    """``$CARL_ARTIFACTS`` if set, else ``artifacts/`` at the top of the repository; a NotADirectoryError when it
    names something other than a folder (a file: every product would be "missing", every write would fail)."""
    root = Path(os.environ.get("CARL_ARTIFACTS", REPO_ROOT / "artifacts"))
    if root.exists() and not root.is_dir():
        raise NotADirectoryError(
            f"CARL_ARTIFACTS={root} is not a folder: point it at a folder, or unset it for artifacts/"
        )
    return root


def notebook_dir(profile: str, notebook: str) -> Path:
    """``artifacts/<profile>/<notebook>/``, created."""
    path = artifacts_root() / check_profile_name(profile) / notebook
    path.mkdir(parents=True, exist_ok=True)
    return path


def require(path: Path, made_by: str) -> Path:
    """Stop with a message naming what to run first when ``path`` does not exist."""
    if not Path(path).exists():
        raise MissingArtifactError(f"{path} is missing: run {made_by} first")
    return Path(path)


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (hex), to tell whether an input changed."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no inf or NaN; null means "not finite"
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if all(type(v) is int or (type(v) is float and math.isfinite(v)) for v in value):
            return list(value)  # a series of plain numbers (a rollout's speed series): nothing to convert
        return [_json_safe(v) for v in value]
    if hasattr(value, "item"):  # numpy scalars
        return _json_safe(value.item())
    return value


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write to a temporary file beside ``path``, then rename: readers never see half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes owner-only files; artifacts are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Atomic text file (UTF-8)."""
    return write_bytes_atomic(path, text.encode())


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """Atomic JSON with sorted keys (byte-stable for equal data); non-finite floats become null."""
    return write_text_atomic(path, json.dumps(_json_safe(data), indent=2, sort_keys=True) + "\n")


def publish_dir(tmp_dir: Path, final_dir: Path) -> None:
    """Move a fully written directory into place in one rename, replacing an older one."""
    final_dir.parent.mkdir(parents=True, exist_ok=True)
    if final_dir.exists():
        old = final_dir.with_name(f".{final_dir.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(final_dir, old)
        os.replace(tmp_dir, final_dir)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp_dir, final_dir)


def git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def stable_provenance() -> dict[str, Any]:
    """Python and package versions: what a committed product records (the commit and wall times of a run change
    with every run and go to the untracked artifacts instead)."""
    return {k: v for k, v in provenance().items() if k != "git_commit"}


def provenance() -> dict[str, Any]:
    """Git commit, Python and package versions, and the numeric platform the process runs on."""
    versions = {}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "packages": versions,
        "numeric_platform": numeric_platform.describe(),
    }


def write_meta(folder: Path, parameters: dict[str, Any], seed: int | None = None, **more: dict[str, Any]) -> Path:
    """``meta.json``: parameters, seed, what else the run records (``more``: e.g. the earlier products it read),
    git commit, package versions; paths inside the artifacts root or the repository relative to it."""
    extra = {key: relative_paths(value) for key, value in more.items() if value}
    record = {"parameters": relative_paths(parameters), "seed": seed, **extra}  # no checkout's path in the record
    return write_json(Path(folder) / "meta.json", {**record, **provenance()})


def write_summary(folder: Path, summary: dict[str, Any]) -> Path:
    """``summary.json``: the headline numbers the notebook's last cell prints, and the SHA-256 of every product in
    its folder (``products``), which marks the run complete: downstream notebooks read only products that match.
    Paths inside the artifacts root or the repository are written relative to it (``artifacts/...``,
    ``carl_lib/...``), so that summaries do not differ from machine to machine."""
    folder = Path(folder)
    made = {str(p.relative_to(folder)): file_digest(p) for p in product_files(folder)}
    return write_json(folder / "summary.json", relative_paths({**summary, "products": made}))


PRODUCT_SUFFIXES = (".csv", ".md", ".tex", ".png", ".pdf", ".npz", ".parquet", ".zip", ".json")
WORKING_MATERIAL = (
    "rollouts",
    "parity_rollouts",
    "rollouts_fig4",
    "rollouts_attribution",
    "checkpoints",
    "seeds",  # a training sweep's candidates; the policy kept is a product
    "tb",
    "synthetic_i24_day.json",
    "summary.json",
    "meta.json",
    "record.json",
    "run.json",
    "curve.json",
)
"""Folders and files of a notebook's folder that are not its products: rollouts, training state, the stand-in
day, the run's own records."""


def regular_inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is a regular file of ``folder`` itself: no symbolic link on the way, nothing that resolves
    outside it (a link planted in a run's folder must not carry another file into a manifest or a book)."""
    path, folder = Path(path), Path(folder).resolve()
    if path.is_symlink() or not path.is_file():
        return False
    return path.resolve().is_relative_to(folder)


def product_files(folder: Path) -> list[Path]:
    """The products in a notebook's folder: tables, figures, models, samples, policies; not working material, and
    never a file reached through a symbolic link."""
    folder = Path(folder)
    found = []
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder)
        scratch = any(part.startswith(".") or part.endswith(".partial") for part in rel.parts)  # staging, chunks
        if path.suffix in PRODUCT_SUFFIXES and not set(rel.parts) & set(WORKING_MATERIAL):
            if not scratch and regular_inside(path, folder):
                found.append(path)
    return found


def relative_paths(value: Any) -> Any:
    """``value`` with every string that is a path inside the artifacts root or the repository made relative."""
    if isinstance(value, dict):
        return {k: relative_paths(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [relative_paths(v) for v in value]
    if isinstance(value, (str, Path)) and os.path.isabs(str(value)):
        path = Path(value)
        for root, prefix in ((artifacts_root(), Path("artifacts")), (REPO_ROOT, Path())):
            try:
                return str(prefix / path.relative_to(root))
            except ValueError:
                continue
    return str(value) if isinstance(value, Path) else value


ZIP_DATE = (1980, 1, 1, 0, 0, 0)
"""The earliest date a zip entry can hold: no clock in the bytes."""


def zip_bytes_stable(members: dict[str, bytes]) -> bytes:
    """A zip of ``members`` (in their order) whose bytes depend on their contents only: fixed dates and
    permissions, no compression."""
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED) as zf:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = 3  # "unix", whatever machine writes it
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    return buf.getvalue()


class ProductFileError(ValueError):
    """A product file that cannot be read as what it claims to be; the message names the file."""


MAX_PRODUCT_JSON_BYTES = 256 << 20
"""The largest JSON file of the suite's own it reads (an executed notebook with its figures is some megabytes)."""


def read_json(path: Path, limit: int = MAX_PRODUCT_JSON_BYTES) -> Any:
    """A JSON file of the suite's own (a rollout's metrics, a summary, a manifest, an executed notebook), its size
    and nesting bounded before it is parsed; else one line that names the file."""
    from carl_lib.limits import LimitError, check_file_size, loads_json

    path = Path(path)
    try:
        check_file_size(path, limit)
        return loads_json(path.read_bytes(), str(path))
    except LimitError as err:
        raise ProductFileError(f"{err}: not a file the suite wrote; remake it (or delete it)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProductFileError(f"{path}: not readable JSON ({str(err)[:120]}); remake it (or delete it)") from None


SHIPPED_SWITCH = "CARL_SHIPPED"
"""``as_is`` uses a shipped model whose bytes are not the recorded ones, with a warning; the default refuses it."""
MANIFESTS_DIR = REPO_ROOT / "figures" / "manifests"
PUBLISHED_RECORD = "published.json"
"""In a profile's artifacts: the digest of every file its runs published to ``carl_lib/pretrained``."""


def recorded_shipped_digests(relative: str) -> set[str]:
    """The digests a shipped file may have: the committed manifests' and those this machine's runs recorded when
    they published it (:func:`carl_lib.rl.policies.record_published`)."""
    found = set()
    for manifest in sorted(MANIFESTS_DIR.glob("*.json")):
        found |= _manifest_digests(manifest, manifest.stat().st_mtime_ns).get(relative, set())
    root = artifacts_root()
    for record in sorted(root.glob(f"*/{PUBLISHED_RECORD}")) if root.is_dir() else []:
        digest = read_json(record).get(relative)
        if isinstance(digest, str):
            found.add(digest)
    return found


@functools.lru_cache(maxsize=16)
def _manifest_digests(manifest: Path, mtime_ns: int) -> dict[str, set[str]]:
    """A manifest's digest of each shipped file (read once per version of the file: every policy load asks)."""
    products = read_json(manifest).get("products", {})
    return {
        k: {v["sha256"]}
        for k, v in products.items()
        if k.startswith("carl_lib/pretrained/") and isinstance(v, dict) and isinstance(v.get("sha256"), str)
    }


def check_shipped(path: Path) -> None:
    """Refuse a shipped model (under ``carl_lib/pretrained``) whose bytes are none that a manifest or a local
    notebook-06 run recorded for it (replaced by hand, or corrupted); ``CARL_SHIPPED=as_is`` uses it with a
    warning. Files no record names (a profile's new ones, a test's) are not judged here."""
    import warnings

    path = Path(path).resolve()
    if not path.is_relative_to(PRETRAINED_DIR.resolve()):
        return
    relative = path.relative_to(REPO_ROOT.resolve()).as_posix()
    switch = os.environ.get(SHIPPED_SWITCH, "checked")
    if switch not in ("checked", "as_is"):
        raise ValueError(f"{SHIPPED_SWITCH}={switch!r}: use 'checked' (the default) or 'as_is'")
    recorded = recorded_shipped_digests(relative)
    if not recorded or file_digest(path) in recorded:
        return
    message = (
        f"{relative} is not the file the manifests or this machine's notebook-06 runs recorded (replaced or "
        "corrupted): restore it (git checkout -- " + relative + "), or rerun notebook 06"
    )
    if switch == "checked":
        raise ProductFileError(message + f"; {SHIPPED_SWITCH}=as_is uses it anyway")
    warnings.warn(
        message + ": used as it is (" + SHIPPED_SWITCH + "=as_is); results made with it are not the committed ones",
        stacklevel=3,
    )


def read_npz(path: Path, made_by: str = "the notebook that makes it") -> dict:
    """Every array of an ``.npz`` file (no pickles), each number finite; else one line that names the file and
    what is wrong, and what to run to make it again."""
    import zipfile

    import numpy as np

    from carl_lib.limits import LimitError
    from carl_lib.limits import read_npz as read_bounded

    path = require(Path(path), made_by)
    check_shipped(path)
    try:
        arrays = read_bounded(path)  # each entry's size and array header checked before its array is allocated
    except LimitError as err:
        raise ProductFileError(f"{err}; make it again with {made_by}") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise ProductFileError(
            f"{path}: not a readable .npz ({str(err)[:120]}); make it again with {made_by}"
        ) from None
    for name, array in arrays.items():
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise ProductFileError(f"{path}: array {name} holds NaN or infinite values; make it again with {made_by}")
    return arrays


def save_npz_stable(path: Path, arrays: dict) -> Path:
    """An ``.npz`` (atomic) whose bytes depend on the arrays only: ``np.savez`` stamps the current time into each
    entry. Members follow the mapping's order; object arrays are refused."""
    import io

    import numpy as np

    members = {}
    for name, array in arrays.items():
        member = io.BytesIO()
        # np.asarray(order="C"), not ascontiguousarray, which would turn a 0-d record into shape (1,)
        np.lib.format.write_array(member, np.asarray(array, order="C"), allow_pickle=False)
        members[f"{name}.npy"] = member.getvalue()
    return write_bytes_atomic(Path(path), zip_bytes_stable(members))
