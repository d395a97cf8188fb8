"""Policy-only copy of a training checkpoint (what ships in ros2_ws/src/owc_policy/checkpoints).

Run as:
    python -m owc_policy.learning.export export runs/NAME/checkpoint DST_DIR
    python -m owc_policy.learning.export info DST_DIR
"""
from .checkpoint import main

if __name__ == "__main__":
    main()
