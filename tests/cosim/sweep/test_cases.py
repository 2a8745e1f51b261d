"""Case lists: grids, seeded samples (Latin hypercube stratification), products, keys."""

from __future__ import annotations

import numpy as np
import pytest

from torus_fmu.cosim.sweep import case_key, grid, product, sample


def test_grid_is_the_cartesian_product_last_axis_fastest():
    cases = grid(a=[1, 2], b=["x", "y", "z"])
    assert cases == [{"a": 1, "b": "x"}, {"a": 1, "b": "y"}, {"a": 1, "b": "z"},
                     {"a": 2, "b": "x"}, {"a": 2, "b": "y"}, {"a": 2, "b": "z"}]
    with pytest.raises(ValueError):
        grid(a=[])


@pytest.mark.parametrize("method", ["lhs", "random", "sobol"])
def test_samples_are_seeded_and_inside_the_box(method):
    bounds = {"m": (0.7, 1.3), "Ix": (-2.0, 5.0)}
    a = sample(16, bounds, seed=3, method=method)
    assert a == sample(16, bounds, seed=3, method=method)
    assert a != sample(16, bounds, seed=4, method=method)
    x = np.array([[c["m"], c["Ix"]] for c in a])
    assert ((x >= [0.7, -2.0]) & (x <= [1.3, 5.0])).all()


def test_latin_hypercube_puts_one_sample_in_each_stratum():
    n = 20
    cases = sample(n, {"u": (0.0, 1.0), "v": (10.0, 30.0)}, seed=1)
    for name, lo, hi in (("u", 0.0, 1.0), ("v", 10.0, 30.0)):
        bins = np.floor((np.array([c[name] for c in cases]) - lo) / (hi - lo) * n)
        assert sorted(bins.astype(int)) == list(range(n))


def test_product_merges_and_refuses_shared_names():
    cases = product(grid(a=[1, 2]), [{"b": 0.5}])
    assert cases == [{"a": 1, "b": 0.5}, {"a": 2, "b": 0.5}]
    with pytest.raises(ValueError):
        product(grid(a=[1]), grid(a=[2]))


def test_case_key_depends_on_position_and_values_only():
    assert case_key(0, {"a": 1.0, "b": 2}) == case_key(0, {"b": 2, "a": np.float64(1.0)})
    assert case_key(0, {"a": 1.0}) != case_key(1, {"a": 1.0})
    assert case_key(0, {"a": 1.0}) != case_key(0, {"a": 1.0 + 1e-15})
