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


def _info(rows, mae, std, world):
    return {"scores": {"test": {"n": 10, "value_mae": mae, "value_std": std}},
            "train_config": {"link_positions": True, "world_positions": world},
            "dataset": {"rows": rows, "code_version": "abc1234"}}


def test_stored_figures_are_the_training_scores_in_the_reports_units():
    from maniskill_tooluse.metric.report import _stored_figures

    # 2.35 mJ against a 19.05 mJ spread: MAE/std 0.12 (rounded by hand), both inputs listed
    assert _stored_figures(_info(3000, 0.00235, 0.01905, True), "mee") == \
        ["10", "2.35 mJ", "19.05 mJ", "0.12", "link_positions, world_positions", "3000 rows, abc1234"]
    # a PCC network without values (no partial cage in its labels): no figure is made up
    assert _stored_figures(_info(1000, float("nan"), float("nan"), False), "pcc")[1:4] == ["—", "—", "—"]


def test_compare_lists_only_the_networks_that_changed_since_the_revision(tmp_path, monkeypatch):
    """Against a revision whose shovel MEE checkpoint had other bytes, that one pair is listed, its
    before from the old checkpoint and its after from the current one; a bad revision is refused."""
    import io

    import pytest
    import torch

    from maniskill_tooluse.datasets import revisions
    from maniskill_tooluse.metric import report
    from maniskill_tooluse.metric.train import model_path

    monkeypatch.setattr(revisions, "check_revision", lambda rev, option="--compare": None)
    changed = model_path("FishScooping", "shovel", "mee")
    old = io.BytesIO()
    torch.save({"info": _info(3500, 0.00072, 0.00342, False)}, old)
    monkeypatch.setattr(revisions, "file_at",
                        lambda rev, p: old.getvalue() if p == changed else p.read_bytes())
    lines = report.compare_lines("before")
    rows = [ln for ln in lines if ln.startswith("| FishScooping") or ln.startswith("| (no")]
    assert len(rows) == 1 and rows[0].startswith("| FishScooping | shovel | MEE | 10 |")
    assert "| 0.72 mJ |" in rows[0] and "| 3500 rows, abc1234 |" in rows[0]
    assert "| link_positions | link_positions, world_positions |" in rows[0]    # today's config
    monkeypatch.undo()
    with pytest.raises(ValueError, match="--compare: 'no-such-rev' is not a git revision"):
        report.compare_lines("no-such-rev")
