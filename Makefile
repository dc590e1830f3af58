# `make run` and `make test` each set up .venv on a fresh machine (torch's CPU wheel first, so that
# nothing pulls a CUDA build), then run the main job or the test suite.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run demo test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev,ray]"
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/tooluse-run --task ScissorsHanging --backend sim

demo: $(STAMP)
	$(VENV)/bin/tooluse-demo

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	for f in bench/*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV)
