"""The one-pass kernels of the pairs path give the same bits as the whole-array numpy expressions they replace
(core.statistics.passes, core.statistics.order_statistics, the worst pairs' pool), and the one-pass ``.npy``
reader the same pairs,
hash and result document as the general reader."""

from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from pointalign.core.estimators.closed_form import estimate
from pointalign.core.estimators.leverage import reach
from pointalign.core.estimators.uncertainty import adjust
from pointalign.core.geometry.moments import ones, weighted_moments
from pointalign.core.geometry.transform import Transform
from pointalign.core.statistics import order_statistics, passes
from pointalign.core.statistics.metrics import residual_stats
from pointalign.io.pairs.correspondences import read_pairs
from pointalign.io.pairs.npy_blocks import read_npy_pairs
from pointalign.pipeline.pairs import worst_points


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.mark.parametrize("n", [1, 2, 5, 65536, 65537, 65538, 65539, 131_073, 200_003])
@pytest.mark.parametrize("threads", [1, None])
def test_residuals_and_squares_are_the_whole_array_expression(n: int, threads: int | None) -> None:
    with threadpool_limits(limits=threads, user_api="blas"):  # align runs BLAS on one thread
        _compare_residuals(n)


def _compare_residuals(n: int) -> None:
    rng = np.random.default_rng(n)
    source = rng.uniform(-300, 300, (n, 3)) + 4e6
    transform = Transform(_rotation(rng), rng.normal(size=3) * 1e3, 1.0003)
    target = transform.apply(source) + rng.normal(0, 0.01, (n, 3))
    expected = source @ (transform.scale * transform.rotation).T
    expected += transform.translation
    np.subtract(target, expected, out=expected)
    out, squares = np.full((n, 3), np.nan), np.empty(n)
    passes.residuals_and_squares(transform, source, target, out, squares)
    assert np.array_equal(out, expected)
    assert np.array_equal(squares, np.einsum("ij,ij->i", expected, expected))


@pytest.mark.parametrize("n", [1, 2, 1023, 1025, 65536, 65537, 300_001])
@pytest.mark.parametrize("d", [2, 3])
def test_row_sums_and_reach_are_numpys(n: int, d: int) -> None:
    points = np.random.default_rng(n + d).normal(size=(n, d)) * 1e5
    assert np.array_equal(passes.row_sums(points), np.add.reduce(points, axis=0))
    assert np.array_equal(passes.row_sums(points) / n, points.mean(axis=0))
    assert np.array_equal(passes.column_reach(points), reach(points))


def test_populated_arrays_are_plain_writable_float64() -> None:
    small, big = passes.populated(10), passes.populated((1 << 21, 3))
    for array in (small, big):
        assert array.dtype == np.float64 and array.flags.c_contiguous and array.flags.writeable
    big[:] = 2.5
    assert big.shape == (1 << 21, 3) and float(big.sum()) == 2.5 * 3 * (1 << 21)
    assert np.array_equal(ones(1 << 22), np.ones(1 << 22))



@pytest.mark.parametrize("n", [100, 65536, 65537, 131_079, 1_000_001])
def test_pairwise_leaves_rebuild_numpys_sum(n: int) -> None:
    values = np.random.default_rng(n).exponential(size=n)
    leaves = passes.pairwise_leaves(n)
    assert leaves[0][0] == 0 and leaves[-1][1] == n
    assert all(a[1] == b[0] for a, b in itertools.pairwise(leaves))
    sums = [np.add.reduce(values[a:b]) for a, b in leaves]
    assert passes.combine_leaves(n, sums) == np.add.reduce(values)


