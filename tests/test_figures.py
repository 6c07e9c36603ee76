"""Exported figures are exactly one or two IEEE columns wide, whatever their labels."""

import re

import pytest
from PIL import Image

from carl_lib.reporting import figures


@pytest.mark.parametrize("width, inches", [("single", 3.5), ("double", 7.16)])
def test_saved_files_keep_the_column_width(tmp_path, width, inches):
    fig, ax = figures.figure(width, 3.0)
    ax.plot([0, 1], [0, 1e6])
    ax.set_ylabel("a label that a tight bounding box would trim")  # long, inside the figure (longer is refused)
    ax.set_title("title")
    pdf, png = figures.save(fig, tmp_path, "f")
    with Image.open(png) as image:
        assert image.size[0] == round(inches * 300)
    media_box = re.search(rb"/MediaBox \[ *0 0 ([0-9.]+) ([0-9.]+) *\]", pdf.read_bytes())
    assert float(media_box.group(1)) == pytest.approx(inches * 72)


def test_text_below_seven_points_is_refused_before_any_file_is_written(tmp_path):
    fig, ax = figures.figure("single", 2.0)
    ax.set_title("fine at the style's size")
    ax.text(0.5, 0.5, "too small to print", fontsize=6.5)
    ax.text(0.5, 0.2, "", fontsize=4)  # no text: nothing to read, nothing refused
    with pytest.raises(ValueError, match="'too small to print' at 6.5 pt"):
        figures.save(fig, tmp_path, "small")
    assert not list(tmp_path.iterdir())
    ax.texts[0].set_fontsize(7)
    assert figures.small_text(fig) == []
    figures.save(fig, tmp_path, "small")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.pdf", "small.png"]


def test_an_unknown_width_is_refused():
    with pytest.raises(ValueError, match="single"):
        figures.figure("wide")


def test_the_notebooks_take_the_papers_numbers_from_paper_results_not_from_literals():
    """A figure's or a printout's paper value comes from ``params/paper_results.yaml`` (each with its source
    there), never from a number typed into a notebook's code beside the word "paper"."""
    import json
    import re

    from carl_lib.config import REPO_ROOT

    literal = re.compile(r"paper[^\"'\n]{0,30}?\b\d+\.\d+")
    found = []
    for path in sorted((REPO_ROOT / "notebooks").glob("*.ipynb")):
        for cell in json.loads(path.read_text())["cells"]:
            if cell["cell_type"] == "code":
                code = [line for line in "".join(cell["source"]).splitlines() if not line.strip().startswith("#")]
                found += [f"{path.name}: {line.strip()}" for line in code if literal.search(line)]
    assert found == []
    assert literal.search('ax.axhline(95.5, label="paper 95.5 %")')  # what it would catch
    results = (REPO_ROOT / "params" / "paper_results.yaml").read_text()
    assert "i24_motion.md" in results and "sanity" in results  # Fig. 1's shares name where they come from
