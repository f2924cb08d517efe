"""Transform files where pairs are expected, and published ground-truth matrices that are almost orthonormal."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import random_rotation


@pytest.mark.parametrize("ext", ["txt", "npy"])
def test_a_4x4_matrix_given_as_pairs_is_refused(cli, tmp_path, rng, ext):
    m = np.eye(4)
    m[:3, :3] = random_rotation(rng, 3)
    m[:3, 3] = [1e6, 2e5, 30.0]
    path = tmp_path / f"T.{ext}"
    if ext == "txt":
        np.savetxt(path, m)
    else:
        np.save(path, m)
    run = cli("align", path)
    assert run.code == 2, run.out
    assert "looks like a transform" in run.err and str(path) in run.err and run.out == ""
    assert len(run.err.strip().splitlines()) == 1
