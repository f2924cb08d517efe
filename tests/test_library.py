"""The library behaves as the CLI does: same defaults, same inputs, only PointAlignError on failure."""

from __future__ import annotations

import json
from dataclasses import fields

import pointalign
from pointalign.pipeline.options import AlignOptions

from .conftest import random_rotation, write_pairs


def _cli_defaults() -> dict[str, object]:
    from pointalign.cli import commands  # noqa: F401  (registers the commands)
    from pointalign.cli.main import cli

    command = cli.commands["align"]
    return {p.name: p.default for p in command.params if p.name}


def test_library_and_cli_share_every_default():
    cli_defaults = _cli_defaults()
    options = {f.name: f.default for f in fields(AlignOptions)}
    shared = [
        n
        for n in options
        if n in cli_defaults and isinstance(options[n], (int, float, str)) and not isinstance(options[n], bool)
    ]
    assert {"max_iterations", "confidence", "seed", "icp_iterations", "model", "pairing", "match_ratio"} <= set(shared)
    for name in shared:
        assert cli_defaults[name] == options[name], name
    import inspect

    core = inspect.signature(pointalign.core.ransac.ransac).parameters
    assert core["max_iterations"].default == options["max_iterations"] == cli_defaults["max_iterations"]
    assert core["confidence"].default == options["confidence"]


def test_library_ransac_budget_is_the_clis(cli, tmp_path, rng):
    x = rng.uniform(-10, 10, (60, 3))
    y = x @ random_rotation(rng, 3).T + 2.0
    y[40:] = rng.uniform(-10, 10, (20, 3))
    pairs = write_pairs(tmp_path / "p.csv", x, y)
    library = pointalign.align(str(pairs), ransac=True, threshold=0.05).to_dict()
    run = cli("align", pairs, "--ransac", "--threshold", "0.05", "--json", "-q")
    assert run.code == 0, run.err
    from_cli = json.loads(run.out)
    assert library["ransac"]["max_iterations"] == from_cli["ransac"]["max_iterations"] == 10_000_000
    assert library["transform"]["matrix"] == from_cli["transform"]["matrix"]
    assert library["ransac"]["iterations"] == from_cli["ransac"]["iterations"]
