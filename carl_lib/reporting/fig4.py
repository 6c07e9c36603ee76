"""Fig. 4: speed over time of the RL RVs at 5 % under long perturbations, and the stabilisation numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.config import Config
from carl_lib.evaluation.methods import driven_methods


def fig4_methods() -> list[str]:
    """Fig. 4's RVs: every registered RL method (this replication's policies and the authors' own), in
    registration order."""
    return driven_methods("rl")


def fig4_config(cfg: Config) -> Config:
    """The profile with Fig. 4's run: long warm-up, perturbations and metric window over the long window."""
    f = cfg.fig4
    return cfg.replace(
        ring={"warmup_steps": f.warmup_steps},
        perturbation={"start_step": f.perturbation_start_step, "end_step": f.perturbation_end_step},
        rollout={
            "total_steps": f.total_steps,
            "window_start_step": f.perturbation_start_step,
            "window_end_step": f.perturbation_end_step,
            "n_seeds": f.n_seeds,
            "trajectory": "none",
        },
    )


def stabilisation_step(
    steps: np.ndarray, spread: np.ndarray, after_step: int, threshold: float, hold_steps: int
) -> int | None:
    """First step after ``after_step`` from which the speed spread across vehicles stays below ``threshold`` for
    ``hold_steps``; None if it never does."""
    steps, spread = np.asarray(steps), np.asarray(spread)
    below = (spread < threshold) & (steps >= after_step)
    every = steps[1] - steps[0] if len(steps) > 1 else 1
    hold = max(1, int(np.ceil(hold_steps / every)))
    for i in np.flatnonzero(below):
        if i + hold <= len(below) and below[i : i + hold].all():
            return int(steps[i])
    return None


def summarise_run(result: dict, cfg: Config) -> dict:
    """Stabilisation time (absolute s), mean speed from then to the perturbations, mean and temporal std of the
    mean speed during them, for one rollout's ``metrics.json``."""
    f, dt = cfg.fig4, cfg.ring.step_s
    s = result["speed_series"]
    steps, mean, spread = np.array(s["step"]), np.array(s["mean_mps"]), np.array(s["std_mps"])
    stable = stabilisation_step(steps, spread, f.warmup_steps, f.stable_std_mps, f.stable_hold_steps)
    perturbed = (steps >= f.perturbation_start_step) & (steps < f.perturbation_end_step)
    settling = (steps >= (stable if stable is not None else f.warmup_steps)) & (steps < f.perturbation_start_step)
    return {
        "stabilised_s": stable * dt if stable is not None else float("nan"),
        "speed_stabilising_mps": float(mean[settling].mean()) if settling.any() else float("nan"),
        "speed_perturbed_mps": float(mean[perturbed].mean()),
        "std_perturbed_mps": float(mean[perturbed].std()),
    }


def aggregate(results: list[dict], cfg: Config, methods=None) -> tuple[dict[str, dict], pd.DataFrame]:
    """Fig. 4 from the long rollouts' ``metrics.json``: per method the time axis (s) and the mean and std across
    rollouts of the ring's mean speed, and a table of the per-run stabilisation numbers averaged over runs;
    ``methods``: :func:`fig4_methods` unless given."""
    curves, rows = {}, []
    for method in fig4_methods() if methods is None else methods:
        runs = [r for r in results if r["method"] == method]
        t = np.array(runs[0]["speed_series"]["step"]) * cfg.ring.step_s
        speeds = np.array([r["speed_series"]["mean_mps"] for r in runs])
        curves[method] = {"t_s": t, "mean_mps": speeds.mean(axis=0), "std_mps": speeds.std(axis=0)}
        per_run = pd.DataFrame([summarise_run(r, cfg) for r in runs])
        rows.append({"method": method, **per_run.mean().to_dict()})
    return curves, pd.DataFrame(rows).set_index("method")


STABLE_MARK_PT = 7.0
"""Stabilisation markers' size; one row of them per RV type, below the top edge."""


