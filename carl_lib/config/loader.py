"""Loading a parameter profile: ``params/<profile>.yaml`` into a validated :class:`Config` of the sections of
:mod:`carl_lib.config.sections`.

A profile file holds ``profile: <name>`` and ``config: {section: {key: value}}``. A ``config.base`` key names
another profile whose values fill every key the file leaves out (``smoke`` builds on ``paper``). Unknown
sections or keys are errors that list the valid names, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import yaml

from carl_lib.config.sections import (
    KEYS_ADDED_LATER,
    AttributionConfig,
    AuthorsConfig,
    BCMParams,
    ConfigError,
    CongestionConfig,
    EventsConfig,
    FailsafeConfig,
    Fig4Config,
    FollowerStopperParams,
    HistogramConfig,
    I24Config,
    IDMParams,
    ImitationConfig,
    LACCParams,
    MetricsConfig,
    ParityConfig,
    PerturbationConfig,
    PIWSParams,
    RingConfig,
    RLConfig,
    RolloutConfig,
    RVConfig,
    SweepConfig,
    WuPPOConfig,
)
from carl_lib.limits import (
    MAX_PROFILE_BYTES,
    MAX_QUOTED_CHARS,
    MAX_RECORDING_BYTES,
    MAX_YAML_ALIASES,
    MAX_YAML_DEPTH,
    recording_bytes,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
PARAMS_DIR = REPO_ROOT / "params"


@dataclass(frozen=True)
class Config:
    """A whole profile."""

    seed: int = 0
    """Base seed: with a rollout's index it seeds that rollout's random streams; it also seeds the
    training runs (``seed``, ``seed + 1``, ...), the models' data splits and the notebooks' samples."""
    engine: Literal["local", "ray"] = "local"
    """What runs the grid's rollouts and the policies' training: worker processes on this machine, or Ray tasks
    (a local Ray the command starts and stops, or the cluster at RAY_ADDRESS)."""
    ring: RingConfig = field(default_factory=RingConfig)
    """The ring road and its clock (:class:`RingConfig`)."""
    idm: IDMParams = field(default_factory=IDMParams)
    """The human vehicles' car-following model (:class:`IDMParams`)."""
    rv: RVConfig = field(default_factory=RVConfig)
    """Settings shared by every RV controller (:class:`RVConfig`)."""
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    """The safe-speed cap (:class:`FailsafeConfig`)."""
    follower_stopper: FollowerStopperParams = field(default_factory=FollowerStopperParams)
    """FollowerStopper RVs (:class:`FollowerStopperParams`)."""
    piws: PIWSParams = field(default_factory=PIWSParams)
    """PI-with-saturation RVs (:class:`PIWSParams`)."""
    bcm: BCMParams = field(default_factory=BCMParams)
    """Bilateral-control RVs (:class:`BCMParams`)."""
    lacc: LACCParams = field(default_factory=LACCParams)
    """Linear adaptive cruise control RVs (:class:`LACCParams`)."""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """The human vehicles' acceleration perturbations (:class:`PerturbationConfig`)."""
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    """The evaluation protocol and the rollout grid (:class:`RolloutConfig`)."""
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    """Safety and efficiency metrics (:class:`MetricsConfig`)."""
    attribution: AttributionConfig = field(default_factory=AttributionConfig)
    """Notebook 07's paper-vs-code attribution (:class:`AttributionConfig`)."""
    sweep: SweepConfig = field(default_factory=SweepConfig)
    """Notebook 08's penetration x density sweep (:class:`SweepConfig`)."""
    congestion: CongestionConfig = field(default_factory=CongestionConfig)
    """The congestion-stage classifier (:class:`CongestionConfig`)."""
    i24: I24Config = field(default_factory=I24Config)
    """The I-24 MOTION car-following filter (:class:`I24Config`)."""
    histogram: HistogramConfig = field(default_factory=HistogramConfig)
    """Fig. 1's acceleration histogram (:class:`HistogramConfig`)."""
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    """The behavioural-cloning model (:class:`ImitationConfig`)."""
    events: EventsConfig = field(default_factory=EventsConfig)
    """Acceleration events and the perturbation statistics from them (:class:`EventsConfig`)."""
    rl: RLConfig = field(default_factory=RLConfig)
    """RL robot vehicles: observations, rewards, training (:class:`RLConfig`)."""
    wu_ppo: WuPPOConfig = field(default_factory=WuPPOConfig)
    """Wu et al.'s own PPO values (:class:`WuPPOConfig`)."""
    parity: ParityConfig = field(default_factory=ParityConfig)
    """Training parity with the authors' evaluated checkpoints (:class:`ParityConfig`)."""
    authors: AuthorsConfig = field(default_factory=AuthorsConfig)
    """The original authors' trained models (:class:`AuthorsConfig`)."""
    fig4: Fig4Config = field(default_factory=Fig4Config)
    """Fig. 4's long run (:class:`Fig4Config`)."""
    plugins: dict[str, Any] = field(default_factory=dict)
    """The parameters of plugins that carry a section of their own (a controller registered with
    ``parameters``), by plugin name: each a dataclass of the plugin's, checked at load like any section
    (:func:`register_section`); a plugin the profile does not name runs with its defaults."""

    def __post_init__(self) -> None:
        # a rollout records every vehicle at every step (or over its metric window): refused here what one ring's
        # arrays would not fit in memory, before any worker starts allocating them
        r = self.rollout
        window = None if r.trajectory == "full" else r.window_end_step - r.window_start_step
        need = recording_bytes(self.ring.n_vehicles, r.total_steps, window)
        if need > MAX_RECORDING_BYTES:
            budget = MAX_RECORDING_BYTES / 2**30
            raise ConfigError(
                f"ring.n_vehicles {self.ring.n_vehicles:,} x rollout.total_steps {r.total_steps:,} record "
                f"{need / 2**30:.1f} GiB per ring ({r.trajectory!r} trajectory): at most {budget:.0f} GiB; use fewer "
                "vehicles or steps" + ("" if window is not None else ", or rollout.trajectory 'window'")
            )

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists), the inverse of :func:`from_dict`."""
        return _plain(dataclasses.asdict(self))

    def replace(self, **sections: dict[str, Any]) -> Config:
        """Copy with some keys of some sections changed, validated like a profile."""
        return from_dict(_merge(self.to_dict(), sections))

    def identity(self) -> dict[str, Any]:
        """:meth:`to_dict` without the :data:`KEYS_ADDED_LATER` that hold their defaults: what the digests of
        trained policies and rollouts are taken over, so that a key added with a default that keeps the old
        behaviour leaves the files made before it valid."""
        plain = self.to_dict()
        if not plain["plugins"]:  # a section added later: none is how every file before it was made
            del plain["plugins"]
        for section, keys in KEYS_ADDED_LATER.items():
            default = _plain(dataclasses.asdict(type(getattr(self, section))()))
            for key in keys:
                if plain[section][key] == default[key]:
                    del plain[section][key]
        return plain


PROFILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A profile's name: it names folders (``artifacts/<profile>``, ``runs/<profile>``), so a plain name only."""


