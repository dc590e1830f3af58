"""The paper's network on a synthetic set with a known analytic answer, and its folded inference form."""
import numpy as np
import pytest
import torch

from maniskill_tooluse.metric.model import FoldedMLP, RobustnessMLP
from maniskill_tooluse.metric.train import TrainConfig, train_arrays


def bowl_dataset(n, seed=0):
    """A 1 N ball anywhere inside a hemispherical bowl (radius 0.12 m, rim at z = 0): its escape
    energy is the lift to the rim, -z (J). Inside a closed 3 cm cage around (0, 0, -0.06) it is
    completely caged (q = 1, value undefined)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.12, 0.12, (4 * n, 3))
    p = p[(np.linalg.norm(p, axis=1) < 0.12) & (p[:, 2] < 0)][:n]
    caged = np.linalg.norm(p - [0, 0, -0.06], axis=1) < 0.03
    value = np.where(caged, np.inf, -p[:, 2])
    return p.astype(np.float32), caged, value


def test_learns_the_bowl():
    x, caged, value = bowl_dataset(3000)
    cfg = TrainConfig(lr=2e-3, weight_decay=1e-5, batch_size=64, epochs=60, patience=15)
    net, norm, scores, _ = train_arrays(x, caged, value, "mee", cfg, progress=False)
    test = scores["test"]
    # Labels spread ~0.028 J: the network must do far better than predicting the mean.
    assert test["value_std"] == pytest.approx(0.028, abs=0.006)
    assert test["value_mae"] < 0.004
    assert test["status_accuracy"] > 0.95


def test_folded_network_matches_eval_mode():
    torch.manual_seed(0)
    net = RobustnessMLP(7)
    with torch.no_grad():  # give the batch norms non-trivial statistics and affine terms
        for m in net.body:
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.uniform_(-1, 1)
                m.running_var.uniform_(0.5, 2)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.5, 0.5)
    net.eval()
    x = np.random.default_rng(1).normal(size=(500, 7)).astype(np.float32)
    with torch.no_grad():
        a, b = net(torch.from_numpy(x))
    fa, fb = FoldedMLP(net)(x)
    assert np.allclose(fa, a.numpy(), atol=1e-4)
    assert np.allclose(fb, b.numpy(), atol=1e-4)


def test_pcc_values_are_learned_where_partially_caged():
    """For PCC the value is defined on partially caged samples (q = 1), the opposite of MEE."""
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (1500, 2)).astype(np.float32)
    caged = x[:, 0] > 0
    value = np.where(caged, -0.01 * (1 + x[:, 1]), np.nan)
    cfg = TrainConfig(lr=2e-3, weight_decay=1e-5, batch_size=64, epochs=40, patience=10)
    _, _, scores, _ = train_arrays(x, caged, value, "pcc", cfg, progress=False)
    assert scores["test"]["value_n"] > 0
    assert scores["test"]["value_mae"] < 0.3 * scores["test"]["value_std"]
    assert scores["test"]["status_accuracy"] > 0.95


def _tiny_checkpoint(tmp_path, task="TapePulling", tool="umbrella"):
    """A checkpoint for a real pair trained briefly on synthetic labels of the right width."""
    import torch

    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.metric.features import FeatureMap
    from maniskill_tooluse.metric.train import model_path, save_checkpoint
    from maniskill_tooluse.robustness.cspace import ObjectCSpace
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task(task)
    space = ObjectCSpace(load_object(spec.object), spec.object_space.base, spec.object_space.z)
    fm = FeatureMap(spec, load_tool(tool), space)
    rng = np.random.default_rng(0)
    tv = rng.uniform(0.3, 0.6, (400, len(fm.tool_cols)))
    obj = np.concatenate([tv[:, :2] + rng.normal(0, 0.05, (400, 2)), rng.uniform(-3, 3, (400, 1))], 1)
    x = fm(tv, obj)
    value = np.abs(obj[:, 0] - tv[:, 0])
    caged = value < 0.01
    net, norm, scores, hist = train_arrays(x, caged, np.where(caged, np.inf, value), "mee",
                                           TrainConfig(lr=1e-3, epochs=5), progress=False)
    path = model_path(task, tool, "mee", tmp_path)
    save_checkpoint(path, net, norm, {"task": task, "tool": tool, "metric": "mee", "features": fm.names,
                                      "tool_cols": fm.tool_cols, "obj_cols": fm.obj_cols, "scores": scores})
    return path, tv, obj


def test_checkpoint_round_trip_predicts_identically(tmp_path):
    import torch

    from maniskill_tooluse.metric.model import RobustnessMLP
    from maniskill_tooluse.metric.query import RobustnessModel

    path, tv, obj = _tiny_checkpoint(tmp_path)
    model = RobustnessModel.load(path)
    pred = model(tv, obj)
    again = RobustnessModel.load(path)(tv, obj)
    np.testing.assert_array_equal(pred.status, again.status)
    np.testing.assert_array_equal(pred.value, again.value)
    # ... and the folded numpy network equals the torch network it was saved from (eval mode)
    ck = torch.load(path, weights_only=False)
    net = RobustnessMLP(ck["n_in"])
    net.load_state_dict(ck["state_dict"])
    net.eval()
    x = (model.features(tv, obj) - np.asarray(ck["norm"]["x_mean"], np.float32)) / np.asarray(ck["norm"]["x_std"], np.float32)
    with torch.no_grad():
        logit, v = net(torch.from_numpy(x))
    np.testing.assert_allclose(pred.status, torch.sigmoid(logit).numpy(), atol=1e-5)
    v = v.numpy() * ck["norm"]["v_std"] + ck["norm"]["v_mean"]
    np.testing.assert_allclose(pred.value, np.maximum(v, 0.0), atol=1e-6)


def test_bad_queries_are_clear_errors(tmp_path):
    from maniskill_tooluse.metric.query import RobustnessModel

    path, tv, obj = _tiny_checkpoint(tmp_path)
    model = RobustnessModel.load(path)
    with pytest.raises(ValueError, match="object state has 2 columns; expected 3: obj_x, obj_y, obj_yaw"):
        model(tv, obj[:, :2])
    with pytest.raises(ValueError, match="tool configuration has 1 columns; expected 3: tool_x, tool_y, tool_yaw"):
        model(tv[:, :1], obj)
    bad = obj.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model(tv, bad)
    with pytest.raises(KeyError, match="unknown tool 'spoon' for TapePulling; allowed: cloth_hanger, umbrella, mug_tree"):
        RobustnessModel.for_pair("TapePulling", "spoon", "mee")
    with pytest.raises(FileNotFoundError, match="tooluse-train"):
        RobustnessModel.load(tmp_path / "missing.pt")


@pytest.mark.parametrize("metric, bias, labels, expected", [
    # MEE is >= 0: an answer of -2 J on labels 0 and 1 J scores as 0 -> errors 0 and 1, MAE 0.5.
    ("mee", -2.0, [0.0, 1.0], 0.5),
    # PCC's -ε_min is <= 0: an answer of +0.3 m on labels -0.1 and -0.2 m scores as 0 -> MAE 0.15.
    ("pcc", 0.3, [-0.1, -0.2], 0.15),
])
def test_scores_read_values_clamped_to_the_labels_range(metric, bias, labels, expected):
    """The test scores read the network as the planner's queries do (``RobustnessModel``)."""
    from maniskill_tooluse.metric.train import scores

    net = RobustnessMLP(2).eval()
    with torch.no_grad():
        net.value.weight.zero_()
        net.value.bias.fill_(bias)
    norm = {"x_mean": np.zeros(2, np.float32), "x_std": np.ones(2, np.float32), "v_mean": 0.0, "v_std": 1.0}
    x = np.zeros((2, 2), np.float32)
    caged = np.array([False, False]) if metric == "mee" else np.array([True, True])
    s = scores(net, norm, x, caged, np.array(labels), metric)
    assert s["value_mae"] == pytest.approx(expected)


def test_bound_loss_learns_a_hinge_whose_flat_part_is_at_the_bound():
    """Q = 0.01 max(0, x0 - 0.5) J: three quarters of the labels sit at MEE's bound 0. With
    ``bound_loss`` any answer at or below 0 is right there (the planner reads the network clamped), and
    the clamped test MAE falls under 1.5 % of the labels' spread."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (2000, 2)).astype(np.float32)
    value = 0.01 * np.maximum(0, x[:, 0] - 0.5)
    cfg = TrainConfig(lr=2e-3, weight_decay=1e-5, batch_size=64, epochs=40, patience=10, bound_loss=True)
    _, _, scores, _ = train_arrays(x, np.zeros(len(x), bool), value, "mee", cfg, progress=False)
    assert scores["test"]["value_mae"] < 0.015 * scores["test"]["value_std"]
