"""Registration at scale: small_gicp's real outdoor LiDAR pair densified to 100k, 1M, 3M (and 10M) points per
cloud, the source moved by a known 30-degree transform; and the bunny and LiDAR pairs as they are.

Each peer runs as a whole process (start-up, reading, every stage, writing), one at a time, in the same run:
- ``pointalign align S T`` (features, then ICP) against Open3D's tutorial pipeline (voxel grid, normals, FPFH,
  RANSAC on feature matches, point-to-plane ICP on the full clouds) at pointalign's own voxel;
- ``pointalign align S T --pairing nearest --init INIT`` (ICP alone) against small_gicp's GICP from the same
  start (its own voxel grid at the same voxel, its defaults otherwise); and small_gicp's GICP and VGICP at finer
  voxels (pointalign's over 2, 3, 4, 6, 8: the first within 0.1 degree of the truth, as pointalign is; none: the
  most accurate), since at the same voxel its error is 20x pointalign's; ``--nearest-only`` runs just these.
Wall time, CPU time (user + system of the process), peak resident memory, and the error against the known
pose (degrees, metres). ``python benchmarks/bench_scale.py [--sizes 100000,1000000] [--repeat 3]``;
``--sizes 10000000`` runs the 10M pair once. Open3D's pipeline runs up to ``--open3d-up-to`` points per cloud
(default 3M): at 10M it took 112 s of CPU (issue #12), and it is skipped with a note.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import REPO, report

sys.path.insert(0, str(REPO / "src"))
from pointalign.core.geometry.transform import Transform, rotation_difference_deg

REALDATA = REPO.parent / "shared" / "realdata"
LIDAR = REALDATA / "small_gicp"
SCANS = REALDATA / "stanford_bunny_scans"
SIZES = (100_000, 1_000_000, 3_000_000, 10_000_000)
_JITTER = 0.02  # metres: densified copies scatter about each real LiDAR return (ring spacing is 0.1-1 m)


def _rotation_z(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


MOVE = Transform(_rotation_z(30.0), np.array([2.0, -1.0, 0.5]))  # applied to the source: the known transform
NUDGE = Transform(_rotation_z(2.0), np.array([0.3, -0.2, 0.1]))  # the ICP-alone start: 2 degrees, 0.37 m off


def write_ply(path: Path, points: np.ndarray) -> None:
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
    header += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_bytes(header.encode() + points.astype("<f4").tobytes())


def densified_pair(folder: Path, count: int) -> tuple[Path, Path, Transform]:
    """(source, target, T_target_source): both real scans resampled to ``count`` points (jittered copies,
    shuffled), the source then moved by MOVE; the truth is small_gicp's reference pose after MOVE's inverse."""
    from pointalign.io.clouds.formats import read_cloud

    rng = np.random.default_rng(count)
    paths = []
    for name in ("source", "target"):
        points = read_cloud(str(LIDAR / f"{name}.ply")).points
        picks = rng.integers(0, len(points), count)
        dense = points[picks] + rng.normal(0.0, _JITTER, (count, 3))
        if name == "source":
            dense = MOVE.apply(dense)
        path = folder / f"{name}_{count}.ply"
        write_ply(path, dense)
        paths.append(path)
    truth = Transform.from_matrix(np.loadtxt(LIDAR / "T_target_source.txt")).compose(MOVE.inverse())
    return paths[0], paths[1], truth


def measure(args: list[str]) -> tuple[float, float, float, str]:
    """(wall s, CPU s, peak MB, stdout) of one whole process, from a fresh wrapper (RUSAGE_CHILDREN)."""
    wrapper = (
        "import json, resource, subprocess, sys, time; start = time.perf_counter(); "
        "done = subprocess.run(sys.argv[1:], capture_output=True, text=True); wall = time.perf_counter() - start; "
        "u = resource.getrusage(resource.RUSAGE_CHILDREN); "
        "print(json.dumps([wall, u.ru_utime + u.ru_stime, u.ru_maxrss / 1024.0, done.returncode, "
        "done.stderr[-400:]])); "
        "print(done.stdout)"
    )
    done = subprocess.run([sys.executable, "-c", wrapper, *args], capture_output=True, text=True, check=True)
    first, stdout = done.stdout.split("\n", 1)
    wall, cpu, peak, code, err = json.loads(first)
    if code != 0:
        raise RuntimeError(f"{' '.join(args[:4])}... exited {code}: {err}")
    return wall, cpu, peak, stdout


def _matrix(stdout: str) -> Transform:
    """The last 4x4 matrix a process printed (pointalign's --json document or a peer's rows)."""
    text = stdout.strip()
    if text.startswith("{"):
        return Transform.from_matrix(json.loads(text)["transform"]["matrix"])
    return Transform.from_matrix(np.array([[float(v) for v in line.split()] for line in text.splitlines()[-4:]]))


def error(found: Transform, truth: Transform) -> str:
    metres = np.linalg.norm(found.translation - truth.translation)
    return f"{rotation_difference_deg(found, truth):6.3f} deg {metres:7.4f} m"


OPEN3D = """
import sys, numpy as np, open3d as o3d
reg = o3d.pipelines.registration
source, target, voxel = sys.argv[1], sys.argv[2], float(sys.argv[3])
a, b = o3d.io.read_point_cloud(source), o3d.io.read_point_cloud(target)
def prepare(cloud):
    down = cloud.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    return down, reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
