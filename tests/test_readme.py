"""The README's findings trace to committed tables: every decimal number README.md quotes before
"Reading the results" (the first screen, the gallery, "What reproduces and what does not"; not its shell commands,
whose times are of one machine's run), and every one ``figures/README.md``
quotes, appears in a table under ``figures/`` (or is the paper's, in ``paper_results.yaml``, or a committed policy
set's training steps, from its ``provenance.json``); the README's claims table is ``figures/claims.md``'s."""

import json
import re

from carl_lib.config import REPO_ROOT

DECIMAL = re.compile(r"(?<![\w.])\d+\.\d+(?![\w.])")
FENCED = re.compile(r"```.*?```", re.S)


def findings() -> str:
    readme = (REPO_ROOT / "README.md").read_text()
    return FENCED.sub("", readme[: readme.index("## Reading the results")])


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


def test_the_readmes_claims_table_is_the_committed_one():
    """Each row of the first screen's claims table (claim, profile, verdict, measured) is a row of
    figures/claims.md's compact table, so that the headline cannot drift from the evidence."""
    readme = (REPO_ROOT / "README.md").read_text()
    screen = readme[: readme.index("## The two commands")]
    rows = [line for line in screen.splitlines() if line.startswith("| ") and " | " in line[2:]][2:]
    assert len(rows) >= 8  # four claims in at least two profiles
    committed = (REPO_ROOT / "figures" / "claims.md").read_text()
    cells = {
        tuple(c.strip() for c in line.strip("|").split("|")) for line in committed.splitlines() if line.startswith("| ")
    }
    for row in rows:
        claim, profile, paper, measured, verdict = (c.strip() for c in row.strip("|").split("|"))
        assert any(
            c[0].startswith(claim.rstrip("…"))
            and c[1] == profile
            and c[2] == "ours"
            and c[4] == measured
            and c[5] == verdict
            for c in cells
        ), row
