# Two commands: `make demo` and `make test`. Each sets up .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU build of torch from the local wheel, before stable-baselines3 pulls a CUDA one
	$(PY) -m pip install -q torch==2.13.0 -c constraints.txt
	# the versions the docs' figures were measured with (constraints.txt)
	$(PY) -m pip install -q -e ".[rl,rllib,dev]" -c constraints.txt
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/safe-hri demo

test: $(STAMP)
	$(PY) -m pytest -q

# the field's habits: ruff (lint and format) and mypy over the package; CI runs it
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

bench: $(STAMP)
	$(PY) scripts/bench_bounds.py

clean:
	rm -rf $(VENV) out
