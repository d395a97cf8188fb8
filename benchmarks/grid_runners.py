"""How benchmarks/paper_grid.py runs its cells: local threads (one process per cell) or Ray.

Both runners take the same list of cells still to run (paper_grid.plan decides which: a cell
is finished when its eval.json exists) and the same ``run_cell`` function, and report through
one ``GridProgress``: a printed line whenever a cell starts, finishes or fails, with cells
done / running / failed / pending and an ETA.

Ray (optional: .venv-bench, scripts/bench_env.sh) runs every cell as one task that declares
1 CPU and ``--gpus-per-cell`` GPUs, so the scheduler never puts more cells on a node than it
has cores. A task on another node trains into the same path there and sends the cell's files
back, so the results land under the driver's runs directory whether or not the nodes share a
filesystem. Every node needs the repository at the same path with .venv and .venv-bench set up
(docs/RAY.md).
"""
from __future__ import annotations

import os
import socket
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

BENCH_DIR = Path(__file__).resolve().parent
Cell = Tuple[Dict, int]  # (cell spec, seed)
RunCell = Callable[[Dict, int, Any], Dict]
NameOf = Callable[[Dict, int], str]


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class GridProgress:
    """Counts of the grid's cells and an ETA, one printed line per change (thread-safe).

    ETA: the mean wall time of the cells finished in this invocation, times the work left
    (pending cells, plus what is left of the running ones), over the parallel slots."""

    def __init__(self, total: int, skipped: int, slots: int,
                 out: Callable[[str], None] = lambda s: print(s, flush=True)) -> None:
        self.total, self.skipped, self.slots = total, skipped, max(1, slots)
        self.running: Dict[str, float] = {}
        self.durations: List[float] = []
        self.failed: List[str] = []
        self.done = skipped
        self._lock = threading.Lock()
        self._out = out
        self.t0 = time.time()

    @property
    def pending(self) -> int:
        return self.total - self.done - len(self.failed) - len(self.running)

    def eta_s(self, now: Optional[float] = None) -> Optional[float]:
        if not self.durations:
            return None  # nothing finished yet: no honest figure
        now = time.time() if now is None else now
        mean = sum(self.durations) / len(self.durations)
        left = self.pending * mean + sum(max(mean - (now - t), 0.0)
                                         for t in self.running.values())
        return left / min(self.slots, max(1, self.pending + len(self.running)))

    def line(self, event: str) -> str:
        eta = self.eta_s()
        return (f"grid: {self.done}/{self.total} done ({self.skipped} already), "
                f"{len(self.running)} running, {len(self.failed)} failed, {self.pending} "
                f"pending; elapsed {_hms(time.time() - self.t0)}, ETA "
                f"{'-' if eta is None else _hms(eta)}  [{event}]")

    def start(self, name: str, t: Optional[float] = None) -> None:
        with self._lock:
            self.running[name] = time.time() if t is None else t
            self._out(self.line(f"start {name}"))

    def finish(self, name: str, ok: bool, error: str = "", t: Optional[float] = None) -> None:
        with self._lock:
            started = self.running.pop(name, None)
            if ok:
                self.done += 1
                if started is not None:
                    self.durations.append((time.time() if t is None else t) - started)
            else:
                self.failed.append(name)
            self._out(self.line(f"{'done' if ok else 'FAILED'} {name}"
                                + (f": {error}" if error else "")))


def run_local(todo: List[Cell], args: Any, run_cell: RunCell, name_of: NameOf,
              progress: GridProgress) -> List[Dict]:
    """``args.jobs`` cells at once, each in its own training process (threads only wait)."""
    def one(c: Dict, seed: int) -> Optional[Dict]:
        name = name_of(c, seed)
        progress.start(name)
        try:
            res = run_cell(c, seed, args)
        except Exception as exc:  # one failed cell must not stop the grid
            progress.finish(name, False, f"{type(exc).__name__}: {exc}")
            return None
        progress.finish(name, True)
        return res

    with ThreadPoolExecutor(max(1, args.jobs)) as ex:
        futs = [ex.submit(one, c, s) for c, s in todo]
    return [r for r in (f.result() for f in futs) if r is not None]


def import_ray() -> Any:
    """Ray, or one line naming the fix and exit 2 (it is optional: not in the project's .venv)."""
    try:
        import ray
    except ImportError:
        print("paper_grid.py: error: --ray needs Ray, which is not installed for "
              f"{sys.executable}: run scripts/bench_env.sh, then use .venv-bench/bin/python",
              file=sys.stderr)
        raise SystemExit(2)
    return ray


