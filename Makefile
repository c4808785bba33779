# Top-level entry points. `make sim` and `make test` do all the set-up themselves.
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
HOST   := $(VENV)/bin/host
RUN    ?= runs/demo

.PHONY: setup deps sim test firmware clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV) || { bash tools/install-system-deps.sh && $(PYTHON) -m venv $(VENV); }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,foxglove]'
	@touch $@

deps:
	bash tools/install-system-deps.sh

# The main job on the embedded default scenario: a run folder with the log and a report picture.
sim: setup
	rm -rf $(RUN)
	$(HOST) run --sim --log $(RUN)
	$(HOST) report $(RUN)
	@echo "run folder: $(RUN) (summary.json, steps.csv, report.png, report.html)"

firmware: deps
	$(MAKE) -C firmware

test: setup deps firmware
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) runs firmware/build