def check_profile_name(name: Any) -> str:
    """``name`` if it is a plain profile name (:data:`PROFILE_NAME`), else a ConfigError: a name such as
    ``../../t/escape`` would put a run's products and executed notebooks outside the artifacts and runs folders."""
    if not isinstance(name, str) or not PROFILE_NAME.fullmatch(name) or ".." in name:
        raise ConfigError(
            f"profile name {quoted(name)} is not a plain name: use letters, digits, '_', '-' and '.' (at most 64), "
            "since it names the run's folders"
        )
    return name


def quoted(value: Any) -> str:
    """``repr(value)``, cut to :data:`MAX_QUOTED_CHARS` characters."""
    text = repr(value)
    return text if len(text) <= MAX_QUOTED_CHARS else f"{text[:MAX_QUOTED_CHARS]}... ({len(text)} characters)"


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


PLUGIN_SECTIONS: dict[str, type] = {}
"""Each plugin's parameter section (a dataclass with defaults) by plugin name."""


def register_section(name: str, section: type) -> None:
    """Let profiles give plugin ``name`` its parameters under ``plugins.<name>``, as ``section`` (a dataclass whose
    every field has a default); a name taken by another class is refused (the same class again, a re-import,
    replaces it)."""
    if not dataclasses.is_dataclass(section) or not isinstance(section, type):
        raise ConfigError(f"plugin {name!r}: its parameters must be a dataclass, got {quoted(section)}")
    known = PLUGIN_SECTIONS.get(name)
    if known is not None and (known.__module__, known.__qualname__) != (section.__module__, section.__qualname__):
        raise ConfigError(f"plugin {name!r} has a parameter section already ({known.__module__}.{known.__qualname__})")
    section()  # every field needs a default: a profile that leaves the plugin out runs it so
    PLUGIN_SECTIONS[name] = section


