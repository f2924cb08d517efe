"""Prototype, measured and not kept (issue #26 item 2): numba kernels for the FPFH histograms and weighted sum,
the normals' covariances and the descriptor matching, against the numpy code of core/registration/features.py.
The package never imports this file; it needs numba in the environment that runs it (not a dependency).

    python benchmarks/numba_prototype.py identical        # the kernels' answers against numpy's, on real grids
    python benchmarks/numba_prototype.py kernels [-r 7]   # each stage's CPU, numpy and numba taking turns
    python benchmarks/numba_prototype.py run ARGS...      # the CLI (`ARGS` as after `pointalign`), kernels in
    python benchmarks/numba_prototype.py aot FOLDER       # the kernels ahead of time (numba.pycc), then
    NUMBA_PROTOTYPE_AOT=FOLDER python benchmarks/numba_prototype.py ...   # uses them without numba

`run` puts the kernels in place of ``fpfh``, ``estimate_normals`` and ``descriptor_matches`` (every module
binding of them) and calls the CLI's ``main``: a whole process with numba, for timing against
``python -m pointalign`` (its cold run compiles the kernels into NUMBA_CACHE_DIR; later runs load them).

The kernels keep numpy's arithmetic operation by operation (the same sums in the same order, no fastmath, so
no fused multiply-adds): FPFH's and the normals' answers are the numpy code's bytes; the matching's are the
k-d tree's answers, as numpy's are.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

# NUMBA_PROTOTYPE_AOT=FOLDER: the kernels from the extension that benchmarks' `aot` command built there with
# numba.pycc (ahead of time: the process imports neither numba nor llvmlite)
AOT = os.environ.get("NUMBA_PROTOTYPE_AOT")
if AOT:

    def njit(**_):  # type: ignore[no-untyped-def]
        return lambda function: function
else:
    try:
        from numba import njit
    except ImportError:
        raise SystemExit("numba_prototype.py needs numba (pip install numba), or NUMBA_PROTOTYPE_AOT") from None

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from pointalign.core.registration import features as numpy_features  # noqa: E402
from pointalign.core.registration.nearest import NearestTree  # noqa: E402

BINS = numpy_features.BINS
# numpy's functions, kept before `install` binds the kernels in their place (the features module too)
NUMPY = {name: getattr(numpy_features, name) for name in ("fpfh", "estimate_normals", "descriptor_matches")}


@njit(cache=True)
def _spfh(points, normals, indices, present, counts):  # type: ignore[no-untyped-def]
    """The SPFH histograms (N, 33): Open3D's ComputePairFeatures per (point, neighbour) pair, as
    features._pair_features computes it, binned as features._bin, each row's increments added in order."""
    n, k = indices.shape
    spfh = np.zeros((n, 3 * BINS))
    lows = (-np.pi, -1.0, -1.0)
    widths = (np.pi - (-np.pi), 1.0 - (-1.0), 1.0 - (-1.0))
    for i in range(n):
        increment = 100.0 / max(counts[i] - 1, 1)
        p1x, p1y, p1z = points[i, 0], points[i, 1], points[i, 2]
        n1x, n1y, n1z = normals[i, 0], normals[i, 1], normals[i, 2]
        for c in range(1, k):
            if not present[i, c]:
                continue
            q = indices[i, c]
            dx, dy, dz = points[q, 0] - p1x, points[q, 1] - p1y, points[q, 2] - p1z
            n2x, n2y, n2z = normals[q, 0], normals[q, 1], normals[q, 2]
            f4 = np.sqrt((dx * dx + dy * dy) + dz * dz)
            safe = f4 if f4 > 0 else 1.0
            angle1 = ((n1x * dx + n1z * dz) + n1y * dy) / safe
            angle2 = ((n2x * dx + n2z * dz) + n2y * dy) / safe
            if np.arccos(min(max(abs(angle1), 0.0), 1.0)) > np.arccos(min(max(abs(angle2), 0.0), 1.0)):
                ax, ay, az, bx, by, bz = n2x, n2y, n2z, n1x, n1y, n1z
                dx, dy, dz = -dx, -dy, -dz
                f3 = -angle2
            else:
                ax, ay, az, bx, by, bz = n1x, n1y, n1z, n2x, n2y, n2z
                f3 = angle1
            vx, vy, vz = dy * az - dz * ay, dz * ax - dx * az, dx * ay - dy * ax
            v_norm = np.sqrt((vx * vx + vy * vy) + vz * vz)
            if f4 > 0 and v_norm > 0:
                vx, vy, vz = vx / v_norm, vy / v_norm, vz / v_norm
                wx, wy, wz = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
                f2 = (vx * bx + vz * bz) + vy * by
                f1 = np.arctan2((wx * bx + wz * bz) + wy * by, (ax * bx + az * bz) + ay * by)
            else:
                f1, f2, f3 = 0.0, 0.0, 0.0
            for block, value in enumerate((f1, f2, f3)):
                scaled = np.floor(BINS * (value - lows[block]) / widths[block])
                b = 0 if scaled != scaled else int(min(max(scaled, 0.0), BINS - 1.0))
                spfh[i, block * BINS + b] += increment
    return spfh


