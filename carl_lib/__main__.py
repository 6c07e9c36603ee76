"""Command line: ``python -m carl_lib {run,rollout,synth-i24,filter,import-authors,parity,train,compare,attribute,
verify,book,bench} ...``."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path


def _positive_int(text: str) -> int:
    """An argument that counts something (steps): a whole number of at least 1; 0 or less is refused, never
    replaced by a default."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _minutes(text: str) -> float:
    """The length of a synthetic day (:func:`carl_lib.i24.synthetic.check_minutes`)."""
    from carl_lib.i24.synthetic import check_minutes

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a number") from None
    try:
        return check_minutes(value)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _run(args: argparse.Namespace) -> int:
    from carl_lib.notebooks import run_notebooks

    run_notebooks(args.profile, args.only or None, progress=not args.quiet)
    return 0


def _evaluation_profile(profile: str, methods: list[str] | None = None):
    """(name, config, note) of a profile as its rollouts run (:func:`carl_lib.stages.results.evaluation_config`),
    with notebook 06's policies (or the shipped ones) when RL methods run (any, or one of ``methods``)."""
    import carl_lib.rl  # noqa: F401  (registers the RL methods)
    from carl_lib.config import load_profile, profile_name
    from carl_lib.evaluation.methods import get_method
    from carl_lib.stages.results import evaluation_config

    name = profile_name(profile)
    rl = methods is None or any(get_method(m).family == "rl" for m in methods)
    cfg, note = evaluation_config(load_profile(profile), name, rl=rl)
    return name, cfg, note


def _with_engine(cfg, args: argparse.Namespace):
    """``cfg`` with the engine of ``--engine`` / ``--address`` (an address means Ray)."""
    if args.address and args.engine == "local":
        raise SystemExit("error: --address joins a Ray cluster; it needs --engine ray (or none)")
    if args.engine or args.address:
        cfg = dataclasses.replace(cfg, engine=args.engine or "ray")
    return cfg


def _rollout(args: argparse.Namespace) -> int:
    from carl_lib.evaluation.grid import grid_tasks, load_metrics, parse_seeds, run_grid

    _, cfg, note = _evaluation_profile(args.profile, args.method)
    if args.backend:
        cfg = dataclasses.replace(cfg, rollout=dataclasses.replace(cfg.rollout, backend=args.backend))
    cfg = _with_engine(cfg, args)
    if note["perturbations"]["bc_model"] is None:
        print(
            "note: no behavioural-cloning model for this profile (notebook 03): perturbed HVs at close headway "
            "use the sampled intensity"
        )
    seeds = parse_seeds(args.seeds) if args.seeds else list(range(cfg.rollout.n_seeds))
    penetrations = [args.penetration] if args.penetration is not None else list(cfg.rollout.penetrations)
    tasks = grid_tasks(args.method or cfg.rollout.methods, penetrations, seeds)
    if args.method == ["idm"] and args.penetration not in (None, 0.0):
        raise SystemExit("error: idm is the 100 % HV baseline and runs at penetration 0 only")
    timing = run_grid(cfg, tasks, Path(args.out), workers=args.workers, address=args.address)
    for t, r in zip(tasks, load_metrics(tasks, Path(args.out))):
        print(
            f"{t.method:>5} {t.penetration:4.0%} seed {t.seed}: TTC {r['ttc_s']} s, DRAC {r['drac_mps2']} m/s2, "
            f"FE {r['fuel_economy_mpg']:.2f} mpg, throughput {r['throughput_vph']:.0f} veh/h"
        )
    print(
        f"{timing['rollouts_run']} run, {timing['rollouts_skipped']} already done, {timing['wall_s']:.1f} s wall "
        f"({cfg.rollout.backend})"
    )
    return 0


def _synth_i24(args: argparse.Namespace) -> int:
    from carl_lib.i24.synthetic import SyntheticDay, write_day

    info = write_day(Path(args.out), SyntheticDay(minutes=args.minutes), args.seed)
    print(
        f"SYNTHETIC stand-in day (not real I-24 MOTION data): {info['documents']} documents, "
        f"{info['points']} points -> {args.out}"
    )
    return 0


def _filter(args: argparse.Namespace) -> int:
    from carl_lib.config import load_profile
    from carl_lib.i24.pipeline import run_filter

    cfg = load_profile(args.profile).i24
    counts = run_filter(Path(args.file), Path(args.out), cfg, args.mode)
    for stage, n in counts.items():
        print(f"{stage:>22}: {n}")
    return 0