(a_down, a_fpfh), (b_down, b_fpfh) = prepare(a), prepare(b)
distance = 1.5 * voxel
coarse = reg.registration_ransac_based_on_feature_matching(
    a_down, b_down, a_fpfh, b_fpfh, True, distance, reg.TransformationEstimationPointToPoint(False), 3,
    [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(distance)],
    reg.RANSACConvergenceCriteria(100000, 0.999))
b.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
fine = reg.registration_icp(a, b, 0.4 * voxel, coarse.transformation, reg.TransformationEstimationPointToPlane())
np.savetxt(sys.stdout, fine.transformation)
"""

SMALL_GICP = """
import sys, numpy as np, small_gicp
from pointalign.io.clouds.formats import read_cloud
source, target, init, voxel = sys.argv[1], sys.argv[2], np.loadtxt(sys.argv[3]), float(sys.argv[4])
s, t = read_cloud(source).points, read_cloud(target).points
result = small_gicp.align(t, s, init, registration_type="GICP", downsampling_resolution=voxel,
                          max_correspondence_distance=2.0 * voxel, num_threads=os.cpu_count())
np.savetxt(sys.stdout, result.T_target_source)
""".replace("import sys,", "import os, sys,")

# small_gicp at a finer resolution than pointalign's voxel (the comparable-accuracy rows): argv[5] is the
# registration type, argv[6] the downsampling resolution; the correspondence distance (GICP) and the VGICP voxel
# stay those of the same-voxel row (2 voxels, and its own 1 m default), so only the resolution changes.
SMALL_GICP_FINER = SMALL_GICP.replace('registration_type="GICP"', "registration_type=sys.argv[5]").replace(
    "downsampling_resolution=voxel", "downsampling_resolution=float(sys.argv[6])"
)
FINER = (2, 3, 4, 6, 8)  # the resolutions tried: pointalign's voxel over these
COMPARABLE_DEG = 0.1  # "comparable accuracy": within this rotation error of the truth


def _median(samples: list[tuple[float, ...]]) -> tuple[float, ...]:
    return tuple(float(np.median([s[i] for s in samples])) for i in range(len(samples[0])))


def _run(args: list[str], repeat: int) -> tuple[float, float, float, Transform]:
    return _run_with_output(args, repeat)[0]


def _run_with_output(args: list[str], repeat: int) -> tuple[tuple[float, float, float, Transform], str]:
    """The medians of ``repeat`` runs and the last run's standard output."""
    samples, out = [], ""
    for _ in range(repeat):
        wall, cpu, peak, out = measure(args)
        samples.append((wall, cpu, peak))
    return (*_median(samples), _matrix(out)), out  # type: ignore[return-value]


def row(name: str, measured: tuple, truth: Transform, base: tuple | None) -> tuple:
    wall, cpu, peak, found = measured[:4]
    ratio = f"  CPU {cpu / base[1]:4.2f}x, wall {wall / base[0]:4.2f}x of pointalign" if base else ""
    return (name, f"wall {wall:6.2f} s  CPU {cpu:6.2f} s  peak {peak:6.0f} MB  {error(found, truth)}{ratio}")