@njit(cache=True)
def _weighted(spfh, distances, indices, present):  # type: ignore[no-untyped-def]
    """features._weighted_sum: each row's neighbours (not itself, none at distance 0) in index order,
    their SPFH times 1 / squared distance added one after the other from zero."""
    n, k = indices.shape
    width = spfh.shape[1]
    weighted = np.zeros((n, width))
    order = np.empty(k, dtype=np.int64)
    weight = np.empty(k)
    for i in range(n):
        m = 0
        for c in range(1, k):
            squared = distances[i, c] * distances[i, c]
            if present[i, c] and squared > 0:
                j = m  # insertion by index: at most 99 neighbours
                while j > 0 and order[j - 1] > indices[i, c]:
                    order[j], weight[j] = order[j - 1], weight[j - 1]
                    j -= 1
                order[j], weight[j] = indices[i, c], 1.0 / squared
                m += 1
        for j in range(m):
            q, w = order[j], weight[j]
            for b in range(width):
                weighted[i, b] += spfh[q, b] * w
    return weighted


def fpfh(points, normals, radius, max_nn=100, found=None):  # type: ignore[no-untyped-def]
    """features.fpfh with its two loops compiled; the normalisation after them is numpy's own lines."""
    n = points.shape[0]
    distances, indices = found if found is not None else numpy_features.neighbourhoods(points, radius, max_nn)
    present = np.isfinite(distances)
    counts = present.sum(axis=1)
    spfh = _kernel("spfh")(points, normals, indices, present, counts)
    weighted = _kernel("weighted")(spfh, distances, indices, present)
    sums = weighted.reshape(n, 3, BINS).sum(axis=2)
    scale = np.where(sums != 0, 100.0 / np.where(sums != 0, sums, 1.0), 0.0)
    feature = weighted * np.repeat(scale, BINS, axis=1) + spfh
    feature[counts <= 1] = 0.0
    return feature


@njit(cache=True)
def _covariances(points, distances, indices):  # type: ignore[no-untyped-def]
    """Each neighbourhood's covariance (unnormalised) and count, the sums of features.estimate_normals in its
    order: the mean over every column (missing ones as zeros) one after the other, the products over k."""
    n, k = indices.shape
    covariance = np.zeros((n, 3, 3))
    count = np.zeros(n, dtype=np.int64)
    centred = np.empty((k, 3))
    for i in range(n):
        mean = np.zeros(3)
        m = 0
        for c in range(k):
            valid = np.isfinite(distances[i, c])
            q = indices[i, c] if valid else 0
            for d in range(3):
                term = points[q, d] * (1.0 if valid else 0.0)
                mean[d] = term if c == 0 else mean[d] + term
            m += 1 if valid else 0
        for d in range(3):
            mean[d] /= max(m, 1)
        for c in range(k):
            valid = np.isfinite(distances[i, c])
            q = indices[i, c] if valid else 0
            for d in range(3):
                centred[c, d] = (points[q, d] - mean[d]) * (1.0 if valid else 0.0)
        for a in range(3):
            for b in range(3):
                total = 0.0
                for c in range(k):
                    total += centred[c, a] * centred[c, b]
                covariance[i, a, b] = total
        count[i] = m
    return covariance, count


def estimate_normals(points, radius, max_nn=30, found=None):  # type: ignore[no-untyped-def]
    """features.estimate_normals with the covariances compiled (numpy's batched eigh kept)."""
    if found is None:
        found = NearestTree(points).neighbourhoods(points, max_nn, radius)
    covariance, count = _kernel("covariances")(points, *found)
    _, vectors = np.linalg.eigh(covariance)
    normals = np.ascontiguousarray(vectors[:, :, 0])
    normals[count < 3] = np.array([0.0, 0.0, 1.0])
    outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0
    normals[outward] *= -1.0
    return normals


