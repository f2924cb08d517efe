"""The residual pass of ``align S T --pairing nearest --init`` at 1M points (every source point's exact distance to
the full target at the final pose) against the ways tried to make it cheaper with the same numbers.

One process: the CLI runs once on the densified LiDAR pair (bench_scale.densified_pair) and the residual pass's
inputs are kept (the target's tree, the final pose, the moved source in Z-order, the inlier distance); then each
way is timed (process CPU, medians of ``--repeat``, taking turns with the pass itself) and its distances
compared with the pass's, bit for bit: ``python benchmarks/bench_residual_pass.py [--size 1000000] [--repeat 3]``.
Set ``OMP_NUM_THREADS=1`` for single-thread figures (pykdtree's CPU is the same on one or two threads).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO / "src"))

_MARGIN = 1e-9  # relative, as core/registration/tracked_nearest.py: rounding never decides a proof


def capture(source: Path, target: Path, init: Path) -> dict:  # type: ignore[type-arg]
    """Run the CLI once; keep what the residual pass of the final pose was given."""
    from pointalign.cli.main import main
    from pointalign.pipeline.clouds import residual_pass

    kept: dict = {}  # type: ignore[type-arg]
    original = residual_pass.MovedSource.distances

    def keeping(self, tree, pose, near, exact=True):  # type: ignore[no-untyped-def]
        answer = original(self, tree, pose, near, exact)
        kept.setdefault("pass", (self, tree, pose, near, answer))
        return answer

    residual_pass.MovedSource.distances = keeping  # type: ignore[method-assign]
    args = ["align", str(source), str(target), "--pairing", "nearest", "--init", str(init), "--json", "-q"]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(args)
    residual_pass.MovedSource.distances = original  # type: ignore[method-assign]
    moving, tree, pose, near, answer = kept["pass"]
    return {"moving": moving, "tree": tree, "pose": pose, "near": near, "answer": answer}


def _squared(difference: np.ndarray) -> np.ndarray:
    total = difference[..., 0] * difference[..., 0]
    for axis in range(1, difference.shape[-1]):
        total += difference[..., axis] * difference[..., axis]
    return total


def anchored(kd, points: np.ndarray, moved: np.ndarray, bound: float, every: int, k: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Exact bounded nearest distances of ``moved`` (Z-order) from the ``k`` nearest target points of every
    ``every``-th query (an anchor): a query at e from its anchor, whose nearest candidate is nearer than the
    anchor's k-th distance less e (every other target point is at least that far), has that distance; the
    others (and near-ties, and answers within rounding of the bound) are asked of the tree."""
    n = moved.shape[0]
    anchors = moved[::every]
    found, index = kd.query(anchors, k=k, distance_upper_bound=bound)
    found, index = found.reshape(-1, k), index.reshape(-1, k)
    out = np.empty(n)
    out[::every] = found[:, 0]
    listed = np.isfinite(found)
    farthest = np.where(listed[:, -1], found[:, -1], bound)  # every unlisted target point is at least this far
    index = np.where(listed, index, 0)
    limit = bound * bound
    asked = []
    for start in range(0, n, 1 << 16):
        rows = np.arange(start, min(n, start + (1 << 16)))
        rows = rows[rows % every != 0]
        anchor = rows // every
        p = moved[rows]
        apart = np.sqrt(_squared(p - anchors[anchor]))
        squared = np.where(listed[anchor], _squared(p[:, None, :] - points[index[anchor]]), np.inf)
        two = np.partition(squared, 1, axis=1)[:, :2] if k > 1 else np.column_stack([squared[:, 0], squared[:, 0]])
        first, second = two[:, 0], two[:, 1]
        nearest = np.sqrt(first)
        others = (farthest[anchor] - apart) * (1.0 - _MARGIN)
        unique = (second > first * (1.0 + _MARGIN) ** 2) | (k == 1)
        proved = (nearest * (1.0 + _MARGIN) < others) & unique & (np.abs(first - limit) > _MARGIN * limit)
        empty = ~np.isfinite(first) & (bound * (1.0 + _MARGIN) <= others)  # none listed, none nearer than the bound
        out[rows[proved]] = np.where(first[proved] < limit, nearest[proved], np.inf)
        out[rows[empty]] = np.inf
        asked.append(rows[~(proved | empty)])
    rest = np.concatenate(asked)
    out[rest] = kd.query(np.ascontiguousarray(moved[rest]), k=1, distance_upper_bound=bound)[0]
    anchored.asked = rest.size / n  # type: ignore[attr-defined]
    return out


