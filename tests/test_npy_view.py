"""``.npy`` pairs read as a view of the file's bytes: the same array as ``np.load``, every header version
and order, and a file shorter than its header says is bad input."""

from __future__ import annotations

import io

import numpy as np
import pytest

from pointalign.errors import InputError
from pointalign.io.npy import load_npy


def _bytes(array: np.ndarray, version: tuple[int, int] | None = None) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, version=version, allow_pickle=False)
    return buffer.getvalue()


@pytest.mark.parametrize("version", [None, (1, 0), (2, 0)])
@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("dtype", ["<f8", ">f8", "<f4", "<i4"])
def test_the_same_array_as_np_load(version, order, dtype) -> None:  # type: ignore[no-untyped-def]
    array = np.asarray(np.random.default_rng(1).normal(size=(50, 6)) * 100, dtype=dtype, order=order)
    data = _bytes(array, version)
    loaded = load_npy("p.npy", data)
    expected = np.load(io.BytesIO(data)).astype(np.float64)
    assert loaded.dtype == np.float64 and np.array_equal(loaded, expected)


def test_a_truncated_file_is_bad_input() -> None:
    data = _bytes(np.zeros((100, 6)))
    with pytest.raises(InputError, match=r"not a valid \.npy file"):
        load_npy("p.npy", data[:-8])


def test_pairs_from_npy_on_the_command_line(tmp_path, cli) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(2)
    source = rng.normal(size=(40, 3))
    path = tmp_path / "pairs.npy"
    np.save(path, np.hstack([source, source + np.array([1.0, 2.0, 3.0])]))
    run = cli("align", path, "--json", "-q")
    assert run.code == 0, run.err
    assert np.allclose(__import__("json").loads(run.out)["transform"]["translation"], [1.0, 2.0, 3.0])
    np.save(path, np.zeros((5, 6), dtype=object), allow_pickle=True)
    refused = cli("align", path, "-q")
    assert refused.code == 2 and "pickles" in refused.err
