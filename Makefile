# The two commands that do everything on a fresh clone: `make reproduce` and `make test`.
# Both create .venv from environment.txt when it is missing or older than its requirements.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
export JUPYTER_PREFER_ENV_PATH := 1
export PYDEVD_DISABLE_FILE_VALIDATION := 1

.PHONY: reproduce test lab bench env clean calibrate

$(STAMP): environment.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r environment.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

env: $(STAMP)

reproduce: $(STAMP)
	$(BIN)/python -m avi_helpers.reproduce $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q tests --nbval --nbval-current-env notebooks

lab: $(STAMP)
	$(BIN)/jupyter lab --notebook-dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root) $(LAB_ARGS)

calibrate: $(STAMP)
	$(BIN)/python -m avi_helpers.engine.updating $(ARGS)

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf results
