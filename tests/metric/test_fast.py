"""The compiled feature map equals the numpy reference (FeatureMap) bit for bit, for every task and
tool and every feature option, on configurations drawn as the labels draw them; and the queries
through it answer what the reference path answers."""
import numpy as np
import pytest

from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.metric.fast import FastFeatures
from maniskill_tooluse.metric.features import FeatureMap
from maniskill_tooluse.metric.query import RobustnessModel
from maniskill_tooluse.robustness.problem import EscapeProblem
from maniskill_tooluse.tasks.spec import load_task

N = 3000


def _cases():
    for task in ("TapePulling", "FishScooping", "ScissorsHanging"):
        spec = load_task(task)
        for tool in spec.tools:
            yield task, tool


def _options(spec, space):
    opts = [{}]
    if space.dof:
        opts.append({"link_positions": True})
    if spec.escape.fixtures:
        opts.append({"world_positions": True, "link_positions": bool(space.dof)})
    return opts


@pytest.mark.parametrize("task,tool", list(_cases()))
def test_compiled_features_equal_the_reference_bit_for_bit(task, tool):
    spec = load_task(task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    rng = np.random.default_rng(3)
    tv = problem.sample_tool_values(N, rng)
    states = problem.sample_object_states(N, rng)
    for opts in _options(spec, problem.space):
        ref = FeatureMap(spec, problem.tool, problem.space, **opts)
        fast = FastFeatures(ref)
        np.testing.assert_array_equal(fast(tv, states), ref(tv, states), err_msg=str(opts))
        # one tool configuration for all states, and single queries
        np.testing.assert_array_equal(fast(tv[:1], states), ref(tv[:1], states), err_msg=str(opts))
        for i in range(5):
            np.testing.assert_array_equal(fast(tv[i:i + 1], states[i]), ref(tv[i:i + 1], states[i]), err_msg=str(opts))


def test_compiled_features_refuse_what_the_reference_refuses():
    spec = load_task("TapePulling")
    problem = EscapeProblem(spec, load_object(spec.object), load_tool("umbrella"))
    fast = FastFeatures(FeatureMap(spec, problem.tool, problem.space))
    tv = problem.sample_tool_values(2, np.random.default_rng(0))
    states = problem.sample_object_states(2, np.random.default_rng(0))
    bad = states.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fast(tv, bad)
    with pytest.raises(ValueError, match="columns"):
        fast(tv[:, :1], states)


@pytest.mark.parametrize("task,tool", [("TapePulling", "umbrella"), ("FishScooping", "shovel"),
                                       ("ScissorsHanging", "treble_hook")])
@pytest.mark.parametrize("metric", ["mee", "pcc"])
def test_queries_answer_as_the_reference_path(task, tool, metric):
    try:
        model = RobustnessModel.for_pair(task, tool, metric)
    except FileNotFoundError:
        pytest.skip(f"no trained {metric} model for {task}/{tool}")
    spec = load_task(task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    rng = np.random.default_rng(4)
    tv = problem.sample_tool_values(N, rng)
    states = problem.sample_object_states(N, rng)
    got = model(tv, states)
    status, value = model.predict_features(model.features(tv, states))
    np.testing.assert_array_equal(got.status, status)
    np.testing.assert_array_equal(got.value, value)
    np.testing.assert_array_equal(got.unified, model.unified(status, value))
    one = model(tv[7:8], states[7:8])
    # a single query goes through the network as a batch of one (another BLAS kernel): 1e-6
    np.testing.assert_allclose(one.unified, got.unified[7:8], rtol=0, atol=1e-6)
