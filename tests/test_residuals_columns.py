"""--residuals-out written column by column (polars) is the same bytes as the Python writer, on awkward values."""

import numpy as np
import pytest

from pointalign.io.writers import residual_columns, residuals
from pointalign.pipeline.pairs.survey import Flags

AWKWARD = [0.0, -0.0, 1.0, -2.5, 0.1, 1 / 3, 1e-4, 9.999e-5, 1e-5, -3.2e-7, 1e-300, -1e-300, 5e-324,
           2.2250738585072014e-308, 123456789012345.6, 9.99e15, 1e15, 1e16, -1e16, 1.5e17, 1e22, 2.0**60,
           1.7976931348623157e308, 7e-3,
           float("inf"), float("-inf"), float("nan"), 4.4e-5, 0.00012, 99999.99999, 1e-17]  # fmt: skip


def _values(rng: np.random.Generator, n: int) -> np.ndarray:
    """Residual-like numbers (many below 1e-4), magnitudes over the whole float range, and the awkward ones."""
    parts = [rng.normal(0, 0.003, n), 10.0 ** rng.uniform(-320, 308, n) * rng.choice([-1, 1], n), np.array(AWKWARD)]
    values = np.concatenate(parts)
    return values[rng.permutation(values.shape[0])]


def _both(monkeypatch: pytest.MonkeyPatch, write, *args) -> tuple[bytes, bytes]:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(residual_columns, "COLUMNS_FROM", 1)
    columns = write(*args)
    monkeypatch.setattr(residual_columns, "COLUMNS_FROM", 1 << 62)
    return columns, write(*args)


def test_polars_agrees_with_repr_here():
    assert residual_columns.available()


@pytest.mark.parametrize("with_ids", [False, True])
def test_per_point_file_is_the_same_bytes(rng, monkeypatch, with_ids):
    values = _values(rng, 5000)
    n = values.shape[0]
    inliers = rng.random(n) > 0.3
    ids = [f"P{i}" if i % 7 else f"pt {i},ü" for i in range(n)] if with_ids else None
    columns, python = _both(monkeypatch, residuals.per_point_csv, values, inliers, ids)
    assert columns == python
    assert python.count(b"\n") == n + 1 and b"nan" in python and b"-0.0" in python and b"1e-05" in python


@pytest.mark.parametrize(("d", "with_ids"), [(3, False), (3, True), (2, False)])
def test_survey_file_is_the_same_bytes(rng, monkeypatch, d, with_ids):
    n = 4000
    components = np.column_stack([_values(rng, n)[:n] for _ in range(d)])
    flags = Flags(*(rng.random(n) > p for p in (0.9, 0.7, 0.8, 0.95)))
    undefined = rng.random(n) > 0.8
    table = {
        "residuals": components,
        "horizontal": np.abs(_values(rng, n)[:n]),
        "vertical": None if d == 2 else components[:, 2],
        "w": np.where(undefined, np.nan, _values(rng, n)[:n]),
        "redundancy": np.where(undefined, np.nan, rng.random(n)),
        "mdb": np.where(rng.random(n) > 0.5, np.inf, _values(rng, n)[:n]),
        "flags": flags,
    }
    norms = np.abs(_values(rng, n)[:n])
    inliers = rng.random(n) > 0.2
    ids = [f"id-{i}" for i in range(n)] if with_ids else None
    columns, python = _both(monkeypatch, residuals.survey_csv, norms, inliers, ids, table)
    assert columns == python
    assert b"removed;outlier" in python and b",," in python


def test_cli_residuals_out_of_a_big_fit(cli, tmp_path, rng, monkeypatch):
    """60k pairs through the CLI: the file is the columns' bytes, and the Python writer's too."""
    source = rng.uniform(0, 100, (60_000, 3))
    target = source + 1.0 + rng.normal(0, 0.002, source.shape)
    path = tmp_path / "pairs.npy"
    np.save(path, np.hstack([source, target]))
    out = tmp_path / "residuals.csv"
    assert cli("align", path, "-q", "--residuals-out", out, "--sigma", "0.002").code == 0
    monkeypatch.setattr(residual_columns, "COLUMNS_FROM", 1 << 62)
    slow = tmp_path / "slow.csv"
    assert cli("align", path, "-q", "--residuals-out", slow, "--sigma", "0.002").code == 0
    assert out.read_bytes() == slow.read_bytes()
    lines = out.read_bytes().splitlines()
    assert len(lines) == 60_001 and lines[0].startswith(b"index,residual,inlier,dx,dy,dz")
