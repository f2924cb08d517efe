"""The fuzz corpus: valid files of every format pointalign reads, built from sample_data, and their
mutations (bit flips, truncations, insertions, deletions, header edits), all reproducible from a seed."""

from __future__ import annotations

import io
import json
import random
import re
import struct
from pathlib import Path

import numpy as np

from .surfaces import E57_POINTS, FIFO, e57_bytes, grey_images, mutate_e57, mutate_png, trajectory_files

SAMPLE_DATA = Path(__file__).resolve().parents[2] / "sample_data"
POINTS = 150  # a small cloud: each case reads in milliseconds

# What each base file is, and which command reads it: "cloud" (info, and apply into a PLY), "pairs" (align),
# "transform" (apply), "manifest" (batch).
KINDS = {
    "ascii.ply": "cloud",
    "binary.ply": "cloud",
    "big_endian.ply": "cloud",
    "mesh.ply": "cloud",
    "ascii.pcd": "cloud",
    "binary.pcd": "cloud",
    "compressed.pcd": "cloud",
    "cloud.xyz": "cloud",
    "cloud.csv": "cloud",
    "cloud.npy": "cloud",
    "mesh.obj": "cloud",
    "mesh.off": "cloud",
    "mesh.stl": "cloud",
    "mesh.glb": "cloud",
    "cloud.las": "cloud",
    "cloud.laz": "cloud",
    "pairs.csv": "pairs",
    "pairs.npy": "pairs",
    "T.txt": "transform",
    "T.json": "transform",
    "T.npy": "transform",
    "manifest.csv": "manifest",
    "manifest.jsonl": "manifest",
    "scan.e57": "cloud",
    "traj_tum.txt": "trajectory",
    "traj_kitti.txt": "trajectory",
    "traj_euroc.csv": "trajectory",
    "grey.png": "image",
    FIFO: "fifo",
}
# The base files before issue #25: the cases found then are numbered over these names.
ISSUE_11_NAMES = sorted(list(KINDS)[:23])
# The surface each base file belongs to: the rows of ``make fuzz``'s table.
SURFACES = {
    **dict.fromkeys(("ascii.ply", "binary.ply", "big_endian.ply"), "PLY"),
    **dict.fromkeys(("ascii.pcd", "binary.pcd", "compressed.pcd"), "PCD"),
    **dict.fromkeys(("cloud.xyz", "cloud.csv"), "text cloud"),
    "cloud.npy": "NPY cloud",
    **dict.fromkeys(("mesh.ply", "mesh.obj", "mesh.off", "mesh.stl", "mesh.glb"), "mesh"),
    **dict.fromkeys(("cloud.las", "cloud.laz"), "LAS/LAZ"),
    **dict.fromkeys(("pairs.csv", "pairs.npy"), "pairs"),
    **dict.fromkeys(("T.txt", "T.json", "T.npy"), "transform"),
    **dict.fromkeys(("manifest.csv", "manifest.jsonl"), "manifest"),
    "scan.e57": "E57",
    **dict.fromkeys(("traj_tum.txt", "traj_kitti.txt", "traj_euroc.csv"), "trajectory"),
    "grey.png": "image",
    FIFO: "FIFO",
}

# Numbers that header edits put in place of a header's numbers.
HOSTILE_NUMBERS = [
    b"-1",
    b"0",
    b"1",
    b"2",
    b"255",
    b"65535",
    b"4294967295",
    b"2147483648",
    b"100000000000",
    b"999999999999",
    b"9223372036854775808",
    b"1e400",
    b"nan",
    b"-0",
    b"3.5",
]
HOSTILE_WORDS = [b"list", b"uchar", b"char", b"end_header", b"binary_compressed", b"ascii", b"x", b"_", b"[red]"]
HOSTILE_WORDS += [b"\x1b", b"{", b"null"]


