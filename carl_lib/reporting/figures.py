"""One figure style for every notebook: IEEE column widths, embedded TrueType fonts, byte-stable files.

Figures are exactly one column (3.5 in) or two columns (7.16 in) wide, as IEEE's templates place them: the layout
is constrained (labels fit inside the figure) and files are saved at the figure's size (no tight bounding box,
which would trim them to another width). Text is at least 7 pt at that size.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

from carl_lib.reporting.figure_checks import clipped_text, overlapping_text, shared_colours

SINGLE_COLUMN_IN = 3.5
DOUBLE_COLUMN_IN = 7.16

STYLE = {
    "pdf.fonttype": 42,  # TrueType, embedded: editable text in the paper's PDF
    "ps.fonttype": 42,
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "figure.dpi": 150,
    "savefig.dpi": 300,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.hashsalt": "carl",
}


def use_style() -> None:
    """Apply the suite's matplotlib style."""
    matplotlib.rcParams.update(STYLE)


def figure(width: str = "single", height_in: float = 2.4, **kwargs):
    """A new figure one column (3.5 in) or two columns (7.16 in) wide, with a constrained layout."""
    import matplotlib.pyplot as plt

    use_style()
    if width not in ("single", "double"):
        raise ValueError(f"width must be 'single' (3.5 in) or 'double' (7.16 in), got {width!r}")
    w = SINGLE_COLUMN_IN if width == "single" else DOUBLE_COLUMN_IN
    return plt.subplots(figsize=(w, height_in), layout="constrained", **kwargs)


def panels(n: int, ncols: int = 4, row_in: float = 4.6 / 3, width: str = "double"):
    """A figure of ``n`` panels in rows of ``ncols``, one per item however many there are (the unused cells of the
    last row hidden): the figure and its ``n`` axes in reading order."""
    nrows = max(1, -(-n // ncols))
    fig, axes = figure(width, row_in * nrows, nrows=nrows, ncols=ncols, squeeze=False)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


class SavedFiles(list):
    """The files a figure was saved to; shown as one readable line when a notebook cell ends with the save."""

    def __repr__(self) -> str:
        folders = sorted({str(p.parent) for p in self})
        names = sorted({p.name for p in self})
        return f"saved {', '.join(names)} in {'; '.join(folders)}"


MIN_TEXT_PT = 7.0
"""The smallest text a figure may hold at its printed size: IEEE's figure guidelines."""


def small_text(fig) -> list[str]:
    """Every visible, non-empty text of ``fig`` set below :data:`MIN_TEXT_PT`, with its size."""
    from matplotlib.text import Text

    return [
        f"{t.get_text()!r} at {t.get_fontsize():g} pt"
        for t in fig.findobj(Text)
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() < MIN_TEXT_PT
    ]


def save(fig, folder: Path, stem: str) -> list[Path]:
    """``<stem>.pdf`` and ``<stem>.png`` without time stamps, so equal inputs give equal bytes. Refuses a figure
    with text below :data:`MIN_TEXT_PT`, overlapping text, text beyond its edges or two categories of one legend in
    one colour
    (:mod:`~carl_lib.reporting.figure_checks`, on the layout the files have), before any file is written."""
    from carl_lib.artifacts import write_bytes_atomic

    if small := small_text(fig):
        raise ValueError(f"{stem}: text below {MIN_TEXT_PT:g} pt: {'; '.join(small[:5])}")
    found: list[str] = []
    pdf_bytes = _rendered(fig, "pdf", {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None})

    # checked as the PNG is drawn, with its renderer: no draw of its own, which would move the layout
    def check(event) -> None:
        found.extend(overlapping_text(fig, event.renderer) + clipped_text(fig, event.renderer))

    watch = fig.canvas.mpl_connect("draw_event", check)
    try:
        png_bytes = _rendered(fig, "png", {"Software": None})
    finally:
        fig.canvas.mpl_disconnect(watch)
    if found := list(dict.fromkeys(found)) + shared_colours(fig):  # (a savefig may draw twice)
        raise ValueError(f"{stem}: {'; '.join(found[:5])}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    pdf, png = folder / f"{stem}.pdf", folder / f"{stem}.png"
    write_bytes_atomic(pdf, pdf_bytes)
    write_bytes_atomic(png, png_bytes)
    return SavedFiles([pdf, png])


def _rendered(fig, fmt: str, metadata: dict) -> bytes:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, metadata=metadata)
    return buffer.getvalue()


def save_all(fig, folders: list[Path], stem: str) -> list[Path]:
    """:func:`save` into each of ``folders`` (e.g. :func:`carl_lib.products.figure_dirs`)."""
    return SavedFiles(path for folder in folders for path in save(fig, folder, stem))
