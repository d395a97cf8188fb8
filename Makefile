# The two commands a new user needs (README):  make demo   |   make test
# Both set everything up first (scripts/setup.sh: venv from requirements.lock, colcon build),
# and every ROS process runs under scripts/env.sh (LOCALHOST discovery, a domain of its own).
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := . scripts/env.sh &&
# Benchmarks run in .venv-bench (scripts/bench_env.sh): .venv's packages plus the peers they
# compare against (MPE2, VMAS) and Ray, none of which the project's .venv carries.
BENCH_PY := .venv-bench/bin/python

.PHONY: help setup bench-env demo test test-fast bench lock clean

help:
	@echo "make demo   - set up, then run the sim-twin demo (ROS 2 graph, shipped checkpoints)"
	@echo "make test   - set up, then run every test"
	@echo "make bench  - set up .venv-bench, run the quick benchmarks (figures + one JSON line each)"

setup:
	@bash scripts/setup.sh

demo: setup
	@$(ENV) bash scripts/demo.sh

test: setup bench-env  # bench-env: tests/test_grid_ray.py runs the tiny grid on a local Ray
	@$(ENV) python -m pytest -q -p no:cacheprovider

test-fast: setup
	@$(ENV) python -m pytest -q -m "not ros and not slow"

bench-env: setup
	@bash scripts/bench_env.sh

# The benchmarks of minutes, results/sim_throughput.md rewritten. By hand (results/README.md):
# train_speed.py (~1 h), paper_grid.py (hours to days), ablation_report.py and
# policy_diagnostics.py (they read finished runs).
bench: bench-env
	@$(ENV) echo "== sim_throughput" && $(BENCH_PY) benchmarks/sim_throughput.py --markdown results/sim_throughput.md
	@$(ENV) echo "== update_cost" && $(BENCH_PY) benchmarks/update_cost.py
	@$(ENV) echo "== graph_latency" && $(BENCH_PY) benchmarks/graph_latency.py
	@$(ENV) echo "== grid_compare" && $(BENCH_PY) benchmarks/grid_compare.py

lock:
	@bash scripts/lock.sh

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .ros_log
