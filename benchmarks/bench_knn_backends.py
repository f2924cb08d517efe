"""Nearest-neighbour searches that could answer the clouds path's queries, each in a fresh process: pykdtree (as
``core.registration.nearest`` uses it), scipy's cKDTree (``workers=1`` and ``-1``) and Open3D's tensor
``NearestNeighborSearch`` (``knn_search``; ``hybrid_search`` with ``--hybrid``), on the queries of
``align S T --pairing nearest --init`` at 1M points (bench_scale.densified_pair): the residual pass's 1M bounded
queries in the source's Z-order against the full target, and an ICP step's size (15k queries, 50k points).

Each row is a process of its own (so its import is counted: CPU after numpy's import), the backends taking turns
run after run; CPU = process time (every thread), medians of ``--repeat``. Every backend's distances are compared
with pykdtree's bit for bit (the distance recomputed from the returned index as pykdtree computes it, so equal
indices give equal bytes), its indices too (the lattice row: equal-distance ties, and which one each names), and
its output hashed under ``OMP_NUM_THREADS=1`` and ``2`` (Open3D also under ``utility.set_max_threads``):
``python benchmarks/bench_knn_backends.py [--repeat 5] [--hybrid]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO / "src"))

BACKENDS = ("pykdtree", "ckdtree:1", "ckdtree:-1", "open3d:knn")

# One measurement in a fresh process: argv = backend, case file, threads. Prints a JSON line.
CHILD = r"""
import hashlib, json, os, sys, time
import numpy as np
backend, case, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
z = np.load(case)
points, queries, bound = z["points"], z["queries"], float(z["bound"])
def squared(d):  # added axis by axis, as pykdtree adds them: the same index gives the same double
    t = d[:, 0] * d[:, 0]
    for a in range(1, d.shape[1]):
        t += d[:, a] * d[:, a]
    return t
def clock():
    return time.process_time()
t0 = clock()
if backend == "pykdtree":
    from pykdtree.kdtree import KDTree
    t1 = clock(); tree = KDTree(points, leafsize=16); t2 = clock()
    d, i = tree.query(queries, 1, distance_upper_bound=bound)
    i = np.where(np.isfinite(d), i, points.shape[0]).astype(np.intp)
elif backend.startswith("ckdtree"):
    from scipy.spatial import cKDTree
    workers = int(backend.split(":")[1])
    t1 = clock(); tree = cKDTree(points, leafsize=16); t2 = clock()
    d, i = tree.query(queries, 1, distance_upper_bound=bound, workers=workers)
    i = i.astype(np.intp)
else:
    import open3d as o3d
    import open3d.core as o3c
    o3d.utility.set_max_threads(threads)
    mode = backend.split(":")[1]
    t1 = clock()
    nns = o3c.nns.NearestNeighborSearch(o3c.Tensor.from_numpy(points))
    nns.knn_index() if mode == "knn" else nns.hybrid_index(bound)
    t2 = clock()
    q = o3c.Tensor.from_numpy(queries)
    if mode == "knn":
        i = nns.knn_search(q, 1)[0].numpy()[:, 0].astype(np.intp)
    else:
        found, _, count = nns.hybrid_search(q, bound, 1)
        i = np.where(count.numpy() > 0, found.numpy()[:, 0], points.shape[0]).astype(np.intp)
    d = np.full(queries.shape[0], np.inf)
    has = i < points.shape[0]
    d[has] = np.sqrt(squared(queries[has] - points[i[has]]))
    outside = d >= bound  # pykdtree finds a point only strictly within the bound
    d[outside], i[outside] = np.inf, points.shape[0]
t3 = clock()
np.save(case + f".{backend}.{threads}.npy", np.column_stack([d, i.astype(np.float64)]))
print(json.dumps({"import": t1 - t0, "build": t2 - t1, "query": t3 - t2,
                  "hash": hashlib.sha256(d.tobytes() + i.tobytes()).hexdigest()[:16]}))
