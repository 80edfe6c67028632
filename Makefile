# Every target installs what it needs into .venv first, so each works on a fresh machine.
VENV ?= .venv
PY := $(VENV)/bin/python
SCANHD := $(VENV)/bin/scanhd
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: install test lint serve train evaluate bench chaos clean

$(VENV)/.installed: pyproject.toml tests/labelstudio-requirements.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -m pip install --quiet -r tests/labelstudio-requirements.txt
	$(PY) -m pip install --quiet --no-deps label-studio-sdk==2.1.2
	touch $@

install: $(VENV)/.installed

test: install
	$(PY) -m pytest

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) var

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
	$(PY) -m benchmarks.service
	$(PY) -m benchmarks.soak

# Faults under load (kill -9, PostgreSQL stopped, photo disk full); needs root, not run by CI.
chaos: install
	$(PY) -m benchmarks.chaos
