"""The short-axis helpers give numpy's values, and the same bits alone or in a batch."""

import numpy as np
import pytest

from intermittent_env.utils import vectors


@pytest.mark.parametrize("shape", [(3, 3), (8, 8), (8, 4)])
def test_apply_is_the_product_row_by_row_whatever_the_batch(shape):
    rng = np.random.default_rng(0)
    M, x = rng.normal(size=shape), rng.normal(size=(1024, 6, shape[1]))
    batch = vectors.apply(M, x)
    np.testing.assert_allclose(batch, x @ M.T, rtol=1e-12, atol=1e-12)
    alone = np.stack([vectors.apply(M, x[e:e + 1])[0] for e in range(0, 1024, 97)])
    assert np.array_equal(alone, batch[::97])


@pytest.mark.parametrize("width", [1, 2, 3])
def test_norm_is_numpys(width):
    v = np.random.default_rng(1).normal(size=(500, 4, width)) * 1e3
    assert np.array_equal(vectors.norm(v), np.linalg.norm(v, axis=-1))


@pytest.mark.parametrize("width", [1, 3, 6, 7])
def test_fold_and_count_are_the_reductions(width):
    rng = np.random.default_rng(width)
    x = rng.normal(size=(300, width))
    x[rng.random(x.shape) < 0.1] = -0.0
    mask = rng.random((300, 2, width)) < 0.5
    for op in (np.minimum, np.maximum):  # bit for bit, signed zeros included
        bits = op.reduce(x, axis=-1).view(np.int64)
        assert np.array_equal(vectors.fold(op, x).view(np.int64), bits)
    assert np.array_equal(vectors.fold(np.logical_and, mask), mask.all(axis=-1))
    assert np.array_equal(vectors.fold(np.logical_or, mask), mask.any(axis=-1))
    assert vectors.count(mask).dtype == np.int64
    assert np.array_equal(vectors.count(mask), mask.sum(axis=-1))
    a = np.abs(x[:, :4]) if width >= 4 else np.abs(x)
    np.testing.assert_allclose(vectors.fold(np.add, a), a.sum(axis=-1), rtol=1e-15)


def test_distance_of_numbers_is_norm_bit_for_bit():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2000, 3)) * 50, rng.normal(size=(2000, 3)) * 50
    a[:5] = b[:5]  # zero distances too
    expected = vectors.norm(a - b)
    got = [vectors.distance(p, q) for p, q in zip(a.tolist(), b.tolist(), strict=True)]
    assert np.array_equal(np.array(got), expected)