def _cell_task(c: Dict, seed: int, args: Any, tracker: Any, driver_host: str
               ) -> Tuple[Dict, Dict[str, bytes]]:
    """One cell on a Ray worker: paper_grid.run_cell, then the cell's files if this worker is
    not on the driver's host (the driver writes them into its runs directory)."""
    sys.path.insert(0, str(BENCH_DIR))
    import paper_grid
    name = paper_grid.cell_name(c, seed)
    tracker.started.remote(name)
    res = paper_grid.run_cell(c, seed, args)
    files: Dict[str, bytes] = {}
    if socket.gethostname() != driver_host:
        cell_dir = Path(args.runs_dir) / name
        files = {str(p.relative_to(cell_dir)): p.read_bytes()
                 for p in sorted(cell_dir.rglob("*")) if p.is_file()}
    return res, files


class _Tracker:
    """Which cells have started on a worker (Ray gives no start events without its
    dashboard, which the minimal install lacks)."""

    def __init__(self) -> None:
        self.names: List[str] = []

    def started(self, name: str) -> None:
        self.names.append(name)

    def since(self, k: int) -> List[str]:
        return self.names[k:]


def _write_back(runs_dir: Path, name: str, files: Dict[str, bytes]) -> None:
    # eval.json last: a cell counts as finished (plan()) only once all its files are here.
    cell_dir = runs_dir / name
    for rel in sorted(files, key=lambda r: r == "eval.json"):
        dest = cell_dir / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(dest.name + ".part")
        tmp.write_bytes(files[rel])
        tmp.replace(dest)


def ray_init(ray: Any, args: Any) -> int:
    """Start a local Ray (``--jobs`` CPUs) or join ``--address``; the cell slots it offers."""
    # Workers import paper_grid and grid_runners from this folder (the same path on every node).
    # (env_vars replaces PYTHONPATH: keep the driver's, i.e. scripts/env.sh's, behind it)
    pythonpath = os.pathsep.join(p for p in (str(BENCH_DIR), os.environ.get("PYTHONPATH")) if p)
    runtime_env = {"env_vars": {"PYTHONPATH": pythonpath}}
    if args.address:
        ray.init(address=args.address, runtime_env=runtime_env, log_to_driver=True)
    else:
        # A local Ray on loopback only, as Ray itself does on macOS: by default it binds this
        # machine's network address, and nothing of a one-machine grid needs to leave it.
        from ray._private import ray_constants
        ray_constants.ENABLE_RAY_CLUSTER = False
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report leaves either
        # address "local": a new Ray of our own, never one a `ray start` left running here;
        # num_gpus None = Ray counts this machine's GPUs; 0 keeps CPU-only grids off them
        ray.init(address="local", num_cpus=args.jobs, num_gpus=None if args.gpus_per_cell else 0,
                 include_dashboard=False, runtime_env=runtime_env)
    res = ray.cluster_resources()
    slots = int(res.get("CPU", 1))
    if args.gpus_per_cell:
        slots = min(slots, int(res.get("GPU", 0) / args.gpus_per_cell))
        if slots < 1:
            raise SystemExit(f"paper_grid.py: error: --gpus-per-cell {args.gpus_per_cell} but "
                             f"the Ray cluster has {res.get('GPU', 0)} GPUs")
    return slots


def run_ray(todo: List[Cell], args: Any, name_of: NameOf, progress: GridProgress,
            ray: Any, poll_s: float = 2.0) -> List[Dict]:
    """Every cell one Ray task; collects results as they finish (already initialised Ray)."""
    tracker = ray.remote(num_cpus=0)(_Tracker).remote()
    task = ray.remote(_cell_task).options(num_cpus=1, num_gpus=args.gpus_per_cell)
    host = socket.gethostname()
    refs = {task.remote(c, s, args, tracker, host): name_of(c, s) for c, s in todo}
    seen, out = 0, []
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=poll_s)
        for name in ray.get(tracker.since.remote(seen)):
            seen += 1
            # a start reported after its cell finished (the tracker call is asynchronous)
            if name in refs.values() and name not in progress.running:
                progress.start(name)
        for ref in ready:
            # A cell that ran between two polls was never seen running: it is counted, but
            # adds no duration to the ETA.
            name = refs.pop(ref)
            try:
                res, files = ray.get(ref)
            except Exception as exc:  # RayTaskError wraps the cell's own error
                cause = getattr(exc, "cause", None) or exc
                progress.finish(name, False, f"{type(cause).__name__}: {cause}")
                continue
            if files:
                _write_back(Path(args.runs_dir), name, files)
            progress.finish(name, True)
            out.append(res)
    return out