def compare(
    source: Path,
    target: Path,
    truth: Transform,
    label: str,
    repeat: int,
    folder: Path,
    open3d: bool = True,
    nearest_only: bool = False,
) -> list[tuple]:
    python = [sys.executable]
    if nearest_only:
        return compare_nearest(source, target, truth, label, repeat, folder)
    # --pairing features said: two clouds of equal counts are otherwise paired by index (a known defect)
    command = [*python, "-m", "pointalign", "align", str(source), str(target), "--pairing", "features", "--json", "-q"]
    ours, document = _run_with_output(command, repeat)
    voxel = json.loads(document)["pairing_detail"]["voxel"]
    rows = [row(f"{label}: pointalign align (features + ICP), voxel {voxel:.3g}", ours, truth, None)]
    if open3d:
        theirs = _run([*python, "-c", OPEN3D, str(source), str(target), str(voxel)], repeat)
        rows.append(row(f"{label}: Open3D pipeline, same voxel", theirs, truth, ours[:3]))
    else:
        skipped = "skipped (--open3d-up-to): at 10M it took 112 s of CPU (issue #12)"
        rows.append((f"{label}: Open3D pipeline, same voxel", skipped))
    return rows + compare_nearest(source, target, truth, label, repeat, folder, voxel)


def compare_nearest(
    source: Path,
    target: Path,
    truth: Transform,
    label: str,
    repeat: int,
    folder: Path,
    voxel: float | None = None,
) -> list[tuple]:
    """``--pairing nearest --init`` against small_gicp's GICP from the same start, at pointalign's voxel (the two
    taking turns run by run, so that a burst of the machine's load falls on both); then small_gicp at finer voxels."""
    python = [sys.executable]
    rows = []
    init = folder / "init.txt"
    np.savetxt(init, NUDGE.compose(truth).matrix)
    ours = [*python, "-m", "pointalign", "align", str(source), str(target), "--pairing", "nearest", "--init", str(init),
            "--json", "-q"]  # fmt: skip
    if voxel is None:  # the voxel pointalign chose (the same for ICP alone as with features): one run more
        voxel = json.loads(measure(ours)[3])["pairing_detail"]["voxel"]
    peer = [*python, "-c", SMALL_GICP, str(source), str(target), str(init), str(voxel)]
    nearest, gicp = _interleaved([ours, peer], repeat)
    rows.append(row(f"{label}: pointalign --pairing nearest (ICP alone)", nearest, truth, None))
    rows.append(row(f"{label}: small_gicp GICP, same start and voxel", gicp, truth, nearest[:3]))
    for kind in ("GICP", "VGICP"):
        args = [str(source), str(target), str(init), str(voxel)]
        rows.append(_comparable(label, kind, args, voxel, truth, repeat, nearest))
    return rows


def _comparable(
    label: str, kind: str, args: list[str], voxel: float, truth: Transform, repeat: int, ours: tuple
) -> tuple:
    """small_gicp (``kind``) at the coarsest of pointalign's voxel / FINER whose rotation error is within
    COMPARABLE_DEG (one run each to find it, then ``repeat`` runs there); none: the most accurate one tried."""
    tried = []
    for k in FINER:
        command = [sys.executable, "-c", SMALL_GICP_FINER, *args, kind, str(voxel / k)]
        found = _matrix(measure(command)[3])
        tried.append((rotation_difference_deg(found, truth), k, command))
        if tried[-1][0] <= COMPARABLE_DEG:
            break
    degrees, k, command = tried[-1] if tried[-1][0] <= COMPARABLE_DEG else min(tried)
    what = (
        f"the first within {COMPARABLE_DEG:g} deg"
        if degrees <= COMPARABLE_DEG
        else f"none within {COMPARABLE_DEG:g} deg, the best"
    )
    errors = ", ".join(f"/{kk} {d:.3f}" for d, kk, _ in tried)
    name = f"{label}: small_gicp {kind} at voxel/{k} = {voxel / k:.3g}, {what} (deg: {errors})"
    return row(name, _run(command, repeat), truth, ours[:3])


