"""What a user pays for the compiled kernels: the CLI's first plan in a new process against a
warm one, with numba's cache warm (after `gcs-planner warmup`) and cold, and against the numpy
engine (GCS_PLANNER_KERNELS=numpy).

    python bench/first_plan.py [--scenario paper-120] [--repeats 5]

Prints medians over ``repeats`` fresh processes (wall-clock seconds):
- "first plan - warm plan": in one new process, the first plan() (which imports numba and loads
  the cached kernels) minus a second plan() of the same scenario with another seed, wall-clock
  and CPU seconds (the CPU figure is less disturbed by other load on the machine);
- the whole `gcs-planner plan SCENARIO --quiet` command, kernels on and off;
- with an empty cache directory (NUMBA_CACHE_DIR): the compile, once.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

IN_PROCESS = """
import time
t0 = time.perf_counter()
from gcs_planner import load_scenario, plan
t1 = time.perf_counter()
s = load_scenario({path!r})
a, ca = time.perf_counter(), time.process_time(); plan(s)
b, cb = time.perf_counter(), time.process_time(); plan(s.with_planner(seed=2))
c, cc = time.perf_counter(), time.process_time()
print(t1 - t0, b - a, c - b, (cb - ca) - (cc - cb))
"""


def in_process(path: Path, env: dict[str, str]) -> tuple[float, float, float, float]:
    """(import seconds, first plan, second plan, first - second in CPU seconds)."""
    out = subprocess.run([sys.executable, "-c", IN_PROCESS.format(path=str(path))], env=env,
                         capture_output=True, text=True, check=True).stdout.split()
    imports, first, second, cpu = (float(v) for v in out)
    return imports, first, second, cpu


def command(path: Path, env: dict[str, str]) -> float:
    cli = [sys.executable, "-m", "gcs_planner", "plan", str(path), "--quiet"]
    t0 = time.perf_counter()
    done = subprocess.run(cli, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 3):  # 3: planned, not flyable
        raise SystemExit(done.stderr)
    return wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="paper-120")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    path = ROOT / "scenarios" / f"{args.scenario}.json"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    numpy_env = dict(env, GCS_PLANNER_KERNELS="numpy")
    subprocess.run([sys.executable, "-m", "gcs_planner", "warmup"], env=env, check=True,
                   capture_output=True)
    rows: dict[str, list[float]] = {k: [] for k in (
        "first", "second", "cpu", "imports", "numpy first", "numpy second", "cli", "cli numpy")}
    for _ in range(args.repeats):
        imports, first, second, cpu = in_process(path, env)
        rows["imports"].append(imports)
        rows["first"].append(first)
        rows["second"].append(second)
        rows["cpu"].append(cpu)
        _, first, second, _ = in_process(path, numpy_env)
        rows["numpy first"].append(first)
        rows["numpy second"].append(second)
        rows["cli"].append(command(path, env))
        rows["cli numpy"].append(command(path, numpy_env))
    m = {k: statistics.median(v) for k, v in rows.items()}
    print(f"{os.cpu_count()} cores, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
          f"{args.scenario}, medians of {args.repeats} fresh processes (s)")
    print(f"kernels, warm cache: first plan {m['first']:.3f}, warm plan {m['second']:.3f}, "
          f"first - warm {m['first'] - m['second']:.3f} (CPU {m['cpu']:.3f})")
    print(f"numpy engine:        first plan {m['numpy first']:.3f}, warm plan "
          f"{m['numpy second']:.3f}, first - warm {m['numpy first'] - m['numpy second']:.3f}")
    print(f"gcs-planner plan --quiet: {m['cli']:.3f} with the kernels, {m['cli numpy']:.3f} "
          f"with numpy (difference {m['cli'] - m['cli numpy']:+.3f})")
    with tempfile.TemporaryDirectory() as cache:
        cold = dict(env, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gcs_planner", "warmup"], env=cold, check=True,
                       capture_output=True)
        compile_s = time.perf_counter() - t0
        after = command(path, cold)
    print(f"cold cache: `gcs-planner warmup` {compile_s:.1f} s once; the plan after it "
          f"{after:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
