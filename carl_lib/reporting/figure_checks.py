"""Checks of what a figure shows against what it claims, each a list of findings (empty: nothing wrong).

:func:`carl_lib.reporting.figures.save` refuses a figure with overlapping text or two categories of one legend in one
colour; the drawing functions check their own claims (points inside the band said to contain them, every value
inside the drawn range, every flagged cell marked) with the rest.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

OVERLAP_PX = 1.0
"""Two texts overlap when their boxes share more than this many pixels each way (at the figure's own dpi)."""
NEUTRAL = 0.02
"""A colour whose red, green and blue lie this close is a grey: a figure's neutral (references, keys), exempt from
the one-colour-per-category rule."""
VISIBLE_PX = 2.0
"""The narrowest feature of a band that still shows at print size (the saved files' dpi)."""


def _texts(fig) -> list:
    """Every text the figure draws: the figure's own, and of each visible axes its titles, axis labels, the tick
    labels in view, its texts and annotations and its legend's."""
    texts = [*fig.texts, *(t for legend in fig.legends for t in legend.get_texts())]
    texts += [getattr(fig, name) for name in ("_suptitle", "_supxlabel", "_supylabel") if getattr(fig, name, None)]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        texts += [ax.title, ax._left_title, ax._right_title, *ax.texts]
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_visible():
                texts.append(axis.label)
                for tick in axis._update_ticks():  # the ticks drawn: those in view
                    texts += [label for label in (tick.label1, tick.label2) if label.get_visible()]
        if ax.get_legend():
            texts += ax.get_legend().get_texts()
    unique = {id(t): t for t in texts}  # a suptitle is one of the figure's texts too
    return [t for t in unique.values() if t.get_visible() and t.get_text().strip()]


def overlapping_text(fig, renderer=None) -> list[str]:
    """Every pair of visible texts (titles, labels, tick labels, annotations, legend entries) whose boxes overlap,
    as ``renderer`` just drew them (None: after a draw of its own; :func:`carl_lib.reporting.figures.save` checks
    in its own draw, since another draw would move a constrained layout and with it the saved bytes)."""
    if renderer is None:
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
    texts = _texts(fig)
    boxes = [t.get_window_extent(renderer) for t in texts]
    found = []
    for (a, box_a), (b, box_b) in combinations(zip(texts, boxes), 2):
        wide = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
        tall = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
        if wide > OVERLAP_PX and tall > OVERLAP_PX:
            found.append(f"{a.get_text()!r} overlaps {b.get_text()!r}")
    return found


def clipped_text(fig, renderer=None) -> list[str]:
    """Visible texts that run beyond the figure's edges (cut off in the file), as :func:`overlapping_text` draws."""
    if renderer is None:
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    found = []
    for text in _texts(fig):
        box = text.get_window_extent(renderer)
        if box.x0 < -OVERLAP_PX or box.y0 < -OVERLAP_PX or box.x1 > width + OVERLAP_PX or box.y1 > height + OVERLAP_PX:
            found.append(f"{text.get_text()!r} runs beyond the figure's edge")
    return found


def handle_colour(handle) -> tuple[float, float, float] | None:
    """The colour a legend entry shows: a line's (or its markers' edge when it draws none), a patch's or a scatter's
    face (edge when hollow); None for what has none."""
    from matplotlib.collections import Collection
    from matplotlib.colors import to_rgb
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if isinstance(handle, Line2D):
        colour = (
            handle.get_color() if handle.get_linestyle() not in ("None", "none", "") else handle.get_markeredgecolor()
        )
    elif isinstance(handle, Patch):
        colour = handle.get_facecolor()
    elif isinstance(handle, Collection):
        faces = handle.get_facecolor()
        colour = (
            faces[0]
            if len(faces) and faces[0][3] > 0
            else (handle.get_edgecolor()[0] if len(handle.get_edgecolor()) else None)
        )
    else:
        return None
    return None if colour is None or (isinstance(colour, str) and colour == "none") else to_rgb(colour)


def _neutral(rgb) -> bool:
    return max(rgb) - min(rgb) < NEUTRAL


def shared_colours(fig) -> list[str]:
    """Categories of one legend drawn in one colour (greys exempt: :data:`NEUTRAL`)."""
    found = []
    for legend in filter(None, [*fig.legends, *(ax.get_legend() for ax in fig.axes)]):
        seen: dict[tuple, str] = {}
        for handle, text in zip(legend.legend_handles, legend.get_texts()):
            rgb = handle_colour(handle)
            if rgb is None or _neutral(rgb):
                continue
            key, label = tuple(round(c, 3) for c in rgb), text.get_text()
            if key in seen and seen[key] != label:
                found.append(f"{seen[key]!r} and {label!r} share one colour")
            seen.setdefault(key, label)
    return found


def outside_band(x, low, high, points_x, points_y, px_per_x: float) -> list[str]:
    """Points (``points_x``, ``points_y``) that a band drawn from ``low`` to ``high`` over ``x`` (as steps: each
    value holds from its x to the next) does not visibly contain: outside it, or inside only where the band is
    narrower than :data:`VISIBLE_PX` at ``px_per_x`` pixels per unit of x (a one-step peak no printer draws)."""
    x, low, high = (np.asarray(a, dtype=float) for a in (x, low, high))
    found = []
    width = np.diff(x, append=x[-1] + (x[-1] - x[-2] if len(x) > 1 else 1.0)) * px_per_x
    bins = np.clip(np.searchsorted(x, points_x, side="right") - 1, 0, len(x) - 1)
    for px, py, i in zip(points_x, points_y, bins):
        if not (low[i] <= py <= high[i]):
            found.append(f"({px:g}, {py:g}) outside the band [{low[i]:g}, {high[i]:g}]")
            continue
        lo, hi = i, i  # the run of steps around the point where the band still holds it
        while lo > 0 and low[lo - 1] <= py <= high[lo - 1]:
            lo -= 1
        while hi < len(x) - 1 and low[hi + 1] <= py <= high[hi + 1]:
            hi += 1
        if width[lo : hi + 1].sum() < VISIBLE_PX:
            found.append(f"({px:g}, {py:g}) inside the band only {width[lo : hi + 1].sum():.2f} px wide")
    return found


def outside_view(ax, x=(), y=()) -> list[str]:
    """Values of ``x`` or ``y`` beyond the axes' drawn range."""
    found = []
    for name, values, (a, b) in (("x", x, ax.get_xlim()), ("y", y, ax.get_ylim())):
        lo, hi = min(a, b), max(a, b)
        found += [
            f"{name} = {v:g} beyond [{lo:g}, {hi:g}]" for v in np.asarray(values, dtype=float) if not lo <= v <= hi
        ]
    return found


def print_px_per_x(ax, dpi: float) -> float:
    """Pixels per unit of x on ``ax`` at ``dpi`` (the saved file's)."""
    fig = ax.figure
    fig.draw_without_rendering()
    a, b = ax.get_xlim()
    return abs(ax.get_position().width * fig.get_figwidth() * dpi / (b - a))
