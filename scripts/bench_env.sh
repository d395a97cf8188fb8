#!/usr/bin/env bash
# The benchmark environment, idempotently: .venv-bench, a venv that sees every package of the
# project's .venv (torch, numba, ROS wheels, the source tree) and adds only the benchmark peers
# (benchmarks/requirements-bench.txt: MPE2, VMAS) and Ray (benchmarks/requirements-ray.txt,
# for benchmarks/paper_grid.py --ray). The project's .venv is never written to, and torch is
# never downloaded a second time: everything here is installed with --no-deps from fully
# pinned files. A second run with nothing changed does no work beyond hashing (seconds).
#
#   scripts/bench_env.sh                 # after scripts/setup.sh (make bench runs both)
#   .venv-bench/bin/python benchmarks/sim_throughput.py --seconds 1
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"
BASE="${OWC_VENV:-$ROOT/.venv}"
BENCH="${OWC_BENCH_VENV:-$ROOT/.venv-bench}"
REQS=(benchmarks/requirements-bench.txt benchmarks/requirements-ray.txt)

say() { printf '[bench_env] %s\n' "$*"; }
die() { printf '\n[bench_env] ERROR: %s\n' "$*" >&2; exit 1; }

[ -x "$BASE/bin/python" ] || die "no project venv at $BASE: run scripts/setup.sh (or make setup) first"

# The same interpreter as .venv: the .pth below imports its compiled packages (torch, rclpy).
PY=$("$BASE/bin/python" -c 'import sys; print(sys._base_executable)')
# --without-pip: the venv's own pip and setuptools 65 would shadow .venv's (torch wants
# setuptools >= 77); `python -m pip` below runs .venv's pip, which installs into .venv-bench.
[ -x "$BENCH/bin/python" ] || { say "venv: creating $BENCH"; "$PY" -m venv --without-pip "$BENCH"; }

# Like --system-site-packages, but the "system" is .venv: site.addsitedir also runs .venv's own
# .pth files (the ROS wheels' bootstrapper, owc_src.pth). .venv-bench's site-packages stays first
# on sys.path, so a pin here wins over .venv's copy of the same package.
base_site=$("$BASE/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
bench_site=$("$BENCH/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
cat > "$bench_site/owc_base_venv.py" <<PY
"""Written by scripts/bench_env.sh: makes $BASE's packages visible in this venv."""
import glob
import os
import site

BASE_SITE = "$base_site"
# The ROS wheels' bootstrapper (a .pth of .venv) re-executes Python with LD_LIBRARY_PATH set
# from sys.prefix, which is .venv-bench here: hand it .venv's library folders first.
_libs = [os.path.join("$BASE", "lib")] + sorted(glob.glob(os.path.join(BASE_SITE, "ros_*.libs")))
_have = [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
os.environ["LD_LIBRARY_PATH"] = os.pathsep.join([p for p in _libs if p not in _have] + _have)
site.addsitedir(BASE_SITE)
PY
echo "import owc_base_venv" > "$bench_site/owc_base_venv.pth"

want=$(cat "${REQS[@]}" | sha256sum | cut -d' ' -f1)
have=""
[ -f "$BENCH/.owc-bench-sha256" ] && have=$(cat "$BENCH/.owc-bench-sha256")
if [ "$want" != "$have" ]; then
  say "pip: installing ${REQS[*]} (--no-deps; first time about a minute, ray is 80 MB)"
  for req in "${REQS[@]}"; do
    if ! "$BENCH/bin/python" -m pip install -q --disable-pip-version-check --no-deps -r "$req" 2>&1 \
        | { grep -v "is ignored: it is neither a file nor a directory" || true; }; then
      die "pip install --no-deps -r $req into $BENCH failed (see the pip output above)"
    fi
  done
  # --no-deps skips the resolver: check here that the pins are complete and consistent.
  "$BENCH/bin/python" - <<'PY' || die "a benchmark package does not import (see above)"
import mpe2, ray, vmas  # noqa: F401
import torch
assert torch.__file__.find(".venv-bench") < 0, f"a second torch in .venv-bench: {torch.__file__}"
PY
  echo "$want" > "$BENCH/.owc-bench-sha256"
else
  say "venv: up to date with ${REQS[*]}"
fi
say "ready: $BENCH/bin/python (sees $BASE; adds MPE2, VMAS, Ray)"
