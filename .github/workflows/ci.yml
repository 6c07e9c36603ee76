# The suite's CI on GitHub. On every push and pull request: the README's test command (`make test`), which
# creates .venv and installs environment.lock into it (torch's CPU wheel first). On demand and every week: the
# smoke profile run and checked against its committed manifest, and its book (opened in headless Chromium); the
# executed notebooks, the figures and the book are kept as the run's artifacts. After make test, every push also
# opens the smoke book in Chromium (make browser-test).
name: CI

on:
  push:
  pull_request:
  workflow_dispatch:
  schedule:
    - cron: "17 4 * * 1"  # Mondays, 04:17 UTC

env:
  PYTHON: "3.11.7"  # the Python environment.lock was made with (figures/manifests/*.json record it)
  TORCH_INDEX: https://download.pytorch.org/whl/cpu  # torch's CPU wheel: PyPI's Linux wheel pulls CUDA

jobs:
  test:
    if: github.event_name == 'push' || github.event_name == 'pull_request'
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON }}
      - uses: actions/cache@v4
        with:
          path: .venv
          key: venv-${{ runner.os }}-${{ env.PYTHON }}-${{ hashFiles('environment.lock', 'pyproject.toml') }}
      - name: The README's test command
        run: make test
      - name: The smoke book in headless Chromium
        run: make browser-test

  smoke:
    if: github.event_name == 'workflow_dispatch' || github.event_name == 'schedule'
    runs-on: ubuntu-24.04
    timeout-minutes: 120
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ env.PYTHON }}
      - uses: actions/cache@v4
        with:
          path: .venv
          key: venv-${{ runner.os }}-${{ env.PYTHON }}-${{ hashFiles('environment.lock', 'pyproject.toml') }}
      - name: The smoke profile, checked against its manifest
        run: make verify PROFILE=smoke
      - name: Its book, opened in headless Chromium
        run: make browser-test
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: smoke-run
          path: |
            runs/smoke/
            artifacts/smoke/**/*.png
            artifacts/smoke/**/*.md
            build/book/smoke/
