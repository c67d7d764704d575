# ballcatch: `make demo` and `make test` each do all the set-up on a fresh machine.
SHELL  := /bin/bash
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements/lock.txt
export MUJOCO_GL ?= egl

.PHONY: setup lock check-latest browser test test-all lint format demo bench clean

setup: $(STAMP)

# Exact versions with their hashes from the lock (Python 3.11, Linux x86_64; `make lock`
# refreshes it), whatever else the environment held removed, then the package itself,
# editable, without touching them. Redone only when the lock or the package metadata changed.
$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -c 'import sys; v = sys.version_info[:2]; v == (3, 11) or print( \
	  f"warning: the lock is for Python 3.11 (Linux x86_64), this is {v[0]}.{v[1]}: a " \
	  "wheel of its versions may be missing, or a dependency that only 3.11 leaves out")'
	$(BIN)/python -m pip install --quiet --require-hashes --only-binary :all: -r $(LOCK)
	@comm -23 <($(BIN)/python -m pip freeze --all --exclude-editable | $(NAMES)) \
	  <(grep -E '^[A-Za-z0-9_.-]+==' $(LOCK) | $(NAMES)) | xargs -r $(BIN)/python -m pip uninstall -y -q
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

# the distribution names of `name==version` lines, normalised and sorted
NAMES := sed 's/==.*//' | tr A-Z_ a-z- | sort

# The lock from pyproject.toml's ranges (and requirements/build.in), newest versions allowed.
lock: setup
	$(BIN)/uv pip compile pyproject.toml requirements/build.in --extra dev --extra ray \
	  --generate-hashes --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
	  --upgrade --custom-compile-command "make lock" --quiet -o $(LOCK)

# The newest versions pyproject.toml allows, in a separate environment, on the fast tests:
# a breaking release shows here before it reaches the lock (not part of .ci/run).
check-latest: browser
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev,ray]'
	.venv-latest/bin/python -m pip freeze --all --exclude-editable > .venv-latest/versions.txt
	@diff <(grep -E '^[A-Za-z0-9_.-]+==' $(LOCK) | sed 's/ .*//' | tr A-Z_ a-z- | sort) \
	  <(tr A-Z_ a-z- < .venv-latest/versions.txt | sort) | grep '^[<>]' || echo "same versions as the lock"
	.venv-latest/bin/python -m pytest -q $(XDIST)

# The report test opens a page in headless Chromium (Debian's package), installed if missing.
browser:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  (apt-get install -y -q chromium >/dev/null 2>&1 || \
	   (apt-get update -q >/dev/null && apt-get install -y -q chromium >/dev/null))

# On every core (pytest-xdist; at most 8 workers: each holds MuJoCo, numba and the tables).
XDIST := -n auto --maxprocesses 8 --dist worksteal

test: setup browser
	$(BIN)/python -m pytest -q $(XDIST)

# the default suite and the slow tier
test-all: setup browser
	$(BIN)/python -m pytest -q $(XDIST) -m ''

lint: setup
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts

format: setup
	$(BIN)/ruff format src tests benchmarks scripts
	$(BIN)/ruff check --fix src tests benchmarks scripts

demo: setup
	$(BIN)/ballcatch demo --perception synthetic --out out/demo

bench: setup
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/accuracy.py
	$(BIN)/python benchmarks/perception.py
	$(BIN)/python benchmarks/estimation.py
	$(BIN)/python benchmarks/drag_estimation.py
	$(BIN)/python benchmarks/real_flight_limits.py
	$(BIN)/python benchmarks/spin.py
	$(BIN)/python benchmarks/planning.py
	$(BIN)/python benchmarks/range_margin.py
	$(BIN)/python benchmarks/kinematics.py
	$(BIN)/python benchmarks/oracle.py
	$(BIN)/python benchmarks/ablation.py
	$(BIN)/python benchmarks/balancing.py
	$(BIN)/python benchmarks/compliant.py
	$(BIN)/python benchmarks/catching.py
	$(BIN)/python benchmarks/envelope.py
	$(BIN)/python benchmarks/episode.py
	$(BIN)/python benchmarks/campaign.py
	$(BIN)/python benchmarks/document.py

clean:
	rm -rf out .pytest_cache build *.egg-info src/*.egg-info .venv-latest
	find src -name "*.nbi" -delete -o -name "*.nbc" -delete
