"""Issue #25, the data-loss half: nothing finished is lost, no input is clobbered, and malformed
companion files (initial poses, COPC hierarchies, LAZ headers) are bad input, from the CLI."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from tests.conftest import SAMPLE_DATA

SCANS = SAMPLE_DATA / "scans"
THREE = [SCANS / f"scan_{k}.ply" for k in (0, 1, 4)]


def _one_line_error(run, *fragments: str) -> None:
    assert run.code == 2, (run.code, run.err)
    assert "Traceback" not in run.err and run.err.count("\n") == 1, run.err
    for fragment in fragments:
        assert fragment in run.err, run.err


# --- an output that is an input under another name ------------------------------------------------


def test_apply_refuses_an_output_that_is_a_hard_link_of_its_input(cli, tmp_path):
    source = tmp_path / "a.ply"
    shutil.copy(THREE[0], source)
    os.link(source, tmp_path / "hard_a.ply")
    before = source.read_bytes()
    (tmp_path / "T.txt").write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / "hard_a.ply", "--overwrite")
    _one_line_error(run, "hard_a.ply", "also an input")
    assert source.read_bytes() == before


def test_register_refuses_an_output_that_is_one_of_its_scans(cli, tmp_path):
    scans = [shutil.copy(p, tmp_path / p.name) for p in THREE]
    before = open(scans[1], "rb").read()
    run = cli("register", *scans, "-o", scans[1], "--overwrite", "-q")
    _one_line_error(run, "scan_1.ply", "also an input")
    assert open(scans[1], "rb").read() == before


def test_register_refuses_the_same_file_twice_under_two_names(cli, tmp_path):
    a = shutil.copy(THREE[0], tmp_path / "a.ply")
    os.link(a, tmp_path / "b.ply")
    run = cli("register", a, tmp_path / "b.ply", THREE[1], "--poses-out", tmp_path / "poses", "-q")
    _one_line_error(run, "b.ply", "a.ply", "same file")
    assert not (tmp_path / "poses").exists()


def test_register_refuses_two_scans_of_one_name_in_a_manifest(cli, tmp_path):
    rows = [{"path": str(THREE[0]), "name": "same"}, {"path": str(THREE[1]), "name": "same"}, {"path": str(THREE[2])}]
    (tmp_path / "scans.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    run = cli("register", tmp_path / "scans.jsonl", "--poses-out", tmp_path / "poses", "-q")
    _one_line_error(run, "scan_0.ply", "scan_1.ply", "'same'")
    assert not (tmp_path / "poses").exists()


# --- malformed initial poses ----------------------------------------------------------------------

_EYE = np.eye(4).tolist()


@pytest.mark.parametrize(
    "pose, fragment",
    [
        (np.eye(3).tolist(), "not a 4x4 matrix"),
        (np.zeros((4, 4)).tolist(), "last row"),
        (np.diag([0.0, 0.0, 0.0, 1.0]).tolist(), "determinant"),
        ("abc", "not a matrix of numbers"),
        ([["a", "b", "c", "d"]] * 4, "not a matrix of numbers"),
        ([[float("nan")] * 4] * 4, "NaN"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 2]], "last row"),
        (np.diag([2.0, 2.0, 2.0, 1.0]).tolist(), "not a rigid pose"),
    ],
)
def test_register_refuses_a_malformed_initial_pose_naming_file_and_scan(cli, tmp_path, pose, fragment):
    document = {"scans": [{"name": "scan_0", "pose": _EYE}, {"name": "scan_1", "pose": pose}]}
    document["scans"].append({"name": "scan_4", "pose": _EYE})
    (tmp_path / "poses.json").write_text(json.dumps(document, allow_nan=True))
    run = cli("register", *THREE, "--init-poses", tmp_path / "poses.json", "-q")
    _one_line_error(run, "poses.json", "scan scan_1", fragment)


def test_register_refuses_initial_poses_nested_past_any_depth(cli, tmp_path):
    (tmp_path / "poses.json").write_text("[" * 100_000 + "]" * 100_000)
    run = cli("register", *THREE, "--init-poses", tmp_path / "poses.json", "-q")
    _one_line_error(run, "poses.json", "nested too deep")


def test_register_refuses_a_folder_of_two_dimensional_poses(cli, tmp_path):
    folder = tmp_path / "poses"
    folder.mkdir()
    for name in ("scan_0", "scan_1", "scan_4"):
        (folder / f"{name}.txt").write_text("1 0 0\n0 1 0\n0 0 1\n")
    run = cli("register", *THREE, "--init-poses", folder, "-q")
    _one_line_error(run, "scan_0.txt", "scan scan_0", "4x4")


def test_register_refuses_a_folder_pose_that_is_text(cli, tmp_path):
    folder = tmp_path / "poses"
    folder.mkdir()
    for name in ("scan_0", "scan_1", "scan_4"):
        (folder / f"{name}.txt").write_text("a pose\n")
    run = cli("register", *THREE, "--init-poses", folder, "-q")
    _one_line_error(run, "scan_0.txt", "scan scan_0")


# --- Ctrl-C -----------------------------------------------------------------------------------------


def _align_interrupted(folder, delay: float | None):
    import signal
    import subprocess
    import sys
    import time

    args = [sys.executable, "-m", "pointalign", "align", *THREE[:2]]
    args += ["-o", folder / "out.ply", "-q"]
    restore = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731  (a background shell ignores it)
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=restore)
    if delay is not None:
        time.sleep(delay)
        process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    return process.returncode, err.decode()


@pytest.mark.long
def test_ctrl_c_during_align_exits_130_and_leaves_nothing(tmp_path):
    import time

    started = time.monotonic()
    code, err = _align_interrupted(tmp_path, None)  # not interrupted: how long a run takes here
    assert code == 0, err
    whole = time.monotonic() - started
    (tmp_path / "out.ply").unlink()
    for fraction in (0.3, 0.6, 0.9):  # the interpreter's state differs along the run
        code, err = _align_interrupted(tmp_path, fraction * whole)
        if code == 0:  # finished before the signal: a fast machine
            (tmp_path / "out.ply").unlink()
            continue
        assert code == 130, (fraction, code, err)
        assert "Traceback" not in err and os.listdir(tmp_path) == [], (fraction, err, os.listdir(tmp_path))


def test_ctrl_c_inside_a_native_import_is_an_interruption_not_a_bug(cli, tmp_path, monkeypatch):
    """Ctrl-C while pybind11 initialises a module (open3d) surfaces as ImportError("initialization failed")
    caused by the KeyboardInterrupt: still an interruption (130), with nothing left."""
    import pointalign.pipeline.clouds.global_registration as registration

    def interrupted_import(first, second):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(registration, "_side_by_side", interrupted_import)
    run = cli("align", *THREE[:2], "-o", tmp_path / "out.ply", "-q")
    assert run.code == 130, run.err
    assert "Traceback" not in run.err and os.listdir(tmp_path) == []


# --- batch: nothing finished is lost, no worker outlives the batch -------------------------------------


def _batch_folder(folder, fast: int = 1, slow: int = 1):
    """A manifest of ``fast`` rows that finish at once and ``slow`` rows that run for minutes (RANSAC on
    pairs without consensus, to 1e8 iterations), in that order. 20 000 pairs: among 200 the search rules out a
    consensus chance cannot explain after some 10^6 samples and stops (core/robust/ransac.py); among 20 000 that takes
    some 10^12, beyond the budget."""
    rng = np.random.default_rng(0)
    pairs = rng.normal(size=(20_000, 6))
    np.savetxt(folder / "slow.csv", pairs, delimiter=",", header="sx,sy,sz,tx,ty,tz", comments="")
    shutil.copy(SAMPLE_DATA / "control_points_3d.csv", folder / "fast.csv")
    lines = ["pairs,name,ransac,threshold,max_iterations"]
    lines += [f"fast.csv,fast{i},,," for i in range(fast)]
    lines += [f"slow.csv,slow{i},true,0.0001,100000000" for i in range(slow)]
    (folder / "m.csv").write_text("\n".join(lines) + "\n")
    return folder / "m.csv"


def _start_batch(batches, manifest, *options):
    import subprocess
    import sys

    args = [sys.executable, "-m", "pointalign", "batch", manifest, *map(str, options)]
    batch = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    batches.append(batch)
    return batch


def _wait_for(condition, timeout: float = 120.0) -> None:
    import time

    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def _rows(path) -> list[str]:
    return [json.loads(line)["name"] for line in path.read_text().splitlines()] if path.exists() else []


def _children(pid: int) -> list[int]:
    """The batch's worker processes (not multiprocessing's resource tracker)."""
    import subprocess

    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    workers = []
    for child in map(int, found):
        try:
            with open(f"/proc/{child}/cmdline", "rb") as handle:
                if b"spawn_main" in handle.read():
                    workers.append(child)
        except FileNotFoundError:
            pass
    return workers


@pytest.fixture
def batches():
    """Batches started by a test, killed at its end whatever happened (with their workers)."""
    started = []
    yield started
    import signal

    for batch in started:
        workers = _children(batch.pid)
        if batch.poll() is None:
            batch.kill()
            batch.communicate()
        for worker in workers:
            try:
                os.kill(worker, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("jobs", [1, 2])
def test_batch_stopped_by_sigterm_keeps_its_finished_rows(batches, tmp_path, jobs):
    import signal

    manifest = _batch_folder(tmp_path, fast=2, slow=2)
    results = tmp_path / "results.jsonl"
    batch = _start_batch(batches, manifest, "--results", results, "--jobs", jobs)
    _wait_for(lambda: len(_rows(tmp_path / "results.jsonl.partial")) == 2)  # the fast rows are on disk at once
    batch.send_signal(signal.SIGTERM)
    _, err = batch.communicate(timeout=120)
    assert batch.returncode == 143, err
    assert "Traceback" not in err and "2 of 4 rows had finished" in err, err
    assert _rows(results) == ["fast0", "fast1"]
    assert sorted(os.listdir(tmp_path)) == ["fast.csv", "m.csv", "results.jsonl", "slow.csv"]


def test_batch_killed_by_sigkill_leaves_its_finished_rows_and_no_orphan_worker(batches, tmp_path):
    manifest = _batch_folder(tmp_path, fast=1, slow=2)
    batch = _start_batch(batches, manifest, "--results", tmp_path / "results.jsonl", "--jobs", 2)
    _wait_for(lambda: len(_rows(tmp_path / "results.jsonl.partial")) == 1 and len(_children(batch.pid)) == 2)
    workers = _children(batch.pid)
    batch.kill()
    batch.communicate(timeout=60)
    _wait_for(lambda: not any(_alive(w) for w in workers), timeout=60)  # the kernel stops them with the parent
    assert _rows(tmp_path / "results.jsonl.partial") == ["fast0"]


def test_batch_a_worker_killed_mid_row_fails_that_row_and_the_batch_goes_on(batches, tmp_path):
    import signal

    manifest = _batch_folder(tmp_path, fast=0, slow=1)
    with open(manifest, "a") as handle:
        handle.write("fast.csv,after,,,\n")
    results = tmp_path / "results.jsonl"
    batch = _start_batch(batches, manifest, "--results", results, "--row-timeout", 100000)
    _wait_for(lambda: len(_children(batch.pid)) == 1)
    import time

    time.sleep(2.0)  # the worker is into the slow row
    os.kill(_children(batch.pid)[0], signal.SIGTERM)
    _, err = batch.communicate(timeout=300)
    assert batch.returncode == 70, err
    assert "Traceback" not in err and "Terminated" not in err, err
    records = [json.loads(line) for line in results.read_text().splitlines()]
    assert [r["status"] for r in records] == ["error", "ok"]
    assert "killed by SIGTERM" in records[0]["error"]["message"]


@pytest.mark.parametrize("options", [["--jobs", "3"], ["--jobs", "2", "-q"], ["--row-timeout", "600", "-q"]])
@pytest.mark.long
def test_batch_idle_workers_end_silently(batches, tmp_path, options):
    manifest = _batch_folder(tmp_path, fast=4, slow=0)
    for _ in range(3):  # the race with the last row's end is narrow: try it a few times
        batch = _start_batch(batches, manifest, *options)
        _, err = batch.communicate(timeout=300)
        assert batch.returncode == 0, err
        assert "Traceback" not in err and "Terminated" not in err, err


def test_batch_a_row_whose_source_is_a_fifo_fails_without_holding_the_batch(tmp_path):
    import subprocess
    import sys

    os.mkfifo(tmp_path / "stream.csv")
    shutil.copy(THREE[0], tmp_path / "b.ply")
    shutil.copy(SAMPLE_DATA / "control_points_3d.csv", tmp_path / "fast.csv")
    (tmp_path / "m.csv").write_text("source,target,pairs\nstream.csv,b.ply,\n,,fast.csv\n")
    args = [sys.executable, "-m", "pointalign", "batch", tmp_path / "m.csv", "--results", tmp_path / "r.jsonl"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    records = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records] == ["error", "ok"]
    assert "stream.csv: not a regular file (FIFO)" in records[0]["error"]["message"]


# --- a full disk ----------------------------------------------------------------------------------------


@pytest.fixture
def full_disk(monkeypatch, tmp_path):
    """Every temporary file (beside an output, or pye57's own in TMPDIR) lands on /dev/full: each write fails
    with ENOSPC, as on a full disk. Returns the temporary folder, to check that nothing is left there."""
    import tempfile

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    real = tempfile.mkstemp
    folder = tmp_path / "tmp"
    folder.mkdir()

    def on_full_disk(*args, **kwargs):
        fd, path = real(*args, **kwargs)
        os.close(fd)
        os.unlink(path)
        os.symlink("/dev/full", path)
        return os.open(path, os.O_WRONLY), path

    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    monkeypatch.setattr(tempfile, "mkstemp", on_full_disk)
    return folder


@pytest.mark.parametrize("name", ["out.e57", "out.ply", "out.las", "out.pcd", "out.xyz"])
def test_a_write_to_a_full_disk_is_exit_2_with_nothing_left(cli, tmp_path, full_disk, name):
    if name.endswith(".las"):
        pytest.importorskip("laspy")
    (tmp_path / "T.txt").write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    out = tmp_path / "out"
    out.mkdir()
    run = cli("apply", tmp_path / "T.txt", THREE[0], "-o", out / name)
    _one_line_error(run, name, "cannot write")
    assert os.listdir(out) == [] and os.listdir(full_disk) == []


# --- COPC hierarchies and LAZ headers that lie ------------------------------------------------------------


def _run_limited(args, address_space: int | None = None, timeout: float = 120.0):
    """``python -m pointalign ARGS`` in a child, optionally under an address-space limit (soft and hard, so
    that the decoders it starts get no more); a hang is a failure, not a stuck test."""
    import resource
    import subprocess
    import sys

    def limit() -> None:
        if address_space is not None:
            resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))

    try:
        done = subprocess.run(
            [sys.executable, "-m", "pointalign", *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=limit,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"pointalign {args[0]} still running after {timeout:g} s")
    return done


def _copc_pair(folder):
    pytest.importorskip("lazrs")
    from pointalign.io.clouds.formats import read_cloud
    from tests.copc_writer import write_copc

    paths = []
    for name in ("scan_a", "scan_b"):
        path = folder / f"{name}.copc.laz"
        write_copc(path, read_cloud(str(SAMPLE_DATA / f"{name}.ply")).points)
        paths.append(path)
    return paths


def _hierarchy(path):
    """(bytes, offset of the COPC info record, offset of the root page's first entry)."""
    import struct

    data = bytearray(path.read_bytes())
    info = struct.unpack_from("<H", data, 94)[0] + 54
    root = struct.unpack_from("<3d2d2Q", data, info)[5]
    return data, info, root


def _mutate_copc(path, how: str) -> None:
    import struct

    data, info, root = _hierarchy(path)
    size = struct.unpack_from("<Q", data, info + 48)[0]
    if how == "cycle":  # the last node's entry points back at the root page
        struct.pack_into("<Qii", data, root + size - 16, root, size, -1)
    elif how == "huge page":  # a child page of 2 GB
        struct.pack_into("<Qii", data, root + size - 16, root + 32, 2**31 - 32, -1)
    elif how == "huge root":  # the root page claims 2 GB
        struct.pack_into("<Q", data, info + 48, 2**31)
    elif how == "empty root":  # the root node holds no points
        struct.pack_into("<i", data, root + 28, 0)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    "how, fragment",
    [("cycle", "reached twice"), ("huge page", "does not fit"), ("huge root", "does not fit"), ("empty root", None)],
)
def test_a_copc_hierarchy_that_lies_is_refused_without_hanging_or_allocating(tmp_path, how, fragment):
    source, target = _copc_pair(tmp_path)
    _mutate_copc(source, how)
    args = ["align", source, target, "--memory-budget", "12M", "--out-of-core", "always", "--chunk-points", "3000"]
    done = _run_limited([*args, "-q"], address_space=3 << 30)
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr, done.stderr
    if fragment is None:  # a root without points is still a LAZ file: read as one
        assert done.returncode == 0, done.stderr
        return
    assert done.returncode == 2, done.stderr
    assert fragment in done.stderr and "scan_a.copc.laz: COPC hierarchy" in done.stderr, done.stderr


def test_a_laz_header_claiming_3e8_points_is_refused_before_decoding(tmp_path):
    import struct

    laspy = pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    from pointalign.io.clouds.formats import read_cloud

    points = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = np.full(3, 0.001), np.floor(points.min(axis=0))
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    las.write(str(tmp_path / "a.laz"))
    data = bytearray((tmp_path / "a.laz").read_bytes())
    struct.pack_into("<I", data, 107, 300_000_000)  # the legacy point count of a LAS 1.2 header
    (tmp_path / "lie.laz").write_bytes(bytes(data))
    done = _run_limited(["info", tmp_path / "lie.laz"], address_space=3 << 30)
    assert done.returncode == 2, done.stderr
    assert "lie.laz: LAZ header: 300000000 points, but its chunk table holds at most" in done.stderr, done.stderr


# --- an address-space limit ---------------------------------------------------------------------------


def test_a_big_csv_under_an_address_space_limit_is_refused_with_what_it_needs(tmp_path):
    rng = np.random.default_rng(0)
    points = np.round(rng.uniform(0, 100, size=(300_000, 3)), 4).tolist()
    text = "x,y,z\n" + "\n".join(",".join(map(repr, row)) for row in points) + "\n"  # 7 MB: polars reads it
    (tmp_path / "big.csv").write_text(text)
    (tmp_path / "T.txt").write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    args = ["apply", tmp_path / "T.txt", tmp_path / "big.csv", "-o", tmp_path / "out.ply"]
    done = _run_limited(args, address_space=1 << 30)  # polars' own threads cannot start in 1 GB here
    assert done.returncode == 2, done.stderr[-2000:]
    assert "big.csv: not enough memory for about 299," in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out.ply").exists()
    done = _run_limited(args, address_space=4 << 30)  # room enough: no refusal
    assert done.returncode == 0, done.stderr[-2000:]


def test_a_memory_error_is_exit_2_naming_the_way_out(cli, tmp_path, monkeypatch):
    from pointalign.core.geometry.transform import Transform

    def out_of_memory(self, points):
        raise MemoryError()

    monkeypatch.setattr(Transform, "apply", out_of_memory)
    (tmp_path / "T.txt").write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", tmp_path / "T.txt", THREE[0], "-o", tmp_path / "out.ply")
    _one_line_error(run, "not enough memory", "--out-of-core")
    assert not (tmp_path / "out.ply").exists()


# --- standard output that refuses the write ----------------------------------------------------------


def _to_full_stdout(*args: str):
    import subprocess
    import sys

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    with open("/dev/full", "w") as full:
        return subprocess.run(
            [sys.executable, "-m", "pointalign", *args], stdout=full, stderr=subprocess.PIPE, text=True, timeout=120
        )


FULL = "standard output: cannot write (No space left on device)"


@pytest.mark.parametrize("extra", [["--json"], ["-t", "-"]], ids=["json", "transform"])
def test_a_standard_output_that_refuses_the_write_is_exit_2_with_nothing_left(tmp_path, extra):
    """`> /dev/full` (a full disk or quota under a redirect): one line naming standard output, exit 2, no
    traceback, and the file the command wrote is removed (the command failed). It was exit 70 with two
    tracebacks (the result's write, then the error document's)."""
    out = tmp_path / "residuals.csv"
    pairs = str(SAMPLE_DATA / "control_points_3d.csv")
    run = _to_full_stdout("align", pairs, "--residuals-out", str(out), *extra)
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr, run.stderr
    assert run.stderr.strip().splitlines()[-1] == f"pointalign: error: {FULL}"
    assert not out.exists()


def test_an_error_document_that_cannot_be_written_keeps_the_error_and_its_exit_code(tmp_path):
    """A usage error with --json whose error document meets a full standard output: still exit 2 and the
    usage error's one line (the failed write said beside it), no traceback."""
    run = _to_full_stdout("align", str(SAMPLE_DATA / "control_points_3d.csv"), "-o", str(tmp_path / "m.ply"), "--json")
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr, run.stderr
    assert "-o/--output writes the moved source cloud" in run.stderr and FULL in run.stderr, run.stderr
