"""owc_bringup: how the owc graph is started and what a run leaves (docs/ARCHITECTURE.md).

graph (the launch descriptions as data: nodes, namespaces, parameters; read by launch/*.launch.py,
scripts/run_graph.sh and docker/robot.sh), recorder_node + mcap_record (every topic to MCAP),
graph_report (arrival table and trajectory plot of a run). config/*.yaml: the parameter files.
"""
