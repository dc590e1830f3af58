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


def test_rank_auc_counts_pairs_and_half_ties_by_hand():
    from maniskill_tooluse.metric.report import rank_auc

    # pos 3 beats 2, 1, 0 (3 pairs); pos 1 loses to 2, ties 1 (half), beats 0 -> 4.5 of 6 pairs
    assert np.isclose(rank_auc(np.array([3.0, 1.0]), np.array([2.0, 1.0, 0.0])), 0.75)
    assert rank_auc(np.array([5.0, 5.0]), np.array([5.0])) == 0.5     # a constant ranks nothing
    assert rank_auc(np.array([2.0]), np.array([1.0, 0.0])) == 1.0
    assert np.isnan(rank_auc(np.array([]), np.array([1.0])))


def test_held_auc_ranks_only_rows_with_a_defined_value():
    from maniskill_tooluse.metric.report import held_auc

    # held rows (Q_mee > 0.1 mJ): 0 and 2; not held: 1 and 4; row 3 completely caged (left out even
    # though its prediction is the highest)
    value = np.array([5e-3, 0.0, 2e-3, np.inf, 0.0])
    caged = np.array([False, False, False, True, False])
    pred = np.array([1e-3, 0.0, 0.0, 9.0, 2e-3])
    # held 1e-3 beats 0 and loses to 2e-3 (1 of 2); held 0 ties 0 (half) and loses to 2e-3 -> 1.5 / 4
    assert np.isclose(held_auc("mee", caged, value, pred), 0.375)
    assert np.isnan(held_auc("pcc", caged, value, pred))
