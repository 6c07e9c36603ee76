# The suite's two commands: `make reproduce` (every notebook, PROFILE=paper by default) and `make test`.
# Both create .venv if missing and install environment.lock into it first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PROFILE ?= paper
TORCH_INDEX ?=  # where pip finds torch's CPU wheel, if not on this machine (CI: https://download.pytorch.org/whl/cpu)
ONLY ?=
STAMP := $(VENV)/.installed
SUDO := $(if $(filter 0,$(shell id -u)),,sudo)  # apt-get as root: itself, or through sudo (GitHub's runners)

.PHONY: setup reproduce test test-fast browser-test lint verify book bench clean

$(STAMP): environment.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch first, pinned, so that pip takes its CPU wheel and nothing pulls a CUDA build
	$(PY) -m pip install --quiet torch==2.13.0 $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX),)
	$(PY) -m pip install --quiet -r environment.lock
	$(PY) -m pip install --quiet --no-deps -e .
	$(PY) -m carl_lib.kernel --install > /dev/null  # the kernel pins the numeric platform first
	touch $(STAMP)

setup: $(STAMP)

reproduce: $(STAMP)
	$(PY) -m carl_lib run --profile $(PROFILE) $(if $(ONLY),--only $(ONLY),)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q -n 2 --dist loadgroup -m "not browser"  # two workers; the notebooks in order on one

# browser-test: the smoke run's book in headless Chromium (Debian's package, installed when missing): every page's
# figures load and show, no console error
browser-test: $(STAMP)
	command -v chromium > /dev/null || command -v chromium-browser > /dev/null || \
		($(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq --no-install-recommends chromium)
	$(PY) -m carl_lib run --profile smoke --quiet
	$(PY) -m carl_lib book --profile smoke
	$(PY) -m pytest -q -m browser tests/test_browser.py

# test-fast: the edit-test loop, everything but the notebook runs (make test runs those too)
test-fast: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q -m "not notebook and not browser"

# verify: run the profile (RUN=0: read the run already there), then compare every product with the committed
# manifest, figures/manifests/<profile>.json; UPDATE=1 accepts the run as the new manifest
RUN ?= 1
verify: $(STAMP)
	$(if $(filter 1,$(RUN)),$(PY) -m carl_lib run --profile $(PROFILE) --quiet $(if $(ONLY),--only $(ONLY),),)
	$(PY) -m carl_lib verify --profile $(PROFILE) $(if $(ONLY),--only $(ONLY),) $(if $(UPDATE),--update,)

# book: the executed notebooks of runs/<PROFILE>/ as a static site in build/book/<PROFILE>/ (after make reproduce)
book: $(STAMP)
	$(PY) -m carl_lib book --profile $(PROFILE)

lint: $(STAMP)
	$(PY) -m ruff check --fix .
	$(PY) -m ruff format .

bench: $(STAMP)
	$(PY) -m carl_lib bench

clean:
	rm -rf runs artifacts/smoke build
