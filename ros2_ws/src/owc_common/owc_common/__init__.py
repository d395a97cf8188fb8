"""owc_common: what every owc package shares, and nothing of any one of them (docs/ARCHITECTURE.md).

Pure modules (no ROS): node_params (parameters, exit codes), errors, validate (input checks),
image_codec (scan <-> image rows), safe_torch (model files as data only), world (the world of a
checkpoint). ROS-side: qos (the graph's QoS profiles), node_io (Guard: checks, drop counters,
diagnostics). It imports no other owc package (tests/test_imports.py).
"""
