# Top-level entry points. `make sim` and `make test` do all the set-up themselves.
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
HOST   := $(VENV)/bin/host
RUN    ?= runs/demo

.PHONY: setup deps sim test firmware clean native

# the compiled helpers (sim/native, host/native: cffi); without them the pure-Python paths run
NATIVE_SRC := $(wildcard sim/native/*.c sim/native/*.h host/native/*.c host/native/*.h) \
              firmware/lib/fwcore/fwcore.c firmware/lib/fwcore/fwcore.h \
              firmware/lib/protocol/protocol.c firmware/lib/protocol/protocol.h sim/native/build.py
NATIVE_STAMP := sim/native/.built

setup: $(VENV)/.installed $(NATIVE_STAMP)

native: $(NATIVE_STAMP)

$(NATIVE_STAMP): $(VENV)/.installed $(NATIVE_SRC)
	$(PY) -m sim.native.build
	@touch $@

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
	rm -rf $(VENV) runs firmware/build sim/native/_sim_native*.so host/native/_host_native*.so $(NATIVE_STAMP)
