from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
REALDATA = REPO.parent / "shared" / "realdata"
SAMPLE_DATA = REPO / "sample_data"


@dataclass
class Run:
    code: int
    out: str
    err: str


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):
    """Run the CLI in-process, as the console script does; return exit code, stdout, stderr."""
    from pointalign.cli.main import main

    def run(*args: object) -> Run:
        capsys.readouterr()
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        else:  # main always exits
            raise AssertionError("main() returned without exiting")
        captured = capsys.readouterr()
        return Run(code, captured.out, captured.err)

    return run


def run_process(*args: object, env: dict[str, str] | None = None, cwd: Path | None = None) -> Run:
    """Run ``python -m pointalign`` as a separate process (for whole-process behaviour)."""
    full_env = dict(os.environ)
    if env:
        full_env.update(env)
    done = subprocess.run(
        [sys.executable, "-m", "pointalign", *[str(a) for a in args]],
        capture_output=True,
        text=True,
        env=full_env,
        cwd=cwd,
        timeout=600,
    )
    return Run(done.returncode, done.stdout, done.stderr)


def random_rotation(rng: np.random.Generator, d: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(d, d)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def write_pairs(
    path: Path, source: np.ndarray, target: np.ndarray, header: bool = True, extra: dict | None = None
) -> Path:
    d = source.shape[1]
    axes = "xyz"[:d]
    names = [f"s{a}" for a in axes] + [f"t{a}" for a in axes]
    columns = [source, target]
    for name, values in (extra or {}).items():
        names.append(name)
        columns.append(np.asarray(values).reshape(-1, 1))
    data = np.hstack(columns)
    lines = [",".join(names)] if header else []
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def needs_realdata() -> pytest.MarkDecorator:
    return pytest.mark.skipif(not REALDATA.is_dir(), reason="../shared/realdata is absent")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """`slow` is the older name of `long` (docs/ci.md): a test marked either runs in `make test-long` only."""
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("long"):
            item.add_marker(pytest.mark.long)