"""


def cases(folder: Path) -> dict[str, Path]:
    """The residual pass's queries at 1M, an ICP step's size cut from them, and a lattice (ties everywhere)."""
    from bench_residual_pass import capture
    from bench_scale import NUDGE, densified_pair

    source, target, truth = densified_pair(folder, 1_000_000)
    init = folder / "init.txt"
    np.savetxt(init, NUDGE.compose(truth).matrix)
    kept = capture(source, target, init)
    moving, tree, pose, near = kept["moving"], kept["tree"], kept["pose"], kept["near"]
    points = np.take(tree.data, tree._original, axis=0)  # the tree's own order (Z-order)
    queries = np.ascontiguousarray(moving.moved(pose))  # in the source's Z-order, as the pass asks them
    bound = near * (1.0 + 1e-9)
    rng = np.random.default_rng(26)
    small = np.sort(rng.choice(points.shape[0], 50_000, replace=False))
    few = np.sort(rng.choice(queries.shape[0], 15_000, replace=False))
    grid = np.stack(np.meshgrid(*[np.arange(40.0)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    made = {
        "residual pass, 1M queries on 1M points": (points, queries, bound),
        "ICP step, 15k queries on 50k points": (points[small], queries[few], bound),
        "lattice of 64k points, 50k queries on ties": (grid, rng.integers(0, 39, (50_000, 3)) + 0.5, 2.0),
    }
    paths = {}
    for at, (label, (p, q, b)) in enumerate(made.items()):
        path = folder / f"case{at}.npz"
        np.savez(path, points=np.ascontiguousarray(p), queries=np.ascontiguousarray(q), bound=b)
        paths[label] = path
    return paths


def run(backend: str, case: Path, threads: int) -> dict:  # type: ignore[type-arg]
    environment = dict(os.environ, OMP_NUM_THREADS=str(threads), PYTHONPATH="")
    done = subprocess.run(
        [sys.executable, "-c", CHILD, backend, str(case), str(threads)],
        capture_output=True, text=True, check=True, env=environment,
    )  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main(repeat: int, hybrid: bool) -> None:
    backends = (*BACKENDS, "open3d:hybrid") if hybrid else BACKENDS
    with tempfile.TemporaryDirectory() as name:
        paths = cases(Path(name))
        for label, case in paths.items():
            spent: dict[str, list[dict]] = {b: [] for b in backends}  # type: ignore[type-arg]
            for _ in range(repeat):  # taking turns: a burst of load falls on all of them
                for backend in backends:
                    spent[backend].append(run(backend, case, 2))
            reference = np.load(f"{case}.pykdtree.2.npy")
            print(f"\n== {label}: CPU s, medians of {repeat} fresh processes (OMP_NUM_THREADS=2)")
            print(f"  {'backend':16s} {'import':>7s} {'build':>7s} {'query':>7s} {'total':>7s}  "
                  "same distances / indices  same bytes at 1 and 2 threads")  # fmt: skip
            for backend, rows in spent.items():
                middle = {k: sorted(r[k] for r in rows)[repeat // 2] for k in ("import", "build", "query")}
                mine = np.load(f"{case}.{backend}.2.npy")
                same_d = bool(np.array_equal(mine[:, 0], reference[:, 0]))
                same_i = int((mine[:, 1] != reference[:, 1]).sum())
                one = run(backend, case, 1)["hash"]
                steady = one == rows[-1]["hash"] and len({r["hash"] for r in rows}) == 1
                total = sum(middle.values())
                print(f"  {backend:16s} {middle['import']:7.3f} {middle['build']:7.3f} {middle['query']:7.3f} "
                      f"{total:7.3f}  {same_d} / {same_i} indices differ  {steady}")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--hybrid", action="store_true", help="also Open3D's hybrid_search (slow: minutes at 1M)")
    parsed = parser.parse_args()
    main(parsed.repeat, parsed.hybrid)
