"""One file per task: its entities, placement, rewards and metrics for both backends (the
torch reference and the numba kernel, side by side). ``owc_sim.core.scenarios`` registers
them by name; see ``base.Scenario`` for what a task file declares.
"""
