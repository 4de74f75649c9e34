# Two commands for a new user: `make demo` and `make test`. Each sets up what it
# needs (the .venv, the colcon build) and reuses it on the next run.
SHELL := /bin/bash
.DEFAULT_GOAL := help

ROOT   := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
VENV   := $(ROOT)/.venv
PY     := $(VENV)/bin/python
RUN    := $(ROOT)/scripts/with_ros_env
# A sourced ROS 2 Jazzy (ROS_DISTRO=jazzy) is used instead of the PyPI wheels.
ROS_MODE := $(if $(filter jazzy,$(ROS_DISTRO)),system,wheels)

VENV_STAMP  := $(VENV)/.stamp-$(ROS_MODE)
BUILD_STAMP := $(ROOT)/install/.stamp
SOURCES := $(shell find $(ROOT)/src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
PYTEST_ARGS ?=
BENCH_ARGS ?= --time-limit 60

.PHONY: help venv build test lint typecheck pytest demo bench bench-nodes clean distclean

help:
	@echo "make demo   set up, build and run the demonstration"
	@echo "make test   set up, build, then ruff, mypy and the whole pytest suite"
	@echo "make bench  the synthesis benchmark (writes bench/synth.md)"
	@echo "make bench-nodes  lockstep steps/s and executor latency over DDS (bench/nodes.md)"
	@echo "make build  set up and colcon build only;  make clean / distclean"

venv: $(VENV_STAMP)

$(VENV_STAMP): $(ROOT)/requirements.txt $(ROOT)/scripts/make_venv.sh
	@bash $(ROOT)/scripts/make_venv.sh $(ROS_MODE)
	@touch $@

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(SOURCES) $(ROOT)/colcon.meta
	@echo "== colcon build"
	cd $(ROOT) && $(VENV)/bin/colcon --log-base $(ROOT)/log build --base-paths src --event-handlers console_direct-
	@$(PY) $(ROOT)/scripts/link_install.py $(ROOT)/install
	@touch $@

lint: $(VENV_STAMP)
	@echo "== ruff"
	cd $(ROOT) && $(VENV)/bin/ruff check src test scripts
	cd $(ROOT) && $(VENV)/bin/ruff format --check src test scripts

typecheck: $(BUILD_STAMP)
	@echo "== mypy"
	cd $(ROOT) && $(VENV)/bin/mypy

pytest: $(BUILD_STAMP)
	@echo "== pytest"
	cd $(ROOT) && $(RUN) $(PY) -m pytest $(PYTEST_ARGS)

test: lint typecheck pytest

demo: $(BUILD_STAMP)
	@echo "== demo"
	cd $(ROOT) && $(RUN) $(PY) $(ROOT)/scripts/demo.py

bench: $(BUILD_STAMP)
	@echo "== bench (writes bench/synth.md)"
	cd $(ROOT) && $(PY) $(ROOT)/scripts/bench_synth.py $(BENCH_ARGS)

bench-nodes: $(BUILD_STAMP)
	@echo "== bench-nodes (writes bench/nodes.md)"
	cd $(ROOT) && $(RUN) $(PY) $(ROOT)/scripts/bench_nodes.py

clean:
	rm -rf $(ROOT)/build $(ROOT)/install $(ROOT)/log $(ROOT)/.run

distclean: clean
	rm -rf $(VENV)
