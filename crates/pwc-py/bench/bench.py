"""Benchmarks of the Python package (numbers go into the hand-over, not into tests):

1. Python overhead per solve: the wall time of pwc.solve() minus the time spent in Rust
   (solve_problem, measured inside the extension), against the ODIN 2-switching solve
   (examples/odin.toml) and, for scale, the double integrator.
2. 64 float problems (6 h, 2 switchings, planner reference) on a dask.distributed LocalCluster
   with 2 worker processes against pwc.batch in-process (Rust threads); the ratio of the times.

    .venv/bin/python crates/pwc-py/bench/bench.py [--repeat N]
"""

import argparse
import os
import statistics
import time

import pwc

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def overhead(path, switchings, repeat):
    p = pwc.Problem.from_toml(os.path.join(ROOT, "examples", path))
    rows = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = pwc.solve(p, switchings=switchings)
        _ = r.report  # the report parsed too
        wall = time.perf_counter() - t0
        rows.append((wall, r.rust_seconds))
    wall = statistics.median(w for w, _ in rows)
    rust = statistics.median(r for _, r in rows)
    over = statistics.median(w - r for w, r in rows)
    print(f"{path} sigma={switchings}: wall {wall * 1e3:.2f} ms, Rust {rust * 1e3:.2f} ms, "
          f"Python overhead {over * 1e3:.3f} ms = {100 * over / rust:.3f} % of the solve")


def float_problems(n):
    return [
        pwc.Problem(
            model="float", start=[10.637 + 0.004 * (i % 8), 68.746 + 0.004 * (i // 8)],
            start_time="2016-02-01T12:00:00Z", goal=[10.6, 68.76], tolerance_m=400,
            horizon="6h", switchings=2, lower=[0.0], upper=[500.0], min_dwell=1800,
            reference={"kind": "planner"}, starts=1,
        )
        for i in range(n)
    ]


def dask_vs_local(n):
    from dask.distributed import Client, LocalCluster

    problems = float_problems(n)
    t0 = time.perf_counter()
    local = pwc.batch(problems)
    t_local = time.perf_counter() - t0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        pwc.batch(problems[:2], client=client)  # warm the workers (import, first task)
        t0 = time.perf_counter()
        remote = pwc.batch(problems, client=client)
        t_dask = time.perf_counter() - t0
    assert all(r.ok for r in local) and all(r.ok for r in remote)
    print(f"{n} float problems: in-process batch {t_local:.2f} s, 2-worker LocalCluster "
          f"{t_dask:.2f} s, ratio Dask/in-process {t_dask / t_local:.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    overhead("odin.toml", 2, a.repeat)
    overhead("double_integrator.toml", 2, 20 * a.repeat)
    dask_vs_local(64)
