# gcs-planner: the README's two commands are `make run` and `make test`.
#
# Every target runs in one virtual environment: the active one when VIRTUAL_ENV is set, else
# ./.venv, made here with `python3 -m venv` (so a system Python with PEP 668 works too). It is
# installed from the hashed lock files, requirements/run.lock (`make run` and the benches) or
# requirements/dev.lock (`make test`, `make lint`; it holds run.lock's pins and the test tools),
# then the project itself, editable and without dependencies, and `gcs-planner warmup` fills
# numba's cache with the planner's compiled kernels (so that no plan compiles them). A stamp in
# the environment records each install: a second `make test` installs nothing until a lock or
# pyproject.toml changes.
#   make lock           re-solve both locks after a change to pyproject.toml (keeps other pins)
#   make lock-upgrade   the same, every package moved to its newest release
#   make test-latest    the suite against the newest releases, in .venv-latest (not in CI)

PYTHON3 ?= python3
VENV ?= $(if $(VIRTUAL_ENV),$(VIRTUAL_ENV),.venv)
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check
RUN_STAMP := $(VENV)/.gcs-planner-run.stamp
DEV_STAMP := $(VENV)/.gcs-planner-dev.stamp
LATEST := .venv-latest
LOCK_FLAGS = --universal --python-version 3.11 --generate-hashes $(UV_FLAGS)

.PHONY: install install-dev run plan test test-latest fixtures lint lock lock-upgrade bench \
	bench-quality bench-speed bench-upload bench-service fuzz paper clean

$(PY):
	$(PYTHON3) -m venv $(VENV)

$(RUN_STAMP): requirements/run.lock pyproject.toml | $(PY)
	$(PIP) install -q --require-hashes -r requirements/run.lock
	$(PIP) install -q --no-deps -e .
	$(VENV)/bin/gcs-planner warmup
	touch $@

$(DEV_STAMP): requirements/dev.lock pyproject.toml | $(PY)
	$(PIP) install -q --require-hashes -r requirements/dev.lock
	$(PIP) install -q --no-deps -e .
	$(VENV)/bin/gcs-planner warmup
	touch $@ $(RUN_STAMP)

install: $(RUN_STAMP)

install-dev: $(DEV_STAMP)

# The main job on its embedded defaults: the planning service on 127.0.0.1:8000 with a mock
# autopilot on udpin:127.0.0.1:14550 (see docs/service.md); Ctrl-C stops both.
run: $(RUN_STAMP)
	$(VENV)/bin/gcs-planner serve --with-mock-autopilot

# Plan the paper's 120-missile scenario and draw it.
plan: $(RUN_STAMP)
	mkdir -p out
	$(VENV)/bin/gcs-planner plan scenarios/paper-120.json -o out/paper-120.result.json
	$(VENV)/bin/gcs-planner plot out/paper-120.result.json -o out/paper-120.png

test: $(DEV_STAMP)
	$(PY) -m pytest -q

# The newest release of every dependency that pyproject.toml admits, in a venv of its own:
# drift shows here before it reaches a lock.
test-latest:
	test -x $(LATEST)/bin/python || $(PYTHON3) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(LATEST)/bin/python -m pip install -q --disable-pip-version-check --upgrade --upgrade-strategy eager \
		-e '.[dev]'
	$(LATEST)/bin/python -m pip list --disable-pip-version-check --format=freeze \
		> $(LATEST)/versions.txt
	$(LATEST)/bin/python -m pytest -q

# Rewrite the regression fixtures of seeded runs after a change meant to change the numbers
# (tests/planners/test_plus_keeps_separate_jade.py); commit the JSON diff with the change.
fixtures: $(DEV_STAMP)
	$(PY) -m pytest -q -p no:cacheprovider tests/planners/test_plus_keeps_separate_jade.py \
		--regenerate-fixtures -rs

lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check gcs_planner api tests bench
	$(VENV)/bin/mypy

# uv comes from dev.lock; run.lock is solved within dev.lock's pins, so that both agree.
lock: $(DEV_STAMP)
	$(VENV)/bin/uv pip compile pyproject.toml --extra dev $(LOCK_FLAGS) -o requirements/dev.lock
	$(VENV)/bin/uv pip compile pyproject.toml --extra service --extra cluster $(LOCK_FLAGS) \
		-c requirements/dev.lock -o requirements/run.lock

lock-upgrade:
	$(MAKE) lock UV_FLAGS=--upgrade

bench: bench-speed bench-quality bench-upload bench-service

bench-speed: $(RUN_STAMP)
	$(PY) bench/plan_speed.py

bench-quality: $(RUN_STAMP)
	$(PY) bench/plan_quality.py --runs 25

bench-upload: $(RUN_STAMP)
	$(PY) bench/upload_speed.py
	$(PY) bench/upload_robustness.py

# Schemathesis (every phase, stateful too) against a live service for two minutes
fuzz: $(DEV_STAMP)
	$(PY) bench/fuzz_service.py --seconds 120

# its load generator is httpx, a test tool
bench-service: $(DEV_STAMP)
	$(PY) bench/load_service.py

# The paper's comparison (§IV): 8 planners x 5 scenarios x 25 runs, Table IX, Fig. 10;
# resumable, writes reports/paper/ (see docs/experiments.md)
paper: $(RUN_STAMP)
	$(VENV)/bin/gcs-planner experiment --scenarios scenarios/paper-*.json --planners all \
		--runs 25 --out reports/paper/

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
