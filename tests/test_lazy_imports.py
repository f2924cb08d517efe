"""``align`` of two clouds imports only what it runs: the other commands, the readers and fits of other inputs,
and the fallbacks are imported where they are used (as the no-scipy test of test_nearest.py checks scipy)."""

from __future__ import annotations

import json
import os

from pointalign.cli.lazy_group import COMMANDS

from .import_probe import probe as _probe
from .import_probe import sample_scans as _scans

# Imported by ``align`` of two clouds before (start-up CPU it did not need): now only where they are used.
LAZY = (
    "pointalign.cli.commands.apply_check_commands",
    "pointalign.cli.commands.batch_command",
    "pointalign.cli.commands.demo_command",
    "pointalign.cli.commands.info_command",
    "pointalign.cli.commands.register_command",
    "pointalign.core.robust.correspondence_graph",  # the graph fallback, when every RANSAC pose is refuted
    "pointalign.core.registration.phase",
    "pointalign.core.robust.snooping",  # survey fits of matched pairs
    "pointalign.core.estimators.uncertainty",
    "pointalign.io.pairs.correspondences",  # a file of pairs
    "pointalign.io.clouds.survey_formats.e57",  # an E57 input, or --e57-pose / --e57-scan given
    "pointalign.io.writers.residuals",  # --residuals-out
    "pointalign.io.trajectories.formats",  # a file whose extension a trajectory may have
    "pointalign.io.transforms",  # --init, --expect, -t
    "pointalign.pipeline.phase.registration",  # --pairing phase
    "concurrent.futures",
    "statistics",
    "tempfile",  # a file written
)


def test_align_of_two_clouds_imports_none_of_the_lazy_modules() -> None:
    a, b = _scans()
    done, modules, blas = _probe("align", a, b, "--json", "-q")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["pairing"] == "features"
    assert "pointalign.pipeline.clouds.registration" in modules  # the probe works
    assert "pointalign.core.registration.features" in modules
    assert sorted(m for m in LAZY if m in modules) == []
    assert blas == "1,PASSIVE,0"  # said before numpy and pykdtree loaded (cli/thread_pools.py)
    given = {"OPENBLAS_NUM_THREADS": "2", "OMP_WAIT_POLICY": "ACTIVE", "NUMPY_MADVISE_HUGEPAGE": "1"}
    kept, _, blas = _probe("align", a, b, "--json", "-q", env=given)
    assert kept.returncode == 0 and blas == "2,ACTIVE,1"  # values the user set are kept
    assert json.loads(kept.stdout)["transform"] == json.loads(done.stdout)["transform"]


def test_the_lazy_modules_still_load_when_their_option_asks(tmp_path) -> None:  # type: ignore[no-untyped-def]
    a, b = _scans()
    outputs = [str(tmp_path / "T.txt"), str(tmp_path / "residuals.csv")]
    asks = ("-t", outputs[0], "--residuals-out", outputs[1], "--e57-pose", "keep")
    done, modules, _ = _probe("align", a, b, "-q", *asks)
    assert done.returncode == 0, done.stderr
    wanted = {
        "pointalign.io.transforms",
        "pointalign.io.writers.residuals",
        "pointalign.io.clouds.survey_formats.e57",
        "tempfile",
    }
    assert wanted <= modules
    assert all(os.path.getsize(path) > 0 for path in outputs)


def test_every_command_is_found_through_the_lazy_group(cli) -> None:  # type: ignore[no-untyped-def]
    from pointalign.cli.lazy_group import import_commands

    import_commands()  # every command module: their decorators register them
    from pointalign.cli.main import cli as group

    assert set(group.commands) == set(COMMANDS)  # the table names each command and only those
    for name, module in COMMANDS.items():
        assert group.commands[name].callback.__module__ == f"pointalign.cli.commands.{module}"
    listing = cli("--help")
    assert all(f"  {name} " in listing.out + listing.err for name in COMMANDS)
    wrong = cli("algn", "pairs.csv")
    assert wrong.code == 2 and "No such command 'algn'" in wrong.err and "align" in wrong.err.split("No such")[1]