@njit(cache=True)
def _both_nearest(a, b_columns):  # type: ignore[no-untyped-def]
    """Every row of ``a``'s nearest and second-nearest squared distance to the rows of b (given as (d, Nb)
    columns: the inner loop runs along b, vectorised without reassociation), and every row of b's, in one
    pass over the (Na, Nb) distances (exact float64 differences, each summed over the dimensions in order)."""
    na, dims = a.shape
    nb = b_columns.shape[1]
    row_best = np.empty(na, dtype=np.int64)
    row_low, row_second = np.full(na, np.inf), np.full(na, np.inf)
    col_best = np.zeros(nb, dtype=np.int64)
    col_low, col_second = np.full(nb, np.inf), np.full(nb, np.inf)
    d = np.empty(nb)
    for i in range(na):
        d[:] = 0.0
        for t in range(dims):
            x = a[i, t]
            for j in range(nb):
                e = x - b_columns[t, j]
                d[j] += e * e
        best, low, second = 0, np.inf, np.inf
        for j in range(nb):
            v = d[j]
            if v < low:
                best, low, second = j, v, low
            elif v < second:
                second = v
            if v < col_low[j]:
                col_best[j], col_second[j], col_low[j] = i, col_low[j], v
            elif v < col_second[j]:
                col_second[j] = v
        row_best[i], row_low[i], row_second[i] = best, low, second
    return row_best, row_low, row_second, col_best, col_low, col_second


_MARGIN = 1e-12  # float64's error on a 33-term sum of squares is below 1e-14 of it: within this, ask the tree


def descriptor_matches(source_features, target_features):  # type: ignore[no-untyped-def]
    """features.descriptor_matches: the k-d tree's answers; a row's nearest is the kernel's unless its second
    lies within the margin (a tie: asked of the tree, which breaks it as numpy's code does)."""
    if source_features.shape[0] == 0 or target_features.shape[0] == 0:
        return NUMPY["descriptor_matches"](source_features, target_features)
    a, b = (np.ascontiguousarray(f, dtype=np.float64) for f in (source_features, target_features))
    forward, f_low, f_second, backward, b_low, b_second = _kernel("both_nearest")(a, np.ascontiguousarray(b.T))
    for answers, low, second, queries, data in ((forward, f_low, f_second, a, b), (backward, b_low, b_second, b, a)):
        ask = np.flatnonzero(second - low <= _MARGIN * (second + 1.0))
        if ask.size:
            answers[ask] = NearestTree(data).nearest(queries[ask])[1]
    return forward, backward[forward] == np.arange(a.shape[0])


_AOT_MODULE = None


def _kernel(name: str):  # type: ignore[no-untyped-def]
    """The compiled kernel: numba's (cached) or, with NUMBA_PROTOTYPE_AOT, the ahead-of-time extension's."""
    global _AOT_MODULE
    if not AOT:
        return globals()["_" + name]
    if _AOT_MODULE is None:
        sys.path.insert(0, AOT)
        import fpfh_aot  # type: ignore[import-not-found]

        _AOT_MODULE = fpfh_aot
    return getattr(_AOT_MODULE, name)


def build_aot(folder: str) -> int:
    """The four kernels compiled ahead of time into FOLDER/fpfh_aot*.so (numba.pycc, deprecated by numba)."""
    from numba.pycc import CC

    cc = CC("fpfh_aot")
    cc.output_dir = folder
    signatures = {
        "spfh": (_spfh, "f8[:,::1](f8[:,::1], f8[:,::1], i8[:,::1], b1[:,::1], i8[::1])"),
        "weighted": (_weighted, "f8[:,::1](f8[:,::1], f8[:,::1], i8[:,::1], b1[:,::1])"),
        "covariances": (_covariances, "Tuple((f8[:,:,::1], i8[::1]))(f8[:,::1], f8[:,:], i8[:,:])"),
        "both_nearest": (
            _both_nearest,
            "Tuple((i8[::1], f8[::1], f8[::1], i8[::1], f8[::1], f8[::1]))(f8[:,::1], f8[:,::1])",
        ),
    }
    for name, (kernel, signature) in signatures.items():
        cc.export(name, signature)(kernel.py_func)
    cc.compile()
    return 0


KERNELS = {"fpfh": fpfh, "estimate_normals": estimate_normals, "descriptor_matches": descriptor_matches}


def install() -> None:
    """The kernels in place of numpy's, in every pointalign module that bound the originals."""
    import importlib

    for name in ("pointalign.pipeline.clouds.voxels", "pointalign.pipeline.clouds.global_registration"):
        importlib.import_module(name)
    for attribute, kernel in KERNELS.items():
        original = getattr(numpy_features, attribute)
        for module in list(sys.modules.values()):
            if (
                getattr(module, "__name__", "").startswith("pointalign")
                and getattr(module, attribute, None) is original
            ):
                setattr(module, attribute, kernel)


def real_grids() -> list[tuple[str, np.ndarray, float]]:
    """The grids FPFH sees on the solved bunny and LiDAR pairs: each cloud at the pipeline's automatic voxel."""
    from pointalign.core.geometry.sampling import voxel_downsample
    from pointalign.io.clouds.formats import read_cloud
    from pointalign.pipeline.clouds.voxels import automatic_voxel

    real = Path(__file__).resolve().parents[2] / "shared" / "realdata"
    grids = []
    for pair, files in (
        ("bunny", ("stanford_bunny_scans/bun045.ply", "stanford_bunny_scans/bun000.ply")),
        ("lidar", ("small_gicp/source.ply", "small_gicp/target.ply")),
    ):
        clouds = [read_cloud(str(real / f), "error").points for f in files]
        voxel = float(automatic_voxel(clouds[1])[0])
        for f, points in zip(files, clouds, strict=True):
            grids.append((f"{pair} {Path(f).stem}", voxel_downsample(points, voxel)[0], voxel))
    return grids