def main(size: int, repeat: int) -> None:
    from bench_scale import NUDGE, densified_pair
    from pykdtree.kdtree import KDTree

    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        source, target, truth = densified_pair(folder, size)
        init = folder / "init.txt"
        np.savetxt(init, NUDGE.compose(truth).matrix)
        kept = capture(source, target, init)
    moving, tree, pose, near = kept["moving"], kept["tree"], kept["pose"], kept["near"]
    bound = near * (1.0 + 1e-9)  # as MovedSource.distances asks
    moved = np.ascontiguousarray(moving.moved(pose))  # the pass's queries, in the source's Z-order
    order = moving.order()
    reference = np.empty(moving.n)
    reference[order] = tree._tree.query(moved, k=1, distance_upper_bound=bound)[0]
    assert np.array_equal(reference, kept["answer"])  # the pass is these queries
    points = np.take(tree.data, tree._original, axis=0)  # the tree's own points (its indices)
    answer_z = reference[order]
    found = np.isfinite(answer_z)

    def cpu(function):  # type: ignore[no-untyped-def]
        start = time.process_time()
        result = function()
        return time.process_time() - start, result

    trees = {leaf: KDTree(points, leafsize=leaf) for leaf in (8, 16, 32)}
    single = KDTree(points.astype(np.float32), leafsize=16)
    moved32 = moved.astype(np.float32)
    near_rows, far_rows = np.ascontiguousarray(moved[found]), np.ascontiguousarray(moved[~found])
    ways = {
        "the pass (MovedSource.distances, as align runs it)": lambda: moving.distances(tree, pose, near, False)[order],
        "pykdtree alone, the same queries (leaf 16)": lambda: trees[16].query(moved, 1, distance_upper_bound=bound)[0],
        "  leaf 8": lambda: trees[8].query(moved, 1, distance_upper_bound=bound)[0],
        "  leaf 32": lambda: trees[32].query(moved, 1, distance_upper_bound=bound)[0],
        "  float32 tree and queries (not the float64 distances)": lambda: single.query(
            moved32, 1, distance_upper_bound=bound
        )[0],
        "  a quarter of the bound (fewer found: not the pass)": lambda: trees[16].query(
            moved, 1, distance_upper_bound=bound / 4
        )[0],
        f"  the {int(found.sum()):,} queries with an answer": lambda: trees[16].query(
            near_rows, 1, distance_upper_bound=bound
        )[0],
        f"  the {int((~found).sum()):,} without": lambda: trees[16].query(far_rows, 1, distance_upper_bound=bound)[0],
    }
    for every, k in ((4, 4), (8, 8), (4, 16)):
        ways[f"anchors: every {every}th query's {k} nearest prove its neighbours'"] = lambda every=every, k=k: anchored(
            trees[16], points, moved, bound, every, k
        )
    spent: dict[str, list[float]] = {what: [] for what in ways}
    asked: dict[str, float] = {}
    exact: dict[str, bool] = {}
    for _ in range(repeat):
        for what, way in ways.items():
            seconds, result = cpu(way)
            spent[what].append(seconds)
            if what.startswith("anchors"):
                asked[what] = anchored.asked  # type: ignore[attr-defined]
            if result.shape == answer_z.shape:
                exact[what] = bool(np.array_equal(result, answer_z))
    print(f"\n== residual pass at {size:,} points per cloud: {moving.n:,} bounded queries, bound {near:.4g}; CPU s, "
          f"medians of {repeat}")  # fmt: skip
    base = sorted(spent["pykdtree alone, the same queries (leaf 16)"])[repeat // 2]
    for what, values in spent.items():
        value = sorted(values)[repeat // 2]
        note = f"  the same distances: {exact[what]}" if what in exact else ""
        if what in asked:
            note += f", {asked[what]:.0%} asked of the tree again"
        print(f"  {what:70s} {value:6.3f}  ({value / base:.2f}x){note}")
    fine = min(15_000, moving.n)  # the fine ICP level's points (at 1M they query the fine target's grid, not this tree)
    print(f"  the fine ICP level's {fine:,} points, were their answers reused (where its target is the full one): "
          f"at most {fine / moving.n:.1%} of the queries ({base * fine / moving.n:.3f} s)")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parsed = parser.parse_args()
    main(parsed.size, parsed.repeat)
