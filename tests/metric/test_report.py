"""The report's constant baseline: the training labels' median answered for every test row."""
import numpy as np

from maniskill_tooluse.metric.report import _constant_mae


def test_constant_mae_is_the_training_median_against_the_test_values():
    # rows 0-4 train, 5-7 test; row 3 is completely caged (MEE value undefined) and must be left out
    value = np.array([0.0, 0.0, 2.0, np.inf, 9.0, 0.0, 4.0, 1.0])
    caged = np.array([False, False, False, True, False, False, False, False])
    split = (None, caged, value, np.arange(5), np.arange(5, 8))
    # training values defined: 0, 0, 2, 9 -> median 1; test |0-1|, |4-1|, |1-1| -> mean 4/3
    assert np.isclose(_constant_mae("mee", split), 4 / 3)


def test_constant_mae_of_pcc_uses_only_partially_caged_rows():
    # PCC values are defined where partially caged (caged=True there), NaN elsewhere
    value = np.array([-0.002, np.nan, -0.004, -0.001, np.nan])
    caged = np.array([True, False, True, True, False])
    split = (None, caged, value, np.arange(3), np.arange(3, 5))
    # training median of -0.002, -0.004 is -0.003; the one defined test value -0.001 is 0.002 off
    assert np.isclose(_constant_mae("pcc", split), 0.002)


def test_constant_mae_without_a_split_or_values_is_nan():
    assert np.isnan(_constant_mae("mee", None))
    value, caged = np.array([np.inf, np.inf]), np.array([True, True])
    assert np.isnan(_constant_mae("mee", (None, caged, value, np.arange(1), np.arange(1, 2))))
