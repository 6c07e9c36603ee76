"""A stage: what one notebook reads of the earlier notebooks' products and what it writes. A notebook (or the
command line) starts its stage once, and reads and writes through the run it gets back: an input or a product the
stage does not declare is refused by the run. Its ``meta.json`` records the digest of every input the run read and
what the stage's set-up used (the evaluation set-up reads the optional inputs itself and says so in its note).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from carl_lib import artifacts, products
from carl_lib.config import Config, resolve


def _seed(cfg: Config) -> int:
    return cfg.seed


@dataclass(frozen=True)
class Stage:
    """One notebook's stage."""

    notebook: str
    """Its folder name (:data:`carl_lib.products.FILTER`, ...)."""
    products: tuple[str, ...]
    """What it writes: names of :data:`carl_lib.products.PRODUCTS` in its folder."""
    requires: tuple[str, ...] = ()
    """Products of earlier stages it cannot run without (the last complete run's, unchanged since)."""
    optional: tuple[str, ...] = ()
    """Products of earlier stages it reads when an earlier run made them (else it says what it used instead)."""
    seed: Callable[[Config], int | None] = field(default=_seed, compare=False)
    """The seed its ``meta.json`` records."""

    def __post_init__(self) -> None:
        unknown = [n for n in (*self.products, *self.requires, *self.optional) if n not in products.PRODUCTS]
        if unknown:  # an error when the stage is declared, not when a run reaches the name
            raise KeyError(f"stage {self.notebook}: unknown products {unknown}; products: {sorted(products.PRODUCTS)}")
        foreign = [p for p in self.products if products.PRODUCTS[p][0] != self.notebook]
        if foreign:
            raise ValueError(f"stage {self.notebook} declares products of other notebooks: {foreign}")

    def start(
        self,
        profile: str,
        config: dict | None = None,
        prepare: Callable[[Config, str], tuple[Config, dict]] | None = None,
    ) -> StageRun:
        """Begin a run of the stage for ``profile`` (the notebook's injected ``config``, if any): the profile
        resolved (then ``prepare``d, e.g. pointed at earlier products), the folder made ready (the previous run's
        summary removed, :func:`carl_lib.products.output_dir`) and ``meta.json`` written."""
        cfg = resolve(profile, config)
        required = {name: products.require(profile, name) for name in self.requires}  # before anything is written:
        note: dict = {}  # a missing input names the notebook to run, and the last complete run stays as it was
        if prepare is not None:
            cfg, note = prepare(cfg, profile)
        out_dir = products.output_dir(profile, self.notebook)
        run = StageRun(self, profile, cfg, out_dir, note, dict(required))
        run.write_meta()
        return run


@dataclass
class StageRun:
    """One run of a stage: its profile as resolved, its folder, and the declared inputs and products."""

    stage: Stage
    profile: str
    cfg: Config
    out_dir: Path
    note: dict
    """What ``prepare`` said it used (its own reads of the optional inputs among them)."""
    read: dict[str, Path | None]
    """The inputs read through :meth:`input` so far (the required ones from the start)."""

    def input(self, name: str) -> Path | None:
        """A declared input: a required one as the earlier notebook's last complete run made it (or an error naming
        the notebook to run), an optional one likewise, or None if no run made it; ``meta.json`` records it."""
        if name in self.read:  # read (and its digest checked) once a run
            return self.read[name]
        if name in self.stage.requires:
            found = products.require(self.profile, name)
        elif name in self.stage.optional:
            found = products.complete(self.profile, name)
        else:
            raise KeyError(f"stage {self.stage.notebook} does not declare the input {name!r}: add it to its stage")
        self.read[name] = found
        self.write_meta()
        return found

    def write_meta(self) -> None:
        """``meta.json``: the profile as resolved, the seed, each input read (path and digest) and the set-up's
        note."""
        seed = self.stage.seed(self.cfg)
        artifacts.write_meta(self.out_dir, self.cfg.to_dict(), seed, inputs=_described(self.read), set_up=self.note)

    def product(self, name: str) -> Path:
        """Where a declared product of this run goes."""
        if name not in self.stage.products:
            raise KeyError(f"stage {self.stage.notebook} does not declare the product {name!r}: add it to its stage")
        return products.path(self.profile, name)

    @property
    def synthetic(self) -> bool | None:
        """Whether the car-following samples this run reads are the synthetic stand-in day (None: it read none)."""
        if "samples" not in (*self.stage.requires, *self.stage.optional) or self.input("samples") is None:
            return None
        return bool(products.summary(self.profile, products.FILTER)["synthetic"])

    def figure_dirs(self, publish: bool = True) -> list[Path]:
        """Its folder, then where the profile publishes this notebook's figures (unless ``publish`` is False)."""
        return products.figure_dirs(self.profile, self.stage.notebook, publish)

    def published_dirs(self) -> list[Path]:
        return products.published_dirs(self.profile, self.stage.notebook)


def _described(inputs: dict[str, Path | None]) -> dict:
    """What ``meta.json`` records of the inputs: each one's path and, for a file, its SHA-256 (None: not made)."""
    described = {}
    for name, path in inputs.items():
        digest = artifacts.file_digest(path) if path is not None and path.is_file() else None
        described[name] = None if path is None else {"path": str(path), "sha256": digest}
    return described