def _lzf_literals(raw: bytes) -> bytes:
    """A valid LZF stream of literal runs only (what liblzf writes for data it cannot compress)."""
    out = bytearray()
    for start in range(0, len(raw), 32):
        chunk = raw[start : start + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def _pcd_header(count: int, data: str) -> bytes:
    return (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        f"WIDTH {count}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {count}\nDATA {data}\n"
    ).encode()


def build_corpus(folder: Path) -> dict[str, Path]:
    """Write every base file into ``folder``; {name: path}."""
    import trimesh

    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes, read_cloud

    folder.mkdir(parents=True, exist_ok=True)
    scan = read_cloud(str(SAMPLE_DATA / "scan_a.ply"))
    rng = np.random.default_rng(0)
    keep = np.sort(rng.choice(scan.count, POINTS, replace=False))
    points = scan.points[keep]
    intensity = rng.uniform(0, 1, POINTS).astype(np.float32)
    cloud = Cloud(points, {"intensity": intensity})
    files: dict[str, bytes] = {}
    for name in ("binary.ply", "cloud.xyz", "cloud.csv", "cloud.npy", "cloud.las", "cloud.laz", "binary.pcd"):
        files[name] = cloud_bytes(str(folder / name), cloud)
    rows = "".join(
        f"{x!r} {y!r} {z!r} {i!r}\n" for (x, y, z), i in zip(points.tolist(), intensity.tolist(), strict=True)
    )
    header = "ply\nformat {} 1.0\ncomment fuzz base\nelement vertex {}\nproperty double x\nproperty double y\n"
    header += "property double z\nproperty float intensity\n"
    files["ascii.ply"] = (header.format("ascii", POINTS) + "end_header\n" + rows).encode()
    record = np.empty(POINTS, dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("intensity", ">f4")])
    for k, a in enumerate("xyz"):
        record[a] = points[:, k]
    record["intensity"] = intensity
    files["big_endian.ply"] = (header.format("binary_big_endian", POINTS) + "end_header\n").encode() + record.tobytes()
    mesh = trimesh.creation.icosphere(subdivisions=1)
    mesh_cloud = Cloud(np.asarray(mesh.vertices), {}, np.asarray(mesh.faces, dtype=np.int64))
    for name in ("mesh.ply", "mesh.obj", "mesh.off", "mesh.stl", "mesh.glb"):
        files[name] = cloud_bytes(str(folder / name), mesh_cloud)
    files["ascii.pcd"] = _pcd_header(POINTS, "ascii") + rows.encode()
    columns = b"".join(np.ascontiguousarray(c, dtype="<f4").tobytes() for c in (*points.T, intensity))
    stream = _lzf_literals(columns)
    files["compressed.pcd"] = _pcd_header(POINTS, "binary_compressed") + struct.pack("<II", len(stream), len(columns))
    files["compressed.pcd"] += stream
    truth = np.loadtxt(SAMPLE_DATA / "control_points_3d_truth.txt")
    files["pairs.csv"] = (SAMPLE_DATA / "control_points_3d.csv").read_bytes()
    from pointalign.io.pairs.correspondences import read_pairs

    pairs = read_pairs(str(SAMPLE_DATA / "control_points_3d.csv"))
    buffer = io.BytesIO()
    np.save(buffer, np.hstack([pairs.source, pairs.target]))
    files["pairs.npy"] = buffer.getvalue()
    files["T.txt"] = (SAMPLE_DATA / "control_points_3d_truth.txt").read_bytes()
    files["T.json"] = json.dumps({"schema": "pointalign.result/1", "transform": {"matrix": truth.tolist()}}).encode()
    buffer = io.BytesIO()
    np.save(buffer, truth)
    files["T.npy"] = buffer.getvalue()
    files["manifest.csv"] = (
        b"# fuzz\nname,pairs,transform_out,model\nrow one,pairs.csv,out1.txt,rigid\nrow two,pairs.npy,,similarity\n"
    )
    files["manifest.jsonl"] = (
        json.dumps({"name": "one", "pairs": "pairs.csv", "transform_out": "out1.txt"})
        + "\n"
        + json.dumps({"name": "two", "pairs": "pairs.npy", "ransac": True, "threshold": "1%", "seed": 3})
        + "\n"
    ).encode()
    assert POINTS == E57_POINTS
    files["scan.e57"] = e57_bytes(points)
    files.update(trajectory_files())
    files.update(grey_images())  # grey_shifted.png: the other image of a phase case, never mutated
    files[FIFO] = b""  # a placeholder: the case makes a named pipe
    paths = {}
    for name, data in files.items():
        path = folder / name
        path.write_bytes(data)
        paths[name] = path
    companions = {"grey_shifted.png"}
    assert set(paths) - companions == set(KINDS), set(KINDS) ^ (set(paths) - companions)
    return {name: path for name, path in paths.items() if name not in companions}


_NUMBER = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")


def mutate(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """One to three random edits of ``data``, and a description of them."""
    done = []
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        op = rng.choice(("flip", "flip", "truncate", "insert", "duplicate", "delete", "number", "number", "word"))
        n = len(data)
        head = min(n, 600)  # headers live at the start: most edits aim there
        at = rng.randrange(max(head, 1)) if rng.random() < 0.7 else rng.randrange(max(n, 1))
        if op == "flip" and n:
            for _ in range(rng.choice((1, 1, 2, 8))):
                i = rng.randrange(n) if rng.random() < 0.3 else rng.randrange(head)
                data = data[:i] + bytes([data[i] ^ (1 << rng.randrange(8))]) + data[i + 1 :]
        elif op == "truncate":
            data = data[: rng.randrange(n + 1)]
        elif op == "insert":
            data = data[:at] + rng.randbytes(rng.choice((1, 4, 12, 64))) + data[at:]
        elif op == "duplicate":
            size = rng.choice((4, 12, 100))
            data = data[:at] + data[at : at + size] + data[at:]
        elif op == "delete":
            data = data[:at] + data[at + rng.choice((1, 4, 12, 100)) :]
        elif op == "number":
            numbers = list(_NUMBER.finditer(data, 0, head))
            if numbers:
                m = rng.choice(numbers)
                data = data[: m.start()] + rng.choice(HOSTILE_NUMBERS) + data[m.end() :]
            else:  # a binary header: a hostile integer over 4 or 8 bytes
                width = rng.choice((4, 8))
                value = rng.choice((0, 1, 0xFF, 0xFFFF, 0xFFFFFFFF, 2**31, 2**63 - 1))
                data = data[:at] + value.to_bytes(8, "little")[:width] + data[at + width :]
        else:
            words = list(re.finditer(rb"[A-Za-z_]+", data[:head]))
            if words:
                m = rng.choice(words)
                data = data[: m.start()] + rng.choice(HOSTILE_WORDS) + data[m.end() :]
        done.append(op)
    return data, "+".join(done)


def case_data(number: int, seed: int, names: list[str], corpus: dict[str, bytes]) -> tuple[str, bytes, str]:
    """(base name, mutated bytes, mutation) of case ``number``: the same for the same seed, whatever else runs."""
    rng = random.Random(f"{seed}:{number}")
    base = names[number % len(names)]
    if base == FIFO:
        return base, b"", "named pipe"
    special = {"scan.e57": mutate_e57, "grey.png": mutate_png}.get(base)
    data, mutation = special(corpus[base], rng, mutate) if special else mutate(corpus[base], rng)
    return base, data, mutation
