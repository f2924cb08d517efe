"""``pointalign register`` on real scan sets (../shared/realdata; skipped when it is absent), from the CLI."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.transforms import format_matrix
from tests.conftest import REALDATA, needs_realdata

pytestmark = [needs_realdata(), pytest.mark.realdata, pytest.mark.long]  # full registrations of real scans

BUNNY = REALDATA / "stanford_bunny_scans"
DRAGON = REALDATA / "dragon_stand"
# docs/register.md's tables: each scan's error (degrees, mm) from its true pose relative to the reference,
# with default settings; the tests allow 0.05 degrees and 0.15 mm above them.
DRAGON_TABLE = {
    "dragonStandRight_0": (0.0, 0.0),
    "dragonStandRight_24": (0.083, 0.349),
    "dragonStandRight_48": (0.081, 0.667),
    "dragonStandRight_72": (0.202, 1.389),
    "dragonStandRight_96": (0.326, 1.843),
}
BUNNY_TABLE = {
    "bun000": (0.0, 0.0),
    "bun045": (0.096, 0.074),
    "bun090": (0.194, 0.154),
    "bun180": (0.375, 0.476),
    "bun270": (0.139, 0.396),
    "bun315": (0.032, 0.107),
    "chin": (0.085, 0.222),
    "ear_back": (0.393, 0.609),
    "top2": (0.317, 0.742),
    "top3": (0.179, 0.222),
}
# Unordered: not the order of bun.conf, nor sorted by angle.
TEN = ["top3", "bun180", "chin", "bun000", "ear_back", "bun270", "bun045", "top2", "bun315", "bun090"]


def _bunny_truth() -> dict[str, np.ndarray]:
    poses = next(iter(json.loads((BUNNY / "bun_conf_as_matrices.json").read_text()).values()))
    return {name[:-4]: np.array(m) for name, m in poses.items()}


def _dragon_truth() -> dict[str, np.ndarray]:
    """dragonStandRight.conf with the bunny's convention: p_world = R(q)^T p_scan + t, q = (qx, qy, qz, qw)."""
    from scipy.spatial.transform import Rotation

    poses = {}
    for line in (DRAGON / "dragonStandRight.conf").read_text().splitlines():
        fields = line.split()
        if fields and fields[0] == "bmesh":
            pose = np.eye(4)
            pose[:3, :3] = Rotation.from_quat([float(v) for v in fields[5:9]]).as_matrix().T
            pose[:3, 3] = [float(v) for v in fields[2:5]]
            poses[fields[1][:-4]] = pose
    return poses


