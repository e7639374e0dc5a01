# Two commands do all setup: `make demo` and `make test`. Each creates or refreshes .venv from the
# pinned requirements first. Every process started here keeps ROS 2 / DDS traffic on loopback.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 87
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_loopback.xml
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp

.PHONY: venv demo demo-pair lint test bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m ddl_ros.demo --out out/demo

demo-pair: $(STAMP)
	$(PY) -m ddl_core.demo --out out/demo_pair

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest -q test

bench: $(STAMP)
	$(PY) -m bench.bench_inference

clean:
	rm -rf $(VENV) out build install log *.egg-info
