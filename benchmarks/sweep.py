"""Sweep engine benchmark (issue 15): serial against two local Dask workers, one run.

The study: 36 transfers of the bundled MA23 arm (a 4 x 3 x 3 grid of goals from one
start, 1 s), solved three ways in one process run:

1. serially in this process (``sweep(..., workers=0)``), after a warm-up solve so that
   the numba kernels and the robot are loaded;
2. on a `LocalCluster` of 2 process workers (one thread each), after a warm-up solve on
   each worker (``client.run``), so that neither measurement pays start-up costs; the
   cluster's own start is reported apart;
3. serially with ``warm_start=True`` (each solve starts from the torques of the nearest
   converged goal of the same N), to measure whether continuation pays.

Figures: ``speedup_2_workers = T_serial / T_2``; ``overhead_per_row = (2 T_2 - sum of the
workers' row times) / rows``, the worker-seconds per row that Dask adds (scheduling,
serialisation and transfer, the client's Parquet parts, progress and final table, idle
time at the start and the end), as a fraction of the median serial solve. A row's time is
its ``wall_time`` on its worker: the robot lookup, the problem build, the solve with its
initial guess, the record; the serial sweep does the same work per row, so it is not
overhead, but it is printed apart (serially and on the workers), with the older, stricter
figure that also counts it: worker-seconds per row outside ``solve_time``. Solves slowed
by other load on the machine are not overhead either: the ratio of the workers' solve
times to the serial ones and the load average are printed beside it, so a speedup below 2
can be read as engine overhead or as contention.
Targets (issue 15): S >= 1.7 on 2 cores, O <= 5 %. Timings on the shared 2-core machines
vary by up to 2x from one minute to the next; ``--repeat`` takes the best of a few runs.

Last line: ``sweep: speedup_2_workers=S overhead_per_row=O``.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

SPEC = """
[[transfer]]
robot = "ma23"
q0 = [0.0, 0.3, 0.6]
q_end = { grid = [4, 3, 3], low = [0.6, -0.2, 0.2], high = [1.2, 0.2, 1.0] }
duration = 1.0
"""


def _warm_up():
    """One small solve: loads ddp_pin, the numba kernels and the MA23 model."""
    from ddp_pin.sweep import load_spec, run_batch

    run_batch(list(load_spec(SPEC).rows[:1]))
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="best of this many timings")
    args = ap.parse_args()

    from dask.distributed import Client, LocalCluster

    from ddp_pin.sweep import load_spec, sweep

    spec = load_spec(SPEC)
    n = len(spec.rows)
    tmp = Path(tempfile.mkdtemp(prefix="ddp-pin-bench-sweep-"))
    _warm_up()
    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
    )
    client = Client(cluster)
    client.run(_warm_up)
    t_start = time.perf_counter() - t0
    # the three ways in turn, best of --repeat each: they share the machine's load
    best = {}
    try:
        for i in range(args.repeat):
            for tag, kw in (
                ("serial", {"workers": 0}),
                ("dask2", {"scheduler": client}),
                ("warm", {"workers": 0, "warm_start": True}),
            ):
                t0 = time.perf_counter()
                r = sweep(spec, tmp / f"{tag}-{i}.parquet", progress=False, **kw)
                dt = time.perf_counter() - t0
                if tag not in best or dt < best[tag][0]:
                    best[tag] = (dt, r)
    finally:
        client.close()
        cluster.close()
    (t_serial, serial), (t2, par), (t_warm, warm) = best["serial"], best["dask2"], best["warm"]
    rows = serial.table.to_pylist()
    med = float(np.median([r["solve_time"] for r in rows]))
    print(
        f"serial: {n} rows in {t_serial:.2f} s, median solve {med * 1e3:.1f} ms, "
        f"{sum(r['iterations'] for r in rows)} iterations, {serial.counts}"
    )
    prow = {r["id"]: r for r in par.table.to_pylist()}
    same = all(prow[r["id"]]["cost"] == r["cost"] for r in rows)
    workers = sorted({r["worker"] for r in prow.values()})
    solve_sum = sum(r["solve_time"] for r in prow.values())
    print(
        f"dask, 2 local workers: {n} rows in {t2:.2f} s (cluster start and warm-up "
        f"{t_start:.2f} s, not counted), workers {workers}, solves {solve_sum:.2f} "
        f"worker-s against {sum(r['solve_time'] for r in rows):.2f} s serial, costs "
        f"equal to serial: {same}"
    )
    wrows = {r["id"]: r for r in warm.table.to_pylist()}
    it_cold = sum(r["iterations"] for r in rows)
    it_warm = sum(r["iterations"] for r in wrows.values())
    dcost = max(abs(wrows[r["id"]]["cost"] - r["cost"]) / r["cost"] for r in rows)
    lower = sum(wrows[r["id"]]["cost"] < r["cost"] * (1 - 1e-9) for r in rows)
    print(
        f"warm start (serial): {sum(r['warm_start'] for r in wrows.values())} of {n} rows "
        f"warm, {it_warm} iterations against {it_cold} cold ({it_warm / it_cold - 1:+.0%}), "
        f"{t_warm:.2f} s against {t_serial:.2f} s ({t_warm / t_serial - 1:+.0%}), "
        f"{warm.counts}; largest cost difference {dcost:.2e} relative ({lower} rows lower "
        "warm: another local optimum)"
    )

    speedup = t_serial / t2
    row_sum = sum(r["wall_time"] for r in prow.values())
    overhead = (2 * t2 - row_sum) / n  # what Dask adds: worker-s per row outside rows
    outside = (2 * t2 - solve_sum) / n  # stricter: also a row's own work outside solve
    own_serial = sum(r["wall_time"] - r["solve_time"] for r in rows) / n
    contention = solve_sum / sum(r["solve_time"] for r in rows)
    print(
        f"overhead: {overhead * 1e3:.2f} ms of worker time per row outside rows, "
        f"{overhead / med:.1%} of the median solve ({med * 1e3:.1f} ms); a row's own work "
        f"outside its solve (problem build, initial guess, record) {own_serial * 1e3:.2f} ms "
        f"serially, {(row_sum - solve_sum) / n * 1e3:.2f} ms on the workers; all outside "
        f"solves {outside * 1e3:.2f} ms ({outside / med:.1%}); solves on the workers took "
        f"{contention:.2f} x their serial time (load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores)"
    )
    print(f"sweep: speedup_2_workers={speedup:.2f} overhead_per_row={overhead / med:.1%}")


if __name__ == "__main__":
    main()