def _errors(doc: dict, truth: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    """Each scan's (degrees, metres) from its true pose relative to the reference."""
    reference = truth[doc["reference"]]
    out = {}
    for scan in doc["scans"]:
        expected = Transform.from_matrix(np.linalg.inv(reference) @ truth[scan["name"]])
        found = Transform.from_matrix(scan["pose"])
        out[scan["name"]] = (
            rotation_difference_deg(found, expected),
            float(np.linalg.norm(found.translation - expected.translation)),
        )
    return out


def _check_merged(cli, merged_path, folder, count):
    """Every scan of the merged cloud lies on the others: `pointalign check` of it against the rest."""
    merged = read_cloud(str(merged_path))
    index = merged.attributes["scan"]
    assert sorted(set(index.tolist())) == list(range(count))
    for k in range(count):
        (folder / "one.ply").write_bytes(cloud_bytes("one.ply", merged.select(index == k)))
        (folder / "rest.ply").write_bytes(cloud_bytes("rest.ply", merged.select(index != k)))
        run = cli(
            "check", folder / "one.ply", folder / "rest.ply", "--inlier-distance", "0.001",
            "--min-inlier-ratio", "0.3", "--max-rmse", "0.0006", "--json", "-q",
        )  # fmt: skip
        assert run.code == 0, (k, run.err)


def test_four_bunny_scans_within_1_degree_and_2_mm(cli, tmp_path):
    scans = [BUNNY / f"{n}.ply" for n in ("chin", "bun315", "bun000", "bun045")]
    run = cli("register", *scans, "--reference", "bun000", "-o", tmp_path / "m.ply", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    for name, (degrees, metres) in _errors(doc, _bunny_truth()).items():
        assert degrees < 1.0 and metres < 0.002, name
    _check_merged(cli, tmp_path / "m.ply", tmp_path, 4)


def test_ten_bunny_scans_unordered_within_1_degree_and_2_mm(cli, tmp_path):
    scans = [BUNNY / f"{n}.ply" for n in TEN]
    run = cli("register", *scans, "--reference", "bun000", "-o", tmp_path / "m.ply", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["disconnected"] == []
    errors = _errors(doc, _bunny_truth())
    assert set(errors) == set(BUNNY_TABLE)
    for name, (degrees, metres) in errors.items():
        assert degrees < 1.0 and metres < 0.002, name
        table_degrees, table_mm = BUNNY_TABLE[name]
        assert degrees <= table_degrees + 0.05 and metres * 1000 <= table_mm + 0.15, (name, degrees, metres)
    _check_merged(cli, tmp_path / "m.ply", tmp_path, 10)


def test_five_dragon_scans_within_1_degree_and_2_mm(cli):
    """Defaults, the first scan (dragonStandRight_0) the reference; every scan within its row of the table
    in docs/register.md (the .conf is itself an alignment: ICP started at it moves each neighbouring pair
    0.08-0.14 degrees, so the far end carries about 0.3 degrees whatever the registration)."""
    scans = sorted(DRAGON.glob("dragonStandRight_*.ply"), key=lambda p: int(p.stem.split("_")[1]))
    run = cli("register", *scans, "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["reference"] == "dragonStandRight_0" and doc["disconnected"] == []
    errors = _errors(doc, _dragon_truth())
    assert set(errors) == set(DRAGON_TABLE)
    for name, (degrees, metres) in errors.items():
        assert degrees < 1.0 and metres < 0.002, name
        table_degrees, table_mm = DRAGON_TABLE[name]
        assert degrees <= table_degrees + 0.05 and metres * 1000 <= table_mm + 0.15, (name, degrees, metres)


def test_a_scan_of_another_object_is_left_unconnected(cli):
    bunny = [BUNNY / f"{n}.ply" for n in ("bun000", "bun045", "bun315")]
    stranger = DRAGON / "dragonStandRight_0.ply"
    failed = cli("register", *bunny, stranger, "-q")
    assert failed.code == 1 and "dragonStandRight_0" in failed.err
    run = cli("register", *bunny, stranger, "--allow-disconnected", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["disconnected"] == ["dragonStandRight_0"]
    assert {s["source"] for s in doc["skipped"]} == {"dragonStandRight_0"}
    alone = json.loads(cli("register", *bunny, "--json", "-q").out)
    assert [s["pose"] for s in doc["scans"][:3]] == [s["pose"] for s in alone["scans"]]


def test_sequential_sweep_with_a_wrong_initial_pose_is_corrected(cli, tmp_path):
    truth = _dragon_truth()
    scans = sorted(DRAGON.glob("dragonStandRight_*.ply"), key=lambda p: int(p.stem.split("_")[1]))
    poses = tmp_path / "init"
    poses.mkdir()
    wrong = Transform(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([0.05, 0.0, 0.02]))
    for path in scans:
        pose = truth[path.stem] if path.stem != "dragonStandRight_72" else wrong.matrix @ truth[path.stem]
        (poses / f"{path.stem}.txt").write_text(format_matrix(pose))
    run = cli("register", *scans, "--pairs", "sequential", "--window", "1", "--init-poses", poses, "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["reference"] == "dragonStandRight_0"
    assert doc["pairs"]["rule"].startswith("sequential, window 1; ")
    for name, (degrees, metres) in _errors(doc, truth).items():
        assert degrees < 1.0 and metres < 0.002, name


def test_shuffled_dragon_whose_candidates_miss_the_bridges_connects_and_a_bunny_scan_stays_out(cli):
    """Issue #23's case in small: the candidates (each scan's nearest by shape) leave the dragon in two groups
    ({0, 24, 48} and {72, 96}); a pair that joins them is registered before anything is called disconnected,
    and the bunny scan among them (the negative control) is tried against every group and left out."""
    order = ["dragonStandRight_72", "dragonStandRight_0", "dragonStandRight_96", "dragonStandRight_24"]
    scans = [DRAGON / f"{n}.ply" for n in order[:3]] + [BUNNY / "bun000.ply"]
    scans += [DRAGON / f"{n}.ply" for n in (*order[3:], "dragonStandRight_48")]
    run = cli("register", *scans, "--reference", "dragonStandRight_0", "--max-pairs", "2", "--window", "1",
              "--allow-disconnected", "--json", "-q")  # fmt: skip
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    groups = {s["name"]: {s["name"]} for s in doc["scans"]}
    for edge in doc["edges"]:
        if edge["stage"] == "candidate":
            joined = groups[edge["source"]] | groups[edge["target"]]
            for name in joined:
                groups[name] = joined
    assert groups["dragonStandRight_0"] != groups["dragonStandRight_72"]  # the candidates alone: two groups
    assert any(e["stage"] == "bridge" for e in doc["edges"])
    assert doc["disconnected"] == ["bun000"]
    assert not any("bun000" in (e["source"], e["target"]) for e in doc["edges"])
    tried = {
        s["source"] if s["target"] == "bun000" else s["target"]
        for s in doc["skipped"]
        if "bun000" in (s["source"], s["target"])
    }
    assert groups["dragonStandRight_0"] & tried and groups["dragonStandRight_72"] & tried  # one of each group
    for name, (degrees, metres) in _errors(
        {**doc, "scans": [s for s in doc["scans"] if s["pose"] is not None]}, _dragon_truth()
    ).items():
        assert degrees < 1.0 and metres < 0.002, name
