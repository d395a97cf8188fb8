"""What a benchmark ran on, printed beside its figures: CPU model, cores, threads, load.

Every script in benchmarks/ prints ``machine_line()`` before its figures and puts
``machine_info()`` under the ``"machine"`` key of its last-line JSON object, so a figure read
later says whether it came from an idle 16-core box or a loaded 2-core one.

    from machine import machine_info, machine_line
    print(machine_line())            # threads as this process has them set now
    print(machine_line(threads=1))   # what the measured code was held to
"""
from __future__ import annotations

import os
import platform
import sys
from typing import Dict, Optional, Union

Info = Dict[str, Union[str, int, float, None]]


def cpu_model() -> str:
    """The CPU's marketing name (Linux /proc/cpuinfo; platform's guess elsewhere)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def _usable_cores() -> int:
    # A container or taskset may allow fewer cores than the machine has; that is what counts.
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _thread_counts() -> Dict[str, Optional[int]]:
    # Only libraries the benchmark already imported: importing torch here would cost seconds.
    out: Dict[str, Optional[int]] = {"torch_threads": None, "numba_threads": None}
    if "torch" in sys.modules:
        out["torch_threads"] = sys.modules["torch"].get_num_threads()
    if "numba" in sys.modules:
        try:
            out["numba_threads"] = sys.modules["numba"].get_num_threads()
        except Exception:  # numba without a threading layer
            pass
    return out


def machine_info(threads: Optional[int] = None) -> Info:
    """The machine and its state now. ``threads``: the threads the measured code uses, when
    the script knows better than the process-wide settings (e.g. it spawns 1-thread workers)."""
    try:
        load = os.getloadavg()
    except (AttributeError, OSError):
        load = (float("nan"),) * 3
    info: Info = {"host": platform.node(), "cpu": cpu_model(), "cores": os.cpu_count(),
                  "usable_cores": _usable_cores(), "threads": threads,
                  "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
                  "load_1m": round(load[0], 2), "load_5m": round(load[1], 2),
                  "load_15m": round(load[2], 2), "python": platform.python_version()}
    info.update(_thread_counts())
    return info


def machine_line(threads: Optional[int] = None) -> str:
    """``machine_info`` as one human line, e.g. ``machine: Intel Xeon ..., 2 cores (2 usable),
    threads 1 (torch 1, numba 1), load 2.91 / 2.80 / 2.50 (1 / 5 / 15 min)``."""
    i = machine_info(threads)
    libs = ", ".join(f"{k.split('_')[0]} {i[k]}" for k in ("torch_threads", "numba_threads")
                     if i[k] is not None)
    if i["threads"] is not None:
        thr = f"threads {i['threads']}" + (f" ({libs})" if libs else "")
    else:  # the script did not say: what the libraries it loaded are set to
        thr = f"threads: {libs}" if libs else "threads: not set"
    return (f"machine: {i['cpu']}, {i['cores']} cores ({i['usable_cores']} usable), {thr}, "
            f"load {i['load_1m']} / {i['load_5m']} / {i['load_15m']} (1 / 5 / 15 min), "
            f"host {i['host']}")


if __name__ == "__main__":
    import json
    print(machine_line())
    print(json.dumps({"machine": machine_info()}))