def _inputs(down: np.ndarray, voxel: float):  # type: ignore[no-untyped-def]
    from pointalign.pipeline.clouds.voxels import FEATURES, NORMALS

    found = numpy_features.neighbourhoods(down, FEATURES[0] * voxel, FEATURES[1])
    normal_found = numpy_features.narrower(found, NORMALS[0] * voxel, NORMALS[1])
    return found, normal_found, NORMALS[0] * voxel, NORMALS[1]


def identical() -> int:
    grids = real_grids()
    failures = 0
    for pairs in (grids[0:2], grids[2:4]):
        descriptors = []
        for name, down, voxel in pairs:
            found, normal_found, radius, count = _inputs(down, voxel)
            reference = NUMPY["estimate_normals"](down, radius, count, found=normal_found)
            normals = estimate_normals(down, radius, count, found=normal_found)
            same_normals = reference.tobytes() == normals.tobytes()
            ours = fpfh(down, reference, 5.0 * voxel, 100, found=found)
            theirs = NUMPY["fpfh"](down, reference, 5.0 * voxel, 100, found=found)
            same = ours.tobytes() == theirs.tobytes()
            print(
                f"{name}: {down.shape[0]} cells; normals same bytes {same_normals} (largest difference "
                f"{np.abs(reference - normals).max():.3g}); FPFH same bytes {same} (largest difference "
                f"{np.abs(ours - theirs).max():.3g})"
            )
            failures += (not same_normals) + (not same)
            descriptors.append(theirs)
        ours = descriptor_matches(*descriptors)
        tree = NearestTree(descriptors[1]).nearest(descriptors[0])[1]
        theirs = NUMPY["descriptor_matches"](*descriptors)
        same = all(np.array_equal(x, y) for x, y in zip(ours, theirs, strict=True)) and np.array_equal(ours[0], tree)
        print(f"  matches: the same as numpy's and the tree's {same} ({int(ours[1].sum())} mutual)")
        failures += not same
    return 1 if failures else 0


def kernels(repeat: int) -> int:
    """Stage CPU (time.process_time: BLAS's threads in numpy's matching count), numpy and the kernels taking
    turns, medians."""
    grids = real_grids()
    for pairs in (grids[0:2], grids[2:4]):
        prepared = []
        for _, down, voxel in pairs:
            found, normal_found, radius, count = _inputs(down, voxel)
            normals = NUMPY["estimate_normals"](down, radius, count, found=normal_found)
            prepared.append((down, voxel, found, normal_found, radius, count, normals))
        features = [NUMPY["fpfh"](d, nn, 5.0 * v, 100, found=f) for d, v, f, _, _, _, nn in prepared]
        stages = {
            "normals": lambda m, prepared=prepared: [
                m["estimate_normals"](d, r, c, found=nf) for d, _, _, nf, r, c, _ in prepared
            ],
            "fpfh": lambda m, prepared=prepared: [
                m["fpfh"](d, nn, 5.0 * v, 100, found=f) for d, v, f, _, _, _, nn in prepared
            ],
            "matching": lambda m, features=features: m["descriptor_matches"](*features),
        }
        numpy_side = NUMPY
        for stage, run in stages.items():
            times: dict[str, list[float]] = {"numpy": [], "numba": []}
            run(KERNELS)  # compiled or loaded from the cache before timing
            for _ in range(repeat):
                for side, table in (("numpy", numpy_side), ("numba", KERNELS)):
                    began = time.process_time()
                    run(table)
                    times[side].append(time.process_time() - began)
            a, b = (float(np.median(times[s])) for s in ("numpy", "numba"))
            name = pairs[0][0].split()[0]
            print(f"{name} {stage} (both clouds): numpy {a * 1e3:.1f} ms, compiled {b * 1e3:.1f} ms, ratio {b / a:.2f}")
    return 0


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "run":
        install()
        from pointalign.cli.main import main as cli

        return cli(sys.argv[2:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    if len(sys.argv) > 2 and sys.argv[1] == "aot":
        return build_aot(sys.argv[2])
    parser.add_argument("what", choices=("identical", "kernels"))
    parser.add_argument("-r", "--repeat", type=int, default=7)
    args = parser.parse_args()
    return identical() if args.what == "identical" else kernels(args.repeat)


if __name__ == "__main__":
    raise SystemExit(main())