def section_modules() -> list[str]:
    """The modules that define the plugins' parameter sections: a spawned process imports them before it loads a
    profile that names one (:func:`carl_lib.parallel.worker_modules`)."""
    return sorted({section.__module__ for section in PLUGIN_SECTIONS.values()})


def _plugin_sections(values: Any, where: str) -> dict[str, Any]:
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a mapping of plugin names to their keys, got {quoted(values)}")
    out = {}
    for name, keys in values.items():
        if name not in PLUGIN_SECTIONS:
            raise ConfigError(
                f"{where}.{name}: no plugin of that name registered a parameter section (import the module that "
                f"registers it before the profile is loaded); with sections: {sorted(PLUGIN_SECTIONS)}"
            )
        out[name] = _build(PLUGIN_SECTIONS[name], keys, f"{where}.{name}")
    return out


def _build(cls: type, values: dict[str, Any], where: str) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a mapping of keys to values, got {quoted(values)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = get_type_hints(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {where}; valid keys: {sorted(fields)}")
    kwargs = {}
    for name, value in values.items():
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if get_origin(hints[name]) is Literal:
            allowed = get_args(hints[name])
            if value not in allowed:
                raise ConfigError(f"{where}.{name} must be one of {list(allowed)}, got {quoted(value)}")
            kwargs[name] = value
        elif dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{where}.{name}")
        elif cls is Config and name == "plugins":
            kwargs[name] = _plugin_sections(value, f"{where}.{name}")
        elif isinstance(default, tuple):
            if isinstance(value, (list, tuple)) and not value and default:
                raise ConfigError(f"{where}.{name} must not be empty (default {list(default)})")
            kwargs[name] = _sequence(value, hints[name], f"{where}.{name}")
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise ConfigError(f"{where}.{name} must be a string, got {quoted(value)}")
            kwargs[name] = value
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{where}.{name} must be true or false, got {quoted(value)}")
            kwargs[name] = value
        elif isinstance(default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}.{name} must be a number, got {quoted(value)}")
            if not math.isfinite(value):
                raise ConfigError(f"{where}.{name} must be a finite number, got {quoted(value)}")
            if isinstance(default, int) and not float(value).is_integer():
                raise ConfigError(f"{where}.{name} must be a whole number, got {quoted(value)}")
            kwargs[name] = type(default)(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def choices(cls: type, name: str) -> tuple:
    """The allowed values of a choice key (its ``Literal`` type): one source for every check of them."""
    return get_args(get_type_hints(cls)[name])


def _check_item(value: Any, kind: Any, where: str) -> Any:
    """One list item against its declared type (a number, a string, or a nested tuple)."""
    if get_origin(kind) is tuple:
        return _sequence(value, kind, where)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {quoted(value)}")
        return value
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {quoted(value)}")
        if kind is int and not float(value).is_integer():
            raise ConfigError(f"{where} must be a whole number, got {quoted(value)}")
        return kind(value) if kind is int else value
    return value


def _sequence(value: Any, hint: Any, where: str) -> tuple:
    """A list checked item by item against ``tuple[T, ...]`` or ``tuple[T1, T2]``."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where} must be a list, got {quoted(value)}")
    args = get_args(hint)
    if not args:  # a bare tuple: items of any shape
        return tuple(value)
    if len(args) == 2 and args[1] is Ellipsis:
        kinds = [args[0]] * len(value)
    else:
        if value and len(value) != len(args):  # an empty list keeps its meaning of "not set"
            raise ConfigError(f"{where} must hold {len(args)} items, got {len(value)}: {quoted(value)}")
        kinds = list(args)
    return tuple(_check_item(v, k, f"{where}[{i}]") for i, (v, k) in enumerate(zip(value, kinds)))


def from_dict(config: dict[str, Any]) -> Config:
    """Validate a ``config`` mapping (as in a profile file) into a :class:`Config`.

    A ``base`` key names a profile in ``params/`` whose values fill the keys left out.
    """
    if not isinstance(config, dict):
        raise ConfigError(f"config must be a mapping of sections, got {quoted(config)}")
    config = dict(config)
    base = config.pop("base", None)
    if base is not None:
        config = _merge(_read_profile(base)["config"], config)
        config.pop("base", None)
    return _build(Config, config, "config")


def profile_path(name: str) -> Path:
    """``params/<name>.yaml``, or ``name`` itself when it is a path to a YAML file."""
    return Path(name) if str(name).endswith((".yaml", ".yml")) else PARAMS_DIR / f"{name}.yaml"


class ProfileLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a mapping that gives a key twice (PyYAML keeps the last silently, so a
    profile's second ``ring:`` would drop its first without a word)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        first: dict[Any, tuple[int, yaml.Node]] = {}
        for i, (key_node, _) in enumerate(node.value):
            if key_node.tag == "tag:yaml.org,2002:merge":  # "<<": merged keys may be overridden, as YAML says
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                at, seen = first.setdefault(key, (i, key_node))
            except TypeError:  # an unhashable key: PyYAML's own error below says so
                continue
            if at != i:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {quoted(key)} (first given on line {seen.start_mark.line + 1}): give each key once",
                    key_node.start_mark,
                )
        return super().construct_mapping(node, deep=deep)


def _check_events(text: str, path: Path) -> None:
    """Count the aliases and follow the nesting of ``text`` from the parser's events, without building anything:
    too many aliases, or collections nested too deep, are refused before the loader would recurse into them."""
    aliases = depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent):
            aliases += 1
        elif isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise ConfigError(
                    f"{path} line {event.start_mark.line + 1}: collections nested more than {MAX_YAML_DEPTH} deep: "
                    "a profile nests a few levels (sections, keys, lists)"
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
    if aliases > MAX_YAML_ALIASES:
        raise ConfigError(f"{path} uses {aliases} YAML aliases: a profile may use at most {MAX_YAML_ALIASES}")


def _load_yaml(path: Path) -> Any:
    size = path.stat().st_size
    if size > MAX_PROFILE_BYTES:
        raise ConfigError(f"{path} is {size:,} bytes: a profile may hold at most {MAX_PROFILE_BYTES:,}")
    try:
        text = path.read_text()
        _check_events(text, path)
        return yaml.load(text, Loader=ProfileLoader)
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{path}{where}: malformed YAML ({problem})") from None


def _read_profile(name: str, chain: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"base must name a profile (a string such as 'paper'), got {quoted(name)}")
    path = profile_path(name)
    if not path.is_file():
        known = sorted(p.stem for p in PARAMS_DIR.glob("*.yaml"))
        raise ConfigError(f"no profile {quoted(name)} (looked for {path}); profiles: {known}")
    if name in chain:
        raise ConfigError(f"profiles build on each other in a cycle: {' -> '.join([*chain, name])}")
    data = _load_yaml(path)
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise ConfigError(f"{path} must hold 'profile: <name>' and a 'config:' mapping of sections")
    extra = sorted(set(data) - {"profile", "config"})
    if extra:
        raise ConfigError(f"unknown top-level key(s) {extra} in {path}; valid: ['config', 'profile']")
    if "profile" in data:
        try:
            check_profile_name(data["profile"])
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from None
    base = data["config"].get("base")
    if base is not None:
        data = dict(data, config=_merge(_read_profile(base, (*chain, name))["config"], data["config"]))
        data["config"].pop("base", None)
    return data


def profile_parameters(name: str) -> dict[str, Any]:
    """The papermill parameters of a profile: exactly what ``papermill -f params/<name>.yaml`` injects."""
    _read_profile(name)  # validates it, or raises the helpful error
    return _load_yaml(profile_path(name))


def load_profile(name: str) -> Config:
    """Load ``params/<name>.yaml`` (or a path to a YAML file) into a validated :class:`Config`."""
    return from_dict(_read_profile(name)["config"])


def profile_name(name: str) -> str:
    """The name a profile's products go under: its ``profile:`` key (``name`` may be a path to a YAML file)."""
    return check_profile_name(str(_read_profile(name).get("profile") or Path(name).stem))


def resolve(profile: str, config: dict[str, Any] | None = None) -> Config:
    """What a notebook's parameters mean: the injected ``config`` if papermill gave one, else the profile file.

    An injected ``config`` must be the named profile's own (``papermill -f params/smoke.yaml -p profile paper``
    would write smoke-scale results under the paper profile's name): else a ConfigError says so.
    """
    if not config:
        return load_profile(profile)
    path = profile_path(profile)
    if path.is_file():
        own = _load_yaml(path)
        if isinstance(own, dict) and own.get("config") != config:
            raise ConfigError(
                f"the notebook's profile parameter is {profile!r} but its config is not {path}'s: pass "
                f"-f params/{profile}.yaml, or give the other config a profile name of its own (-p profile <name>)"
            )
    return from_dict(config)