def _samples(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    return [
        rng.rayleigh(0.01, n),
        np.sort(rng.exponential(1.0, n)),  # sorted: the strided sample is still spread over the values
        np.round(rng.normal(5.0, 1.0, n), 2),  # many ties
        np.concatenate([np.zeros(n // 2), rng.uniform(0, 1, n - n // 2)]),
    ]


@pytest.mark.parametrize("n", [262_144, 262_145, 1_000_003])
def test_percentiles_and_mean_square_are_numpys(n: int) -> None:
    for r in _samples(np.random.default_rng(n), n):
        assert order_statistics.linear_percentiles(r, (50.0, 95.0)) == [float(v) for v in np.percentile(r, [50, 95])]
        assert order_statistics.mean_of_squares(r) == float(np.mean(r * r))


def test_percentiles_of_values_with_a_nan_are_numpys() -> None:
    r = np.random.default_rng(2).rayleigh(1.0, 300_000)
    r[123] = np.nan
    got = order_statistics.linear_percentiles(r, (50.0, 95.0))
    assert all(np.isnan(v) for v in got) and all(np.isnan(np.percentile(r, [50, 95])))


def test_residual_stats_of_many_residuals_are_the_whole_array_formulas() -> None:
    r = np.random.default_rng(4).rayleigh(0.005, 2_000_001)
    stats = residual_stats(r)
    median, p95 = np.percentile(r, [50.0, 95.0])
    assert stats.median == float(median) and stats.p95 == float(p95)
    assert stats.rmse == float(np.sqrt(np.mean(r * r)))
    assert stats.mean == float(np.mean(r)) and stats.max == float(np.max(r))


@pytest.mark.parametrize("n", [20_000, 65_537, 400_000])
def test_the_worst_pairs_pool_finds_the_rows_of_the_whole_array_cut(n: int) -> None:
    rng = np.random.default_rng(n)
    v = rng.normal(0, 0.01, (n, 3))
    v[rng.integers(0, n, 50)] *= 100  # blunders
    limit, factor = 1000, 0.9
    largest = np.abs(v).max(axis=1)
    cut = np.partition(largest, n - limit)[n - limit] * factor
    assert np.array_equal(worst_points._largest_components_above(v, limit, factor), np.flatnonzero(largest >= cut))


def test_adjust_is_the_same_for_strided_and_contiguous_pairs() -> None:
    rng = np.random.default_rng(9)
    pairs = rng.uniform(0, 100, (70_001, 6))
    pairs[:, 3:] = pairs[:, :3] @ _rotation(rng).T + 5.0 + rng.normal(0, 0.01, (70_001, 3))
    transform = Transform(np.eye(3), np.zeros(3), 1.0)
    strided = adjust(transform, pairs[:, :3], pairs[:, 3:], "rigid")
    contiguous = adjust(transform, np.ascontiguousarray(pairs[:, :3]), np.ascontiguousarray(pairs[:, 3:]), "rigid")
    assert np.array_equal(strided.residuals, contiguous.residuals)
    assert np.array_equal(strided.squares, contiguous.squares)
    assert strided.vtpv == contiguous.vtpv and np.array_equal(strided.cofactor, contiguous.cofactor)


def test_unit_weights_are_shared_and_read_only() -> None:
    held = ones(10)
    assert ones(10) is held and not held.flags.writeable
    with pytest.raises(ValueError):
        held[0] = 2.0


def _write_npy(path: Path, array: np.ndarray, trailing: bytes = b"") -> Path:
    np.save(path, array)
    if trailing:
        with path.open("ab") as handle:
            handle.write(trailing)
    return path


def test_one_pass_reader_gives_the_general_readers_pairs_and_hash(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    for d in (2, 3):
        path = _write_npy(tmp_path / f"p{d}.npy", rng.normal(size=(70_000, 2 * d)) * 1e3, trailing=b"tail")
        fast = read_npy_pairs(str(path))
        assert fast is not None
        general = read_pairs(str(path), columns=[str(i + 1) for i in range(2 * d)])  # --columns: the general way
        assert np.array_equal(fast[0], general.source) and np.array_equal(fast[1], general.target)
        # the two sides are read-only views of the one mapped table, not copies
        assert np.may_share_memory(fast[0], fast[1]) and not (fast[0].flags.writeable or fast[1].flags.writeable)
        assert fast[0].strides == fast[1].strides == (16 * d, 8)
        assert fast[2] == hashlib.sha256(path.read_bytes()).hexdigest() == general.info.sha256


def test_one_pass_reader_leaves_every_other_file_to_the_general_reader(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    pairs = rng.normal(size=(70_000, 6))
    nan, big = pairs.copy(), pairs.copy()
    nan[65_600, 4] = np.nan  # in the second block
    big[3, 1] = 1e60
    cases = {
        "small": pairs[:100],
        "nan": nan,
        "inf": np.where(np.arange(6) == 2, np.inf, pairs),
        "beyond": big,
        "f32": pairs.astype(np.float32),
        "fortran": np.asfortranarray(pairs),
        "odd": pairs[:, :5],
        "wide": rng.normal(size=(70_000, 8)),
    }
    for name, array in cases.items():
        assert read_npy_pairs(str(_write_npy(tmp_path / f"{name}.npy", array))) is None, name
    short = tmp_path / "short.npy"
    short.write_bytes(_write_npy(tmp_path / "whole.npy", pairs).read_bytes()[:-8])
    assert read_npy_pairs(str(short)) is None
    assert read_npy_pairs(str(tmp_path / "missing.npy")) is None


def _document(cli, *args: object) -> dict:  # type: ignore[no-untyped-def]
    run = cli("align", *args, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    document.pop("timing_s")
    return document


def test_the_document_of_a_big_npy_is_the_general_readers(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(8)
    source = rng.uniform(0, 50, (90_000, 3))
    target = source @ _rotation(rng).T + 3.0 + rng.normal(0, 0.002, source.shape)
    target[::9000] += 0.5
    path = _write_npy(tmp_path / "pairs.npy", np.hstack([source, target]))
    for extra in ([], ["--sigma", "0.002"], ["--model", "similarity"]):
        fast = _document(cli, path, *extra)
        general = _document(cli, path, "--columns", "1,2,3,4,5,6", *extra)
        assert fast == general
        assert fast["uncertainty"]["points_listed"] == 1000


def test_a_big_npy_with_a_nan_is_still_refused_or_dropped(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    pairs = np.random.default_rng(6).normal(size=(70_000, 6))
    pairs[70_000 - 5, 0] = np.nan
    path = _write_npy(tmp_path / "nan.npy", pairs)
    refused = cli("align", path, "-q")
    assert refused.code == 2 and "NaN" in refused.err
    dropped = cli("align", path, "--nan", "drop", "--json", "-q")
    assert dropped.code == 0 and json.loads(dropped.out)["dropped_rows"] == 1


def _write_csv(path: Path, header: str, array: np.ndarray) -> Path:
    np.savetxt(path, array, delimiter=",", header=header, comments="", fmt="%.6f")
    return path


def test_the_document_of_a_big_csv_is_the_general_readers(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(12)
    source = rng.uniform(0, 50, (40_000, 3))
    target = source @ _rotation(rng).T + 3.0 + rng.normal(0, 0.002, source.shape)
    extra = rng.normal(size=(40_000, 1))
    path = _write_csv(tmp_path / "pairs.csv", "tx,ty,tz,nx,sx,sy,sz", np.hstack([target, extra, source]))
    assert path.stat().st_size > 1 << 20  # the polars path
    for options in ([], ["--sigma", "0.002"], ["--model", "yaw"]):
        fast = _document(cli, path, *options)
        general = _document(cli, path, "--columns", "sx,sy,sz,tx,ty,tz", *options)  # the Table path
        assert fast == general
        assert fast["inputs"][0]["format"] == "csv" and fast["inputs"][0]["points"] == 40_000


def test_a_big_csv_with_a_weight_a_gap_or_a_huge_value_goes_the_general_way(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(13)
    pairs = np.hstack([rng.uniform(0, 50, (40_000, 6)), rng.uniform(1, 2, (40_000, 1))])
    weighted = _write_csv(tmp_path / "w.csv", "sx,sy,sz,tx,ty,tz,weight", pairs)
    document = _document(cli, weighted, "--model", "translation")
    assert document["uncertainty"]["parameters"] == ["tx", "ty", "tz"]
    unweighted = _document(
        cli, _write_csv(tmp_path / "u.csv", "sx,sy,sz,tx,ty,tz", pairs[:, :6]), "--model", "translation"
    )
    assert document["transform"] != unweighted["transform"]  # the weights were used
    text = (tmp_path / "u.csv").read_text().splitlines()
    text[30_000] = ",".join([*text[30_000].split(",")[:5], ""])  # an empty cell
    gap = tmp_path / "gap.csv"
    gap.write_text("\n".join(text) + "\n")
    refused = cli("align", gap, "-q")
    assert refused.code == 2 and "line 30001" in refused.err
    assert json.loads(cli("align", gap, "--nan", "drop", "--json", "-q").out)["dropped_rows"] == 1
    text[20_000] = "1e60," + ",".join(text[20_000].split(",")[1:])
    huge = tmp_path / "huge.csv"
    huge.write_text("\n".join(text[:30_000]) + "\n")
    beyond = cli("align", huge, "-q")
    assert beyond.code == 2 and "beyond" in beyond.err


def test_a_big_csv_with_a_byte_order_mark_is_read_as_without_it(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(14)
    source = rng.uniform(0, 50, (40_000, 3))
    plain = _write_csv(tmp_path / "plain.csv", "sx,sy,sz,tx,ty,tz", np.hstack([source, source + 1.0]))
    marked = tmp_path / "marked.csv"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())  # Excel's "CSV UTF-8"
    assert marked.stat().st_size > 1 << 20  # the polars path
    with_mark, without = _document(cli, marked), _document(cli, plain)
    for document in (with_mark, without):
        document.pop("inputs")  # the names and hashes differ
    assert with_mark == without


def test_the_sums_and_the_adjustment_of_no_pairs_are_numpys() -> None:
    assert np.array_equal(passes.row_sums(np.empty((0, 3))), np.zeros(3))
    empty = np.empty((0, 3))
    adjustment = adjust(Transform.identity(3), empty, empty, "rigid")
    assert adjustment.sigma0 is None and adjustment.redundancy == -6


@pytest.mark.parametrize("n", [3, 1000, 70_001])
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("offset", [0.0, 4e6])
def test_the_moments_of_a_tables_two_views_are_the_c_ordered_sides(n: int, d: int, offset: float) -> None:
    rng = np.random.default_rng(n + d)
    table = rng.uniform(0, 50, (n, 2 * d)) + offset  # UTM-like offsets go the shifted way
    with passes.recycling():  # the pairs use case
        views = weighted_moments(table[:, :d], table[:, d:], None)
    copies = weighted_moments(np.ascontiguousarray(table[:, :d]), np.ascontiguousarray(table[:, d:]), None)
    for name in ("mean_source", "mean_target", "cov_source", "cov_target", "cross"):
        assert np.array_equal(getattr(views, name), getattr(copies, name)), name
    assert views.weight_sum == copies.weight_sum and views.magnitude == copies.magnitude
    if offset == 0.0:  # elsewhere (trajectories, clouds) a view keeps the sums it always had: gemv on the view
        elsewhere = weighted_moments(table[:, :d], table[:, d:], None)
        assert np.array_equal(elsewhere.mean_source, (ones(n) @ table[:, :d]) / n)


def test_the_fits_copy_of_a_side_becomes_the_residuals_inside_recycling() -> None:
    rng = np.random.default_rng(4)
    table = rng.uniform(0, 50, (3 << 20, 6))  # each side 72 MB: a populated buffer
    x, y = table[:, :3], table[:, 3:]
    with passes.recycling():
        fitted = estimate(x, y)
        spare = passes._SPARE[0]
        adjustment = adjust(fitted.transform, x, y, "rigid")
        assert adjustment.residuals is spare and not passes._SPARE  # handed on once, not kept
    estimate(x, y)
    assert not passes._SPARE  # outside a use case nothing is held


def test_a_big_npy_cut_short_or_damaged_is_exit_2_naming_the_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = _write_npy(tmp_path / "cut.npy", np.random.default_rng(2).normal(size=(70_000, 6)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 4000])  # the header's shape needs more rows than the file holds
    cut = cli("align", path, "-q")
    assert cut.code == 2 and str(path) in cut.err and len(cut.err.strip().splitlines()) == 1
    damaged = tmp_path / "damaged.npy"
    damaged.write_bytes(data[:8] + b"\xff\xff" + data[10:])  # the header's length is garbage
    run = cli("align", damaged, "-q")
    assert run.code == 2 and str(damaged) in run.err and len(run.err.strip().splitlines()) == 1


def test_an_array_of_pairs_gives_the_bits_of_the_same_pairs_read_from_a_file(tmp_path: Path) -> None:
    import pointalign

    rng = np.random.default_rng(12)
    source = rng.uniform(0, 50, (70_000, 3))
    table = np.hstack([source, source @ _rotation(rng).T + 2.0 + rng.normal(0, 0.002, source.shape)])
    from_array = pointalign.align(table).to_dict()  # the sides are views of the table
    from_file = pointalign.align(str(_write_npy(tmp_path / "pairs.npy", table))).to_dict()  # views of the mapping
    general = pointalign.align(np.ascontiguousarray(table[:, :3]), np.ascontiguousarray(table[:, 3:]), pairing="index")
    for key in ("transform", "residuals", "conditioning", "uncertainty"):
        assert from_array[key] == from_file[key] == general.to_dict()[key], key
