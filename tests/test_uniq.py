"""Sort-based unique helpers agree with numpy's."""
import numpy as np
import pytest

from skelframe.uniq import count_distinct, edge_keys, unique_counts, unique_ints


@pytest.mark.parametrize("n", [0, 1, 7, 1000])
def test_unique_helpers_agree_with_numpy(n):
    a = np.random.default_rng(n).integers(0, max(n // 3, 1), n)
    assert np.array_equal(unique_ints(a), np.unique(a))
    u, c = unique_counts(a)
    nu, nc = np.unique(a, return_counts=True)
    assert np.array_equal(u, nu) and np.array_equal(c, nc)
    assert count_distinct(a, max(n // 3, 1)) == len(nu)


def test_edge_keys_of_one_triangle_and_a_shared_side():
    f = np.array([[0, 1, 2], [2, 1, 3]])
    k = edge_keys(f, 10)
    assert k.tolist() == [1, 12, 2, 12, 13, 23]
    assert unique_ints(k).tolist() == [1, 2, 12, 13, 23]
