"""The GitHub Actions workflow users get when they fork the suite: valid against GitHub's workflow schema (the one
check-jsonschema vendors, offline), running the README's test command on the lock's Python with the environment
cached by the lock's hash, and the smoke profile's run, book and uploads on demand and weekly."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from carl_lib.config import REPO_ROOT

WORKFLOW = REPO_ROOT / ".github" / "workflows" / "ci.yml"


def schema_errors(path: Path) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "check_jsonschema", "--builtin-schema", "vendor.github-workflows", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return "" if out.returncode == 0 else out.stdout + out.stderr


def test_the_workflow_is_valid_against_githubs_schema():
    assert schema_errors(WORKFLOW) == ""


@pytest.mark.parametrize(
    "broken", ["jobs: 5\n", "on: push\njobs:\n  test:\n    steps:\n      - run: make test\n", "name: CI\n"]
)
def test_the_schema_check_fails_on_a_broken_workflow(tmp_path, broken):
    path = tmp_path / "ci.yml"
    path.write_text(broken)
    assert schema_errors(path) != ""  # no jobs, a job without runs-on, no trigger


def test_the_workflow_runs_the_readmes_test_command_on_the_locks_python():
    flow = yaml.safe_load(WORKFLOW.read_text())
    readme = (REPO_ROOT / "README.md").read_text()
    assert "make test" in readme
    steps = flow["jobs"]["test"]["steps"]
    assert [s.get("run") for s in steps if "run" in s] == ["make test", "make browser-test"]  # as .ci/run
    python = flow["env"]["PYTHON"]
    manifest = (REPO_ROOT / "figures" / "manifests" / "smoke.json").read_text()
    assert re.search(rf'"python": "{re.escape(python)}"', manifest)  # the Python the products were made with
    cache = [s for s in steps if s.get("uses", "").startswith("actions/cache@")]
    assert cache and "hashFiles('environment.lock'" in cache[0]["with"]["key"]
    smoke = [s.get("run") for s in flow["jobs"]["smoke"]["steps"] if "run" in s]
    assert smoke == ["make verify PROFILE=smoke", "make browser-test"]  # the book built and opened in Chromium
    ci = (REPO_ROOT / ".ci" / "run").read_text()
    assert "make test\nmake browser-test" in ci
    assert {"workflow_dispatch", "schedule", "push", "pull_request"} <= set(flow[True] if True in flow else flow["on"])
