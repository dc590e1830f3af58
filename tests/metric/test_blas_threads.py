"""The folded network runs a batch's matrix products on one BLAS thread (issue 27: OpenBLAS's two
threads made the planner's 10^4-row batches 4x slower on the shared cores). The answers must not change
with the thread count, and the caller's BLAS setting must be left as it was."""
import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

from maniskill_tooluse.metric.model import ONE_THREAD_FROM, FoldedMLP, RobustnessMLP


@pytest.fixture
def folded():
    import torch

    torch.manual_seed(0)
    net = RobustnessMLP(48)
    for m in net.body:
        if isinstance(m, torch.nn.BatchNorm1d):     # a trained network's statistics, not the identity
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
    return FoldedMLP(net)


def test_a_batch_on_one_thread_answers_as_on_two_and_the_setting_is_restored(folded):
    blas = ThreadpoolController().select(user_api="blas")
    x = np.random.default_rng(0).standard_normal((10_000, 48)).astype(np.float32)
    with blas.limit(limits=2):
        threaded = folded._forward(x)
        before = [lib.num_threads for lib in ThreadpoolController().select(user_api="blas").lib_controllers]
        one = folded(x)
        after = [lib.num_threads for lib in ThreadpoolController().select(user_api="blas").lib_controllers]
    assert before == after
    for a, b in zip(one, threaded):
        np.testing.assert_array_equal(a, b)


def test_a_single_query_leaves_the_blas_alone(folded, monkeypatch):
    from maniskill_tooluse.metric import model

    calls = []
    monkeypatch.setattr(model, "_blas_libraries", lambda: calls.append(1) or ())
    folded(np.zeros((ONE_THREAD_FROM - 1, 48), np.float32))
    assert not calls
    folded(np.zeros((ONE_THREAD_FROM, 48), np.float32))
    assert calls == [1]
