"""The README's findings trace to committed tables: every decimal number its first screen and "What reproduces
and what does not" quote, and every one ``figures/README.md`` quotes, appears in a table under ``figures/`` (or is
the paper's, in ``paper_results.yaml``, or a committed policy set's training steps, from its ``provenance.json``)."""

import json
import re

from carl_lib.config import REPO_ROOT

DECIMAL = re.compile(r"(?<![\w.])\d+\.\d+(?![\w.])")


def findings() -> str:
    readme = (REPO_ROOT / "README.md").read_text()
    first_screen = readme[: readme.index("Terms: RV")]
    section = readme[readme.index("## What reproduces and what does not") : readme.index("## Reading the results")]
    return first_screen + section


def tables() -> str:
    """The committed tables (not the READMEs that quote them), the paper's numbers and the training totals."""
    files = [*(REPO_ROOT / "figures").rglob("*.md"), *(REPO_ROOT / "figures").rglob("*.csv")]
    text = "\n".join(
        p.read_text() for p in [*files, REPO_ROOT / "params" / "paper_results.yaml"] if p.name != "README.md"
    )
    return text + "\n" + " ".join(f"{t:.6f}" for t in training_totals())


def training_totals() -> list[float]:
    """Millions of training steps of each committed policy set, all its policies together."""
    totals = []
    for path in (REPO_ROOT / "carl_lib" / "pretrained").rglob("provenance.json"):
        policies = json.loads(path.read_text()).get("policies", {})
        steps = [p["timesteps"] for p in policies.values() if isinstance(p, dict) and "timesteps" in p]
        if steps:
            totals.append(sum(steps) / 1e6)
    return totals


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


def test_every_number_of_the_figures_readme_is_in_a_committed_table():
    quoted = sorted(set(DECIMAL.findall((REPO_ROOT / "figures" / "README.md").read_text())))
    assert len(quoted) > 40
    values = {float(t) for t in DECIMAL.findall(tables())}
    assert [n for n in quoted if not traces(n, values)] == []
