import numpy as np
import pytest

from marl_gn.analysis.stats import bootstrap_ci


def test_mean_and_band_per_column():
    rng = np.random.default_rng(0)
    x = rng.normal(loc=[0.0, 10.0], scale=[1.0, 0.1], size=(20, 2))
    ci = bootstrap_ci(x)
    np.testing.assert_allclose(ci.mean, x.mean(axis=0))
    assert (ci.low < ci.mean).all() and (ci.mean < ci.high).all()
    # The wider-spread column has the wider interval, roughly by the ratio of the spreads.
    width = ci.high - ci.low
    assert 5 < width[0] / width[1] < 20


def test_interval_covers_true_mean_usually():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, 200))  # 200 independent experiments of 30 seeds, true mean 0
    ci = bootstrap_ci(x, seed=3)
    coverage = ((ci.low <= 0) & (ci.high >= 0)).mean()
    assert 0.85 < coverage <= 1.0


def test_seed_axis_and_reproducible():
    x = np.arange(12.0).reshape(3, 4) ** 1.5
    a = bootstrap_ci(x.T, axis=1, seed=5)
    b = bootstrap_ci(x, axis=0, seed=5)
    np.testing.assert_allclose(a.mean, b.mean)
    np.testing.assert_allclose(a.low, b.low)
    np.testing.assert_allclose(bootstrap_ci(x, seed=5).high, b.high)


def test_single_seed_and_constant_values_collapse_to_the_mean():
    one = bootstrap_ci([[1.0, 2.0]])
    assert one.low.tolist() == one.high.tolist() == [1.0, 2.0]
    const = bootstrap_ci([[3.0, 1.0], [3.0, 2.0], [3.0, 4.0]])
    assert const.low[0] == const.high[0] == 3.0
    assert const.low[1] < const.high[1]


@pytest.mark.parametrize(
    ("values", "kwargs", "match"),
    [
        ([], {}, "at least one sample"),
        ([[1.0], [np.nan]], {}, "NaN"),
        ([1.0, 2.0], {"confidence": 1.5}, "confidence"),
    ],
)
def test_bad_input(values, kwargs, match):
    with pytest.raises(ValueError, match=match):
        bootstrap_ci(values, **kwargs)
