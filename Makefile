# The two commands a new user needs (README):  make demo   |   make test
# Both set everything up first (scripts/setup.sh: venv from requirements.lock, colcon build),
# and every ROS process runs under scripts/env.sh (LOCALHOST discovery, a domain of its own).
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := . scripts/env.sh &&

.PHONY: help setup demo test test-fast bench lock clean

help:
	@echo "make demo   - set up, then run the sim-twin demo (ROS 2 graph, shipped checkpoints)"
	@echo "make test   - set up, then run every test"
	@echo "make bench  - run the benchmarks in benchmarks/ (figures + one JSON line each)"

setup:
	@bash scripts/setup.sh

demo: setup
	@$(ENV) bash scripts/demo.sh

test: setup
	@$(ENV) python -m pytest -q -p no:cacheprovider

test-fast: setup
	@$(ENV) python -m pytest -q -m "not ros and not slow"

bench: setup
	@$(ENV) for b in benchmarks/*.py; do echo "== $$b"; python $$b || exit 1; done

lock:
	@bash scripts/lock.sh

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .ros_log
