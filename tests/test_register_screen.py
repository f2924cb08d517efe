"""The screen of ``register`` (pipeline/many_scans/edges/screen.py): a pair whose surfaces no pose of the screen makes
coincide is refused before the full search (kind ``screened``); the right pairs with the least overlap of the
bunny and the dragon are not (benchmarks/bench_register_screen.py measures every pair of both sets)."""

from __future__ import annotations

import json

import pytest

from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.many_scans.edges.edge import DEFAULT_MIN_OVERLAP
from pointalign.pipeline.many_scans.edges.pair import pair_options, prepare_scans, shared_features
from pointalign.pipeline.many_scans.edges.screen import SCREEN_SHARE, SCREEN_SPREAD, screen_pair
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.options import AlignOptions
from tests.conftest import REALDATA, needs_realdata

BUNNY = REALDATA / "stanford_bunny_scans"
DRAGON = REALDATA / "dragon_stand"

pytestmark = [needs_realdata(), pytest.mark.slow]


def _screen(paths, source: int, target: int):
    """The screen's verdict on paths[source] -> paths[target], the set's voxel from paths[0] (as register)."""
    options = AlignOptions(pairing="features")
    clouds = [read_cloud(str(p)).points for p in paths]
    prepared, voxel = prepare_scans(clouds, 0, options, serial_runner)
    matches = shared_features(prepared[source], prepared[target])[1]
    pair = pair_options(options, voxel, prepared[target])
    return screen_pair(prepared[source], prepared[target], matches, pair, SCREEN_SHARE * DEFAULT_MIN_OVERLAP)


def test_a_pair_whose_surfaces_only_cross_is_screened_out_from_the_cli(cli):
    # ear_back sees the bunny from behind and above, bun000 from the front: the full search takes 36 s to call
    # the pair unverified; the screen's poses overlap a quarter of a grid, but the surfaces only cross there.
    run = cli("register", BUNNY / "bun000.ply", BUNNY / "ear_back.ply", "--allow-disconnected", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["edges"] == [] and doc["disconnected"] == ["ear_back"]
    (skipped,) = doc["skipped"]
    assert skipped["kind"] == "screened", skipped
    assert "makes the surfaces coincide" in skipped["reason"]


@pytest.mark.parametrize(
    ("folder", "names"),
    [
        (DRAGON, ["dragonStandRight_0", "dragonStandRight_72"]),  # 30 % overlap, 72 degrees apart
        (BUNNY, ["bun000", "top3", "bun180"]),  # an edge of fitness 0.25, at --min-overlap's limit
    ],
)
def test_the_right_pairs_with_the_least_overlap_are_not_screened_out(folder, names):
    paths = [folder / f"{n}.ply" for n in names]
    found = _screen(paths, len(paths) - 2, len(paths) - 1) if len(paths) == 3 else _screen(paths, 1, 0)
    assert found is not None and not found.refused
    assert found.best.spread <= SCREEN_SPREAD and found.best.overlap >= SCREEN_SHARE * DEFAULT_MIN_OVERLAP