def _import_authors(args: argparse.Namespace) -> int:
    from carl_lib.authors.convert import convert_all
    from carl_lib.authors.drivers import AUTHORS_DIR

    out = Path(args.out) if args.out else AUTHORS_DIR
    provenance = convert_all(Path(args.source), out)
    for name, record in sorted(provenance["files"].items()):
        print(f"{name:>34}: {record.get('network', '')} {record.get('timesteps_total', '')}".rstrip())
    print(f"the authors' models (commit {provenance['source_commit'][:7]}, MIT licence) -> {out}")
    return 0


def _parity(args: argparse.Namespace) -> int:
    from carl_lib.stages.training import run_parity

    name, cfg, note = _evaluation_profile(args.profile)
    records, table = run_parity(cfg, name, note["policies"]["classifier"], workers=args.workers or cfg.rl.workers)
    for name, r in records.items():
        print(f"{name}: {r['timesteps']} steps ({'loaded' if r['loaded'] else 'trained'})")
    for r in table.itertuples():
        print(
            f"{r.method:>16} {r.metric:>17}: ours {r.ours:.3f}, the authors' {r.authors:.3f}, ratio {r.ratio:.2f} "
            f"({'meets' if r.meets_goal else 'MISSES'} the goal)"
        )
    return 0


def _train(args: argparse.Namespace) -> int:
    from carl_lib import products
    from carl_lib.rl.training import budgets, paper_policies, train_all

    name, cfg, note = _evaluation_profile(args.profile)
    # the classifier the leaders observe: notebook 05's of this profile when it ran, else the shipped one
    classifier = args.classifier or products.complete(name, "classifier") or note["policies"]["classifier"]
    cfg = _with_engine(cfg, args)
    if args.address:  # training's pool joins the cluster that RAY_ADDRESS names
        import os

        os.environ["RAY_ADDRESS"] = args.address
    if args.training_seeds is not None:
        cfg = cfg.replace(rl={"training_seeds": args.training_seeds})
    specs = paper_policies()
    if args.policy:
        known = {s.name: s for s in specs}
        unknown = sorted(set(args.policy) - set(known))
        if unknown:
            raise SystemExit(f"error: unknown policy {unknown}; the paper's policies: {sorted(known)}")
        wanted = set(args.policy) | {known[n].leader for n in args.policy if known[n].leader}
        specs = [s for s in specs if s.name in wanted]  # a follower's leader trains (or loads) first
    records = train_all(
        cfg,
        specs,
        Path(args.out),
        {k: args.timesteps for k in budgets(cfg)} if args.timesteps is not None else budgets(cfg),
        seed=cfg.seed,
        classifier_path=str(classifier),
        workers=args.workers or cfg.rl.workers,
    )
    for name, r in records.items():
        picked = r.get("selection")
        scores = f"; validation returns {picked['validation_returns']}" if picked else ""
        print(f"{name}: {r['timesteps']} steps -> {Path(args.out) / name}.zip{scores}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from carl_lib.verify import manifest_path, verify_report, write_manifest

    root = Path(args.root) if args.root else None
    if args.update:
        print(f"manifest of {args.profile} written: {write_manifest(args.profile, root)}")
        return 0
    report = verify_report(args.profile, root)
    findings = report.findings
    if args.only:
        findings = [f for f in findings if f.product.startswith(tuple(args.only))]
    print(f"compared by {report.comparison}: {report.why}")
    for f in findings:
        print(f)
    failed = [f for f in findings if f.status not in ("identical", "close")]
    close = sum(f.status == "close" for f in findings)
    print(
        f"{len(findings) - len(failed)} of {len(findings)} products "
        + (f"identical or within tolerance ({close} by number)" if report.comparison == "numbers" else "identical")
        + f" to {manifest_path(args.profile)}"
        + (f"; {len(failed)} not: make verify UPDATE=1 to accept them" if failed else "")
    )
    return 1 if failed else 0


def _compare(args: argparse.Namespace) -> int:
    from carl_lib.stages.results import publish_comparison

    for path in publish_comparison(Path(args.out) if args.out else None, say=print):
        print(f"written: {path}")
    return 0


def _attribute(args: argparse.Namespace) -> int:
    from carl_lib import products
    from carl_lib.config import load_profile, profile_name
    from carl_lib.evaluation.grid import parse_seeds
    from carl_lib.reporting.attribution import caption, export, ranking, switch_key
    from carl_lib.stages.attribution import SWITCHES, attribute

    name, base, _ = _evaluation_profile(args.profile, args.method)
    other = load_profile(args.towards)
    methods = args.method or list(base.rollout.methods)
    penetrations = args.penetration or list(base.rollout.penetrations)
    seeds = parse_seeds(args.seeds) if args.seeds else list(range(base.rollout.n_seeds))
    towards = profile_name(args.towards)
    folder = products.folder(name, products.RESULTS)
    records = attribute(
        base,
        other,
        methods,
        penetrations,
        seeds,
        folder / "rollouts_attribution" / towards,
        workers=args.workers,
        base_out=products.path(name, "rollouts"),
    )
    print(ranking(records).round(3).to_string())
    # beside notebook 07's products, never over them: the CLI's choice of rows and seeds is its own
    title = caption(name, towards, penetrations, len(seeds))
    key = switch_key(base, other, SWITCHES)
    for path in export(records, [folder], f"attribution_to_{towards}_cli", title, key):
        print(f"written: {path}")
    return 0


def _book(args: argparse.Namespace) -> int:
    from carl_lib.book import build_book

    index = build_book(args.profile, Path(args.out) if args.out else None, strict=not args.lenient)
    print(f"the book of profile {args.profile}: {index}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from carl_lib.bench import main as bench_main

    return bench_main(args.steps, args.profile, args.sumo_seeds, tuple(args.i24_minutes))


def _notebook_commands(sub) -> None:
    """``run``: the notebooks through papermill."""
    run = sub.add_parser("run", help="execute the notebooks in order through papermill")
    run.add_argument("--profile", default="paper", help="params/<profile>.yaml (default: paper)")
    run.add_argument("--only", nargs="+", help="notebook numbers or names, e.g. 07")
    run.add_argument("--quiet", action="store_true", help="no progress bars")
    run.set_defaults(func=_run)


def _rollout_commands(sub) -> None:
    """``rollout``: evaluation rollouts from the command line."""
    ro = sub.add_parser("rollout", help="evaluation rollouts: trajectory.parquet and metrics.json per seed")
    ro.add_argument("--method", nargs="+", help="registered method(s); default: the profile's methods")
    ro.add_argument("--penetration", type=float, help="RV share in [0, 1]; default: the profile's penetrations")
    ro.add_argument("--seeds", help="e.g. 0-9 or 0,3,5-6; default: 0..n_seeds-1")
    ro.add_argument("--profile", default="paper", help="a profile name (params/<name>.yaml) or a YAML file's path")
    ro.add_argument("--out", required=True, help="output folder (rollouts already there are kept, not redone)")
    ro.add_argument("--workers", type=int, help="parallel processes; default: the profile's")
    ro.add_argument(
        "--backend",
        choices=["libsumo", "twin"],
        help="simulator: SUMO (the reference) or the NumPy twin; default: the profile's rollout.backend",
    )
    ro.add_argument("--engine", choices=["local", "ray"], help="worker processes or Ray tasks; default: the profile's")
    ro.add_argument("--address", help="Ray cluster to join (default: RAY_ADDRESS, else a local Ray for this command)")
    ro.set_defaults(func=_rollout)


def _data_commands(sub) -> None:
    """``synth-i24``, ``filter``, ``import-authors``: the data and the authors' models."""
    sy = sub.add_parser("synth-i24", help="write a SYNTHETIC stand-in I-24 MOTION day file")
    sy.add_argument("--out", required=True)
    sy.add_argument("--seed", type=int, default=0)
    sy.add_argument("--minutes", type=_minutes, default=10.0, help="length of the day, 0 < minutes <= 1440")
    sy.set_defaults(func=_synth_i24)

    fi = sub.add_parser("filter", help="car-following filter of a day file into a samples parquet")
    fi.add_argument("file")
    fi.add_argument("--out", required=True)
    fi.add_argument("--mode", choices=["corrected", "carl_compat"], default="corrected")
    fi.add_argument("--profile", default="paper")
    fi.set_defaults(func=_filter)

    ia = sub.add_parser("import-authors", help="convert the original authors' trained models to the suite's files")
    ia.add_argument("source", help="a copy of shared/data/carl_original (checkpoints, torch files, LICENSE)")
    ia.add_argument("--out", help="output folder; default: carl_lib/pretrained/authors")
    ia.set_defaults(func=_import_authors)


def _training_commands(sub) -> None:
    """``parity``, ``train``: the policies."""
    pa = sub.add_parser("parity", help="train our Wu and efficiency leader as the originals did; compare with theirs")
    pa.add_argument("--profile", default="original")
    pa.add_argument("--workers", type=int, help="parallel processes; default: the profile's rl.workers")
    pa.set_defaults(func=_parity)

    tr = sub.add_parser("train", help="train the paper's policies (several seeds each: a sweep kept by validation)")
    tr.add_argument("--profile", default="paper")
    tr.add_argument("--policy", nargs="+", help="policy names (e.g. wu_p05 efficiency_leader); default: all twelve")
    tr.add_argument("--training-seeds", type=int, help="seeds per policy; default: the profile's rl.training_seeds")
    tr.add_argument("--classifier", help="congestion classifier (.npz); default: notebook 05's, else the shipped one")
    tr.add_argument(
        "--timesteps", type=_positive_int, help="training steps per policy (at least 1); default: the profile's budgets"
    )
    tr.add_argument("--out", required=True, help="output folder (policies trained there before are loaded)")
    tr.add_argument("--workers", type=int, help="parallel processes; default: the profile's rl.workers")
    tr.add_argument("--engine", choices=["local", "ray"], help="worker processes or Ray tasks")
    tr.add_argument("--address", help="Ray cluster to join (default: RAY_ADDRESS, else a local Ray)")
    tr.set_defaults(func=_train)


def _result_commands(sub) -> None:
    """``verify``, ``compare``, ``attribute``, ``book``: the results and their checks."""
    ve = sub.add_parser("verify", help="check a run's products against the committed manifest")
    ve.add_argument("--profile", default="smoke")
    ve.add_argument("--only", nargs="+", help="products whose names start so (e.g. 07_results)")
    ve.add_argument("--update", action="store_true", help="write the manifest from this run instead")
    ve.add_argument("--root", help="artifacts root of the run (default: $CARL_ARTIFACTS or artifacts/)")
    ve.set_defaults(func=_verify)

    co = sub.add_parser(
        "compare", help="Table II: the paper, the profiles, FLOW and the authors' policies side by side"
    )
    co.add_argument("--out", help="output folder; default: figures/")
    co.set_defaults(func=_compare)

    at = sub.add_parser("attribute", help="switch each paper-vs-code key to another profile's value, one at a time")
    at.add_argument("--profile", default="original", help="the starting profile")
    at.add_argument("--towards", default="paper", help="the profile whose values the switches take")
    at.add_argument("--method", nargs="+", help="default: the profile's methods")
    at.add_argument("--penetration", nargs="+", type=float, help="default: the profile's penetrations")
    at.add_argument("--seeds", help="e.g. 0-4; default: 0..n_seeds-1")
    at.add_argument("--workers", type=int)
    at.set_defaults(func=_attribute)

    bk = sub.add_parser("book", help="the executed notebooks of a profile as a static site (build/book/<profile>/)")
    bk.add_argument("--profile", default="paper")
    bk.add_argument("--out", help="output folder; default: build/book/<profile>")
    bk.add_argument("--lenient", action="store_true", help="Sphinx warnings are not errors")
    bk.set_defaults(func=_book)


def _bench_command(sub) -> None:
    """``bench``: speed benchmarks."""
    be = sub.add_parser("bench", help="speed benchmarks (ratios measured in one run)")
    be.add_argument("--steps", type=int, default=3000)
    be.add_argument("--profile", default="paper")
    be.add_argument(
        "--sumo-seeds",
        type=int,
        default=2,
        help="seeds of the classical grid timed on SUMO; the twin runs the profile's (0: skip the grid)",
    )
    be.add_argument(
        "--i24-minutes",
        type=int,
        nargs="*",
        default=[1, 4, 70],
        help="lengths of the I-24 benchmark days in minutes, about 14.5 MB each (none: skip them)",
    )
    be.set_defaults(func=_bench)


def build_parser() -> argparse.ArgumentParser:
    """The command line: its commands in the order ``--help`` lists them."""
    parser = argparse.ArgumentParser(prog="python -m carl_lib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        _notebook_commands,
        _rollout_commands,
        _data_commands,
        _training_commands,
        _result_commands,
        _bench_command,
    ):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", message="no behavioural-cloning model")
    from carl_lib.parallel import interrupt_on_sigterm

    interrupt_on_sigterm()
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted: queued work cancelled, workers stopped", file=sys.stderr)
        return 130
    except (ValueError, KeyError, OSError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
