"""Fill numba's on-disk cache of the simulator's kernels, once, at set-up.

Why: the kernels are compiled on first use (``njit(cache=True)``) and the compiled code is kept
in ``__pycache__`` beside the source. A fresh clone has none, so the first process that resets
an env compiled every kernel it touches: 15-20 s on this 2-core CPU (measured: a sim node's
first reset took 18.6 s cold, 0.0 s warm). A sim node that spends that long before its first
tick makes every waiting peer (a test, the demo's policy nodes) wait too, and several nodes
started at once each compiled the same code. scripts/setup.sh runs this module after the
workspace build, so the first node starts as fast as the hundredth.

What compiles is what the nodes and the learners run: each task's fused reset / step kernel
(its reward kernel through the function pointer), serial (B = 1, the sim node) and over
numba's threads (B >= PARALLEL_MIN_BATCH, training), in every comm mode and both scan dtypes
(float32: the sim node; uint8: the learners and the evaluator; each is its own compiled
signature), plus the OWC link kernel. Run: ``python -m owc_sim.core.jit_warm``; it prints what it
did and how long it took, and is a few seconds when the cache is already full.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from typing import List, Sequence

import torch

from owc_common.world import COMM_MODES, TASKS

from . import kernels
from .config import EnvConfig, SCAN_DTYPES
from .env import make_env
from .fast import PARALLEL_MIN_BATCH


def warm(tasks: Sequence[str] = TASKS, batches: Sequence[int] = (1, PARALLEL_MIN_BATCH),
         comms: Sequence[str] = COMM_MODES,
         scan_dtypes: Sequence[str] = SCAN_DTYPES) -> List[str]:
    """Reset, step and take the OWC links of one env per (task, batch, comm, scan dtype);
    returns one line per env built. Raises what EnvConfig raises for a bad option.
    """
    done = []
    for task, batch, comm, dtype in itertools.product(tasks, batches, comms, scan_dtypes):
        t0 = time.perf_counter()
        env = make_env(EnvConfig(task=task, batch_size=batch, comm=comm, scan_dtype=dtype,
                                 seed=0), backend="numba")
        env.reset()
        env.step(torch.zeros(batch, env.n_agents, 2))
        env.owc_links()
        done.append(f"{task} B={batch} comm={comm} {dtype}: {time.perf_counter() - t0:.1f} s")
    return done


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quiet", action="store_true", help="print only the total")
    args = ap.parse_args(argv)
    if not kernels.HAVE_NUMBA:
        print("jit_warm: numba is not installed; the torch reference needs no compiling")
        return 0
    t0 = time.perf_counter()
    lines = warm()
    if not args.quiet:
        print("\n".join(lines))
    print(f"jit_warm: {len(lines)} envs, numba cache ready in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
