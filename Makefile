# Every target installs what it needs into .venv first, so each works on a fresh machine.
VENV ?= .venv
LABEL_STUDIO_VENV ?= .venv-labelstudio
PY := $(VENV)/bin/python
SCANHD := $(VENV)/bin/scanhd
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: install lock label-studio test test-fast lint serve train evaluate bench chaos smoke-test clean

# Every package at the lock's version and hash (requirements/dev.lock), then the project itself,
# editable, built with the lock's setuptools. --no-deps: the lock is the whole resolution, made
# without label-studio-sdk's opencv pin (requirements/labelstudio-excludes.txt), which pip would
# add back.
$(VENV)/.installed: pyproject.toml requirements/dev.lock
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --require-hashes --no-deps -r requirements/dev.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

install: $(VENV)/.installed

# Makes requirements/*.lock again from pyproject.toml and constraints.txt, keeping the pins that
# still fit (UPGRADE=1 make lock: the newest of everything); see requirements/lock.
lock: install
	UV=$(VENV)/bin/uv PIP=$(VENV)/bin/pip requirements/lock

# A real Label Studio server for the interop test, in a venv of its own.
$(LABEL_STUDIO_VENV)/.installed: tests/label-studio-server-requirements.txt
	python3 -m venv $(LABEL_STUDIO_VENV)
	$(LABEL_STUDIO_VENV)/bin/python -m pip install --quiet -r tests/label-studio-server-requirements.txt
	touch $@

label-studio: $(LABEL_STUDIO_VENV)/.installed

# The whole suite, slow end-to-end tests included (what CI runs).
test: install label-studio
	$(PY) -m pytest

# The suite less the tests marked slow (end-to-end runs, real servers, browsers).
test-fast: install
	$(PY) -m pytest -m "not slow"

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) $(LABEL_STUDIO_VENV) var

# The main job: migrate, train and activate a default model on first start, serve on 127.0.0.1:8000.
serve: install
	$(SCANHD) serve

train: install
	$(SCANHD) train --out models/default.scanhd

evaluate: install
	$(SCANHD) evaluate --out reports/default

bench: install
	$(PY) -m benchmarks.core
	$(PY) -m benchmarks.photos
	$(PY) -m benchmarks.flywheel
	$(PY) -m benchmarks.labelstudio
	$(PY) -m benchmarks.startup
	$(PY) -m benchmarks.service
	$(PY) -m benchmarks.soak
	$(PY) -m benchmarks.topology

# Faults under load (kill -9, PostgreSQL stopped, photo disk full); needs root, not run by CI.
chaos: install
	$(PY) -m benchmarks.chaos

# Build the image with podman and smoke-test it (15-35 min, needs root; see docker/smoke-test
# for its settings); not run by CI.
smoke-test:
	docker/smoke-test