def bunny_truth(source: str, target: str) -> Transform:
    poses = next(iter(json.loads((SCANS / "bun_conf_as_matrices.json").read_text()).values()))
    world = {k.removesuffix(".ply"): np.array(v) for k, v in poses.items()}
    return Transform.from_matrix(np.linalg.inv(world[target]) @ world[source])


def real_pairs(repeat: int) -> list[tuple]:
    """The bunny pair bun045 -> bun000 and the LiDAR pair as they are: pointalign against Open3D."""
    rows = []
    pairs = [
        ("bunny 045->000", SCANS / "bun045.ply", SCANS / "bun000.ply", bunny_truth("bun045", "bun000")),
        ("LiDAR pair", LIDAR / "source.ply", LIDAR / "target.ply",
         Transform.from_matrix(np.loadtxt(LIDAR / "T_target_source.txt"))),
    ]  # fmt: skip
    for label, source, target, truth in pairs:
        command = [sys.executable, "-m", "pointalign", "align", str(source), str(target), "--json", "-q"]
        voxel = json.loads(measure(command)[3])["pairing_detail"]["voxel"]
        peer = [sys.executable, "-c", OPEN3D, str(source), str(target), str(voxel)]
        ours, theirs = _interleaved([command, peer], repeat)
        rows.append(row(f"{label}: pointalign align, voxel {voxel:.3g}", ours, truth, None))
        rows.append(row(f"{label}: Open3D pipeline, same voxel", theirs, truth, ours[:3]))
    return rows


def _interleaved(commands: list[list[str]], repeat: int) -> list[tuple[float, float, float, Transform]]:
    """Each command's medians (wall, CPU, peak) and last matrix, the commands taking turns run by run: on a
    shared machine a burst of load then falls on both peers, not on one peer's runs."""
    samples: list[list[tuple[float, float, float]]] = [[] for _ in commands]
    outs = [""] * len(commands)
    for _ in range(repeat):
        for k, command in enumerate(commands):
            wall, cpu, peak, outs[k] = measure(command)
            samples[k].append((wall, cpu, peak))
    return [(*_median(samples[k]), _matrix(outs[k])) for k in range(len(commands))]  # type: ignore[misc]


def compile_bytecode() -> None:
    """Byte-compile the pointalign that ``python -m pointalign`` imports, as installing it does (pip writes the
    .pyc files; numpy's and Open3D's are there): with PYTHONDONTWRITEBYTECODE=1 a source tree would otherwise
    compile its hundred modules in every measured process, about 0.1 s of CPU that no installed copy pays."""
    import compileall

    where = [sys.executable, "-c", "import os, pointalign; print(os.path.dirname(pointalign.__file__))"]
    compileall.compile_dir(subprocess.run(where, capture_output=True, text=True, check=True).stdout.strip(), quiet=1)


def main(
    sizes: tuple[int, ...] = SIZES[:3],
    repeat: int = 3,
    open3d_up_to: int = SIZES[2],
    pairs: bool = True,
    nearest_only: bool = False,
) -> None:
    compile_bytecode()
    if pairs and not nearest_only:
        report(f"real pairs, whole processes, medians of {repeat}", real_pairs(repeat))
    for count in sizes:
        with tempfile.TemporaryDirectory() as name:
            folder = Path(name)
            source, target, truth = densified_pair(folder, count)
            runs = 1 if count >= 3_000_000 else repeat
            label = f"{count / 1e6:g}M"
            rows = compare(source, target, truth, label, runs, folder, count <= open3d_up_to, nearest_only)
        report(f"{count:,} points per cloud, whole processes, median of {runs}", rows)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(str(s) for s in SIZES[:3]))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--open3d-up-to", type=int, default=SIZES[2], help="largest clouds Open3D runs on")
    parser.add_argument("--no-pairs", action="store_true", help="skip the bunny and LiDAR pairs")
    parser.add_argument("--nearest-only", action="store_true", help="only --pairing nearest against small_gicp")
    parsed = parser.parse_args()
    sizes = tuple(int(s) for s in parsed.sizes.split(",") if s)
    main(sizes, parsed.repeat, parsed.open3d_up_to, not parsed.no_pairs, parsed.nearest_only)
