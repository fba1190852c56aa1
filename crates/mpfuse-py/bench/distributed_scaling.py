"""Training and prediction of a library in one process and on a local Dask cluster (issue 22;
docs/results.md "Scale-out"). Outside CI:

    python3 -m venv /tmp/pyv && /tmp/pyv/bin/pip install numpy "dask[distributed]==2026.8.0"
    CARGO_TARGET_DIR=$PWD/target /tmp/pyv/bin/pip install ./crates/mpfuse-py
    /tmp/pyv/bin/python crates/mpfuse-py/bench/distributed_scaling.py 1000 10000

For each M: datasets of 4 demonstrations of 50 samples [t, x, y] (the shape of the Rust
benchmarks' library, ``mp_bench::scale``; numpy's generator, so not the same numbers), the
default configuration. Columns: ``Library.train`` in this process (rayon, all cores), the
same on a LocalCluster of 2 worker processes of 1 thread each (``mpfuse.distributed.train``,
2 shards; the libraries are checked equal to the byte), one BCM prediction of 100 steps in
this process (``ShardedLibrary`` over the same 2 shards) and by fan-out to the workers
(median of 5 after one warm-up), and the cluster's overhead per expert and per query. On two
cores the cluster can only show what it costs: both sides use the same two cores.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import mpfuse
from mpfuse import distributed as mpd


def library(m: int, n_demos: int = 4, n: int = 50, seed: int = 1) -> list[mpfuse.Dataset]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    s = t * t * (3.0 - 2.0 * t)
    b = 0.3 * np.sin(np.pi * t)
    out = []
    for k in range(m):
        a = 2 * np.pi * k / m
        demos = []
        for _ in range(n_demos):
            q = np.array([1 + np.cos(a), 1 + np.sin(a)]) + rng.uniform(-0.25, 0.25, 2)
            x = q[0] * s - b * q[1] + rng.uniform(-0.005, 0.005, n)
            y = q[1] * s + b * q[0] + rng.uniform(-0.005, 0.005, n)
            demos.append((np.column_stack([t, x, y]), q))
        out.append(mpfuse.Dataset(f"d{k}", demos))
    return out


def timed(f):
    t0 = time.perf_counter()
    r = f()
    return r, time.perf_counter() - t0


def median(f, n: int = 5) -> float:
    f()
    ts = sorted(timed(f)[1] for _ in range(n))
    return ts[n // 2]


def main() -> None:
    from distributed import Client, LocalCluster

    args = sys.argv[1:]
    # --dask-only: no one-process library beside the cluster's (10⁵ experts are a third of this
    # machine's memory per copy): the cluster's columns only.
    dask_only = "--dask-only" in args
    ms = [int(a) for a in args if a != "--dask-only"] or [1000, 10000]
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    print("| M | train, 1 process (s) | train, Dask 2 workers (s) | overhead / expert (ms) "
          "| predict, 1 process (ms) | predict, Dask (ms) | overhead / query (ms) |")
    print("|---|---|---|---|---|---|---|")
    task = np.array([1.9, 1.4])
    for m in ms:
        data = library(m)
        # 2 shards, or the default (shards of at most MAX_SHARD_DATASETS) where that is more.
        n_shards = None if m > 2 * mpd.MAX_SHARD_DATASETS else 2
        dist, t_dist = timed(lambda: mpd.train(client, data, n_shards, 3))
        p_dist = median(lambda: dist.predict(task, "bcm", 100))
        if dask_only:
            print(f"| {m} ({dist.n_shards} shards) | — | {t_dist:.2f} | — | — | {p_dist * 1e3:.1f} | — |", flush=True)
            del dist
            continue
        one, t_one = timed(lambda: mpfuse.Library.train(data, 3))
        assert bytes(dist.to_library()._lib.to_bytes()) == bytes(one._lib.to_bytes())
        local = mpfuse.ShardedLibrary(one.into_shards(2))
        p_one = median(lambda: local.predict(task, "bcm", 100))
        print(f"| {m} | {t_one:.2f} | {t_dist:.2f} | {(t_dist - t_one) / m * 1e3:.3f} "
              f"| {p_one * 1e3:.1f} | {p_dist * 1e3:.1f} | {(p_dist - p_one) * 1e3:.1f} |", flush=True)
    client.close()
    cluster.close()


if __name__ == "__main__":
    main()