def draw(curves: dict[str, dict], table: pd.DataFrame, paper: dict, cfg: Config):
    """Fig. 4 as two panels (this suite's policies, the authors'), from :func:`aggregate` of the run of
    :func:`fig4_config` (``cfg``) and the paper's numbers by method (``paper``): each RV type's mean ring speed in
    its registered colour and line style (± 1 std across rollouts shaded); at the top edge, when it stabilised (the
    paper hollow, here filled); beside each panel, the mean speed under perturbations, the paper's and here, one
    column per RV type, so that two close values (the paper's Wu 3.35 and safety RV 3.31) stay apart."""
    from carl_lib.evaluation.methods import authors_of
    from carl_lib.reporting import figures

    dt = cfg.ring.step_s
    events = tuple(s * dt for s in (cfg.ring.warmup_steps, cfg.perturbation.start_step, cfg.perturbation.end_step))
    panels = {"this suite's policies": [m for m in curves if authors_of(m) is None]}
    panels["the authors' policies"] = [m for m in curves if authors_of(m) is not None]
    panels = {name: methods for name, methods in panels.items() if methods}
    fig, axes = figures.figure(
        "double",
        2.0 * len(panels) + 0.9,
        nrows=len(panels),
        ncols=2,
        sharey=True,
        squeeze=False,
        gridspec_kw={"width_ratios": [9, 1]},
    )
    for (name, methods), (ax, strip) in zip(panels.items(), axes):
        for i, method in enumerate(methods):
            _draw_method(ax, strip, i, method, curves[method], table, paper)
        _frame_panel(ax, strip, name, methods, curves, events)
    _label_events(axes[0, 0], events)
    axes[-1, 0].set_xlabel("time (s)")
    handles, names = axes[0, 0].get_legend_handles_labels()
    from matplotlib.lines import Line2D

    grey = {"ls": "none", "mec": "0.3"}
    handles += [Line2D([], [], marker="o", mfc="none", **grey), Line2D([], [], marker="o", mfc="0.3", **grey)]
    names += ["the paper (▽ stabilised, ○ speed)", "here (▼, ●)"]
    fig.legend(handles, names, loc="outside lower center", ncols=5, frameon=False)
    return fig


def _draw_method(ax, strip, i: int, method: str, c: dict, table: pd.DataFrame, paper: dict) -> None:
    """One RV type (the ``i``-th of its panel): its curve and band, its stabilisation marks in row ``i`` below the
    top edge, its speeds under perturbations in column ``i`` of the strip."""
    from carl_lib.evaluation.methods import authors_of, get_method, row_label

    spec, kind = get_method(method), authors_of(method) or method
    style = {"color": spec.colour, "ls": spec.line_style}
    ax.plot(c["t_s"], c["mean_mps"], lw=0.9, label=row_label(kind), **style)
    ax.fill_between(
        c["t_s"],
        c["mean_mps"] - c["std_mps"],
        c["mean_mps"] + c["std_mps"],
        color=spec.colour,
        alpha=0.12,
        lw=0,
    )
    stable_y = 1.0 - 0.07 * (i + 0.5)
    marks = (
        (paper.get(kind, {}).get("stabilised_s"), "none"),
        (table.loc[method, "stabilised_s"], spec.colour),
    )
    for t, face in marks:
        if t is not None and np.isfinite(t):
            ax.plot(
                t,
                stable_y,
                marker="v",
                ms=STABLE_MARK_PT * 0.6,
                mfc=face,
                mec=spec.colour,
                ls="none",
                transform=ax.get_xaxis_transform(),
                clip_on=False,
            )
    for dx, value, face in (
        (-0.18, paper.get(kind, {}).get("speed_perturbed_mps"), "none"),
        (0.18, table.loc[method, "speed_perturbed_mps"], spec.colour),
    ):
        if value is not None and np.isfinite(value):
            strip.plot(i + dx, value, marker="o", ms=4, mfc=face, mec=spec.colour, ls="none")


def _frame_panel(ax, strip, name: str, methods: list[str], curves: dict, events: tuple) -> None:
    """A panel's event lines, its height (room for the stabilisation rows above the data), labels and strip."""
    for t in events:
        ax.axvline(t, c="grey", lw=0.6, ls="--")
    top = max(float(np.max(curves[m]["mean_mps"] + curves[m]["std_mps"])) for m in methods)
    ax.set_ylim(0, top / (1.0 - 0.07 * (len(methods) + 0.5)))  # the stabilisation rows above the data
    ax.set_ylabel(f"{name}\nmean speed (m/s)")
    strip.set_xlim(-0.6, len(methods) - 0.4)
    strip.set_xticks([])
    strip.tick_params(labelleft=False)
    strip.set_title("under\nperturbations", fontsize=7)


def _label_events(ax, events: tuple) -> None:
    """Above the top panel: where the RVs switch on, and the perturbations between their lines."""
    t_on, t_start, t_end = events
    for t, label, align in ((t_on, "RVs on", "left"), ((t_start + t_end) / 2, "perturbations", "center")):
        ax.annotate(
            label,
            (t, 1),
            xycoords=("data", "axes fraction"),
            xytext=(2, 2),
            textcoords="offset points",
            ha=align,
            va="bottom",
            fontsize=7,
            color="grey",
        )
