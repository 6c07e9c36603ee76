"""The README's findings trace to committed tables: every decimal number its first screen and "What reproduces
and what does not" quote appears in a table under ``figures/`` (or is the paper's, in ``paper_results.yaml``)."""

import re

from carl_lib.config import REPO_ROOT

DECIMAL = re.compile(r"(?<![\w.])\d+\.\d+(?![\w.])")


def findings() -> str:
    readme = (REPO_ROOT / "README.md").read_text()
    first_screen = readme[: readme.index("Terms: RV")]
    section = readme[readme.index("## What reproduces and what does not") : readme.index("## Reading the results")]
    return first_screen + section


def tables() -> str:
    files = [*(REPO_ROOT / "figures").rglob("*.md"), *(REPO_ROOT / "figures").rglob("*.csv")]
    return "\n".join(p.read_text() for p in [*files, REPO_ROOT / "params" / "paper_results.yaml"])


def traces(number: str, values: set[float]) -> bool:
    """Whether a table holds ``number`` as quoted: a value that rounds to it at its decimals."""
    decimals = len(number.split(".")[1])
    return any(round(v, decimals) == float(number) for v in values)


def test_every_number_of_the_readmes_findings_is_in_a_committed_table():
    quoted = sorted(set(DECIMAL.findall(findings())))
    assert len(quoted) > 20  # the findings quote numbers: this test reads them
    values = {float(t) for t in DECIMAL.findall(tables())}
    assert [n for n in quoted if not traces(n, values)] == []
    assert not traces("123.456", values)  # what a number from nowhere would be
