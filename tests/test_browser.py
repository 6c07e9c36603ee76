"""The built book in a real browser (``make browser-test``: the smoke run, its book, then these tests in headless
Chromium, Debian's ``chromium`` package): every page's figures load, are not blank where they are drawn, and the
pages log no console error."""

import base64
import io

import numpy as np
import pytest
from headless_browser import Browser, chromium, figure_problems

from carl_lib.config import REPO_ROOT

pytestmark = pytest.mark.browser

BOOK = REPO_ROOT / "build" / "book" / "smoke"


@pytest.fixture(scope="module")
def browser():
    executable = chromium()
    if executable is None:
        pytest.fail("no chromium on this machine: make browser-test installs Debian's package")
    opened = Browser(executable)
    yield opened
    opened.close()


def png(pixels: np.ndarray) -> str:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels.astype(np.uint8)).save(buffer, format="PNG")
    return base64.b64encode(buffer.getvalue()).decode()


def test_the_check_catches_a_broken_a_blank_image_and_a_console_error(browser, tmp_path):
    rng = np.random.default_rng(0)
    figure = png(rng.integers(0, 255, size=(120, 200)))
    blank = png(np.full((120, 200), 255))
    page = tmp_path / "page.html"
    page.write_text(
        "<html><body>"
        f'<img src="data:image/png;base64,{figure}" width="200" height="120">'
        f'<img src="data:image/png;base64,{blank}" width="200" height="120">'
        '<img src="missing.png" width="200" height="120">'
        "<script>console.error('something failed')</script>"
        "</body></html>"
    )
    problems = figure_problems(browser, page.as_uri())
    assert "broken image missing.png" in problems
    assert sum("is blank where it is drawn" in p for p in problems) == 1  # the white one, not the figure
    assert any("something failed" in p for p in problems)
    good = tmp_path / "good.html"
    good.write_text(f'<html><body><img src="data:image/png;base64,{figure}" width="200" height="120"></body></html>')
    assert figure_problems(browser, good.as_uri()) == []


def test_every_page_of_the_smoke_book_shows_its_figures(browser):
    if not (BOOK / "index.html").is_file():
        pytest.fail(f"no book at {BOOK}: make browser-test runs the smoke profile and builds it first")
    pages = sorted(BOOK.glob("*.html"))
    notebooks = [p for p in pages if p.name[:2].isdigit()]
    assert len(notebooks) >= 8, [p.name for p in pages]
    for page in pages:
        assert figure_problems(browser, page.as_uri()) == [], page.name
        if page in notebooks:  # every notebook draws at least one figure (02: Fig. 1, 07: Fig. 4 ...)
            assert browser.images(), f"{page.name} shows no figure"
