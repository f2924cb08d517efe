"""The surfaces issue #25 added to the fuzz corpus: E57, trajectories (TUM, KITTI, EuRoC), grey PNG images and
FIFOs, and the edits that reach past their checksums (an E57's XML is paged and CRC-32C'd anew, a PNG's chunk
CRCs are recomputed), so that a mutation tests the reader, not only the checksum."""

from __future__ import annotations

import io
import random
import re
import struct
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..e57_files import with_xml, write_e57

SAMPLE_DATA = Path(__file__).resolve().parents[2] / "sample_data"
POSES = 40  # a short trajectory: each case aligns it in milliseconds
IMAGE_SIDE = 64

# The most points the E57 seed's binary section holds (the corpus's cloud): reading more is a wrong answer.
E57_POINTS = 150

# What an E57's XML numbers become: counts beyond the binary section (the seed holds 150 points), poses not finite.
E57_NUMBERS = [b"201", b"1000000", b"10000000", b"300000000", b"1000000000", b"-1", b"0", b"1e400"]
E57_NUMBERS += [b"inf", b"INF", b"-inf", b"nan", b"3.5", b"18446744073709551615"]

# Marks a mutation whose file must be refused: exit 0 on it is a wrong answer.
MUST_REFUSE = " [must refuse]"

# The base name of the FIFO surface: no bytes, a named pipe made in the case's folder.
FIFO = "pipe.fifo"


def e57_bytes(points: np.ndarray) -> bytes:
    """A one-scan E57 file of ``points`` (pye57), read back as bytes."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scan.e57"
        write_e57(
            path, [("fuzz scan", points, np.array([1.0, 0, 0, 0]), np.array([0.5, -0.25, 1.0]))]
        )  # a pose to edit
        return path.read_bytes()


def trajectory_files() -> dict[str, bytes]:
    """The first poses of sample_data's estimate, written as TUM, KITTI and EuRoC."""
    from scipy.spatial.transform import Rotation

    rows = np.loadtxt(SAMPLE_DATA / "trajectory_estimate.txt")[:POSES]
    stamps, xyz, q_xyzw = rows[:, 0], rows[:, 1:4], rows[:, 4:8]
    tum = "# timestamp tx ty tz qx qy qz qw\n" + "".join(" ".join(f"{v:.9f}" for v in r) + "\n" for r in rows)
    matrices = Rotation.from_quat(q_xyzw).as_matrix()
    kitti = "".join(
        " ".join(f"{v:.9e}" for v in np.hstack([m, p[:, None]]).ravel()) + "\n"
        for m, p in zip(matrices, xyz, strict=True)
    )
    euroc = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n"
    for t, p, q in zip(stamps, xyz, q_xyzw, strict=True):
        euroc += f"{round(t * 1e9)}," + ",".join(f"{v:.9f}" for v in (*p, q[3], *q[:3])) + "\n"
    return {"traj_tum.txt": tum.encode(), "traj_kitti.txt": kitti.encode(), "traj_euroc.csv": euroc.encode()}


def grey_images() -> dict[str, bytes]:
    """A smooth grey texture and the same texture shifted by (5, 3) pixels: a phase-correlation pair."""
    from PIL import Image
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(0)
    texture = gaussian_filter(rng.uniform(0, 255, (IMAGE_SIDE, IMAGE_SIDE)), 2.0)
    texture = (255 * (texture - texture.min()) / np.ptp(texture)).astype(np.uint8)
    out = {}
    for name, image in (("grey.png", texture), ("grey_shifted.png", np.roll(texture, (5, 3), axis=(0, 1)))):
        buffer = io.BytesIO()
        Image.fromarray(image, mode="L").save(buffer, format="PNG")
        out[name] = buffer.getvalue()
    return out


def mutate_e57(data: bytes, rng: random.Random, mutate: Callable) -> tuple[bytes, str]:
    """Mostly an edit of the XML section from a random place on, the file paged anew (valid CRCs); else raw bytes."""
    if rng.random() < 0.3:
        mutated, how = mutate(data, rng)
        return mutated, "raw " + how
    holder: dict[str, str] = {}

    def edit(xml: str) -> str:
        raw = xml.encode("utf-8")
        numbers = list(re.finditer(rb"-?[0-9][0-9.eE+-]*", raw))  # counts, poses, limits
        pick = rng.random()
        if numbers and pick < 0.5:  # one number replaced: a point count past the binary section, an inf pose
            value = rng.choice(E57_NUMBERS)
            key = [m for m in numbers if _a_lie(raw, m.start(), b"inf") or _a_lie(raw, m.start(), b"201")]
            m = rng.choice(key if key and rng.random() < 0.5 else numbers)  # half at the counts and poses
            holder["how"] = f"xml number@{m.start()} {m.group().decode()}->{value.decode()}"
            holder["how"] += MUST_REFUSE if _a_lie(raw, m.start(), value) else ""
            return (raw[: m.start()] + value + raw[m.end() :]).decode("latin-1")
        if pick < 0.65:  # structures nested deep inside the root
            depth = rng.choice((100, 1000, 30000))
            at = raw.index(b">", raw.index(b"<e57Root")) + 1
            nest = b'<n type="Structure">' * depth + b"</n>" * depth
            holder["how"] = f"xml nested {depth} deep"
            return (raw[:at] + nest + raw[at:]).decode("latin-1")
        start = rng.randrange(len(raw))
        tail, how = mutate(raw[start:], rng)
        holder["how"] = f"xml@{start} {how}"
        return (raw[:start] + tail).decode("latin-1")  # any bytes become text; libE57Format reads it as UTF-8

    return with_xml(data, edit), holder["how"]


def _a_lie(xml: bytes, at: int, value: bytes) -> bool:
    """Whether ``value`` put at ``at`` makes the file one that must be refused: a point count past the binary
    section's 150 points, or a pose coordinate that is not finite."""
    before = xml[:at]
    if before.endswith(b'recordCount="'):
        return value.lstrip(b"-").isdigit() and int(value) > E57_POINTS
    in_pose = any(before.rfind(b"<" + tag) > before.rfind(b"</" + tag) for tag in (b"translation", b"rotation"))
    return in_pose and value.lower().lstrip(b"-") in (b"inf", b"nan", b"1e400")


def must_refuse(mutation: str) -> bool:
    return mutation.endswith(MUST_REFUSE)


def mutate_png(data: bytes, rng: random.Random, mutate: Callable) -> tuple[bytes, str]:
    """Raw edits, then (mostly) every chunk's CRC recomputed, so the decoder sees the edited fields."""
    mutated, how = mutate(data, rng)
    if rng.random() < 0.3:
        return mutated, how
    return _fix_png_crcs(mutated), how + " (CRCs fixed)"


def _fix_png_crcs(data: bytes) -> bytes:
    out, at = bytearray(data[:8]), 8
    while at + 12 <= len(data):
        (length,) = struct.unpack_from(">I", data, at)
        end = at + 12 + length
        if end > len(data):
            break
        body = data[at + 4 : end - 4]
        out += data[at : at + 4] + body + struct.pack(">I", zlib.crc32(body))
        at = end
    return bytes(out + data[at:])
