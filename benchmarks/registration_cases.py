"""The cases of benchmarks/bench_registration.py and how an answer is judged: every real pair of
../shared/realdata with ground truth, and every negative control of tests/negative_controls.py."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO))
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests import negative_controls as nc
from tests.test_realdata_clouds import BUNNY_PAIRS

REALDATA = REPO.parent / "shared" / "realdata"
WRONG_DEG, WRONG_EXTENT = 5.0, 0.05  # the "confident wrong": beyond either


@dataclass
class Case:
    name: str
    source: Path
    target: Path
    truth: np.ndarray | None  # None: no right pose (a refusal is the answer)
    tolerance_deg: float = 5.0
    tolerance_distance: float | None = None  # None: 5 % of the target's extent
    model: str = "rigid"
    extra: tuple[str, ...] = ()
    refuse: bool = False

    @property
    def negative(self) -> bool:
        return self.refuse or self.truth is None


def real_cases() -> list[Case]:
    from pointalign.io.transforms import read_transform

    cases = []
    scans = REALDATA / "stanford_bunny_scans"
    for s, t in BUNNY_PAIRS:
        cases.append(Case(f"{s}->{t}", scans / f"{s}.ply", scans / f"{t}.ply", nc.bunny_truth(s, t), 1.0, 0.002))
    for c in json.loads((REALDATA / "cases.json").read_text())["cases"]:
        cases.append(
            Case(
                c["name"],
                REALDATA / c["source"],
                REALDATA / c["target"],
                np.array(c["T_target_source"]),
                c["tolerance_deg"],
                c["tolerance_distance"],
                c["model"],
            )
        )
    lidar = REALDATA / "small_gicp"
    truth = read_transform(str(lidar / "T_target_source.txt")).matrix
    cases.append(Case("small_gicp_lidar", lidar / "source.ply", lidar / "target.ply", truth, 2.5, 0.2))
    peer = next(c for c in json.loads((REALDATA / "peer_vectors.json").read_text())["cases"] if "office" in c["id"])
    office = np.array(peer["expected"]["T_office1_to_office2"])
    u, _, vt = np.linalg.svd(office[:3, :3])  # the reference is rounded to 4 decimals
    office[:3, :3] = u @ vt
    pcl = REALDATA / "pcl_test"
    cases.append(
        Case("pcl_office_keypoints", pcl / "office1_keypoints.pcd", pcl / "office2_keypoints.pcd", office, 10.0, 1.0)
    )
    # bun0 / bun4 are PCL's voxel-downsampled copies of bun000 / bun045 (README): the Stanford poses apply;
    # PCL's PPF test accepts 0.1 per matrix element (about 5 degrees), 1 cm on a 15 cm bunny here.
    pcl_bunny = nc.bunny_truth("bun000", "bun045")
    cases.append(Case("pcl_bun0->bun4", pcl / "bun0.pcd", pcl / "bun4.pcd", pcl_bunny, 5.0, 0.01))
    return cases


def control_cases(folder: Path) -> list[Case]:
    cases = []
    for control in nc.all_controls():
        source, target = control.write(folder)
        cases.append(Case(control.name, source, target, control.truth, refuse=control.refuse))
    return cases


def errors(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    a, b = Transform.from_matrix(found), Transform.from_matrix(truth)
    return rotation_difference_deg(a, b), float(np.linalg.norm(a.translation - b.translation))


def judge(case: Case, refused: bool, found: np.ndarray | None, extent: float) -> str:
    """right | wrong (a confident answer beyond 5 degrees or 5 % of the extent, or any answer where there is
    no right pose) | inexact (between the case's tolerance and the wrong bounds) | refused | error."""
    if refused:
        return "refused"
    if found is None:
        return "error"
    if case.truth is None:
        return "wrong"
    rotation, translation = errors(found, case.truth)
    tolerance = case.tolerance_distance if case.tolerance_distance is not None else WRONG_EXTENT * extent
    if rotation <= case.tolerance_deg and translation <= tolerance:
        return "right"  # also on a control whose honest answer is a refusal (a 5 % crop): right is not wrong
    if case.refuse or rotation > WRONG_DEG or translation > WRONG_EXTENT * extent:
        return "wrong"
    return "inexact"
