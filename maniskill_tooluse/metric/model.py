"""The paper's network (§VI-B): three hidden layers 128-128-64, each Linear → ReLU → BatchNorm, a
sigmoid cage-status head and a linear value head; and its inference form with the batch norms folded
into the following linear layers (numpy, float32), which answers a CMA-ES population in one product.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
from torch import nn

HIDDEN = (128, 128, 64)
#: Batches from this many rows run their matrix products on one BLAS thread. The planner's batches
#: (10^4 rows of 128-wide layers) took 4.7x longer with OpenBLAS's two threads than with one on the
#: loaded 2 cores here (bench/metric_latency.py); parallelism comes from the rollout worker processes.
ONE_THREAD_FROM = 64


@lru_cache(maxsize=1)
def _blas_libraries() -> tuple:
    """The BLAS libraries loaded in this process (threadpoolctl): numpy's OpenBLAS, torch's."""
    from threadpoolctl import ThreadpoolController

    return tuple(ThreadpoolController().select(user_api="blas").lib_controllers)


def clamp_value(metric: str, value: np.ndarray) -> np.ndarray:
    """The labels' ranges hold by definition (Q_mee >= 0; Q_pcc = -ε_min <= 0): a value the network
    answers past them (extrapolating, or noise around a label of 0) is clamped back. The planner's
    queries and the test scores both read the network through this."""
    return np.maximum(value, 0.0) if metric == "mee" else np.minimum(value, 0.0)


class RobustnessMLP(nn.Module):
    """``forward(x) -> (status logit (B,), normalized value (B,))``; x is already normalized."""

    def __init__(self, n_in: int, hidden=HIDDEN):
        super().__init__()
        layers, prev = [], n_in
        for h in hidden:
            layers += [nn.Linear(prev, h), nn.ReLU(), nn.BatchNorm1d(h)]
            prev = h
        self.body = nn.Sequential(*layers)
        self.status = nn.Linear(prev, 1)
        self.value = nn.Linear(prev, 1)

    def forward(self, x: torch.Tensor):
        h = self.body(x)
        return self.status(h).squeeze(-1), self.value(h).squeeze(-1)


class FoldedMLP:
    """Eval-mode network as plain matrices: ReLU(x W1 + b1) → … with every BatchNorm's affine map folded
    into the next layer. Same outputs as ``RobustnessMLP.eval()`` up to float32 rounding."""

    def __init__(self, net: RobustnessMLP):
        net = net.eval()
        mods = list(net.body)
        self.layers = []
        scale = shift = None
        with torch.no_grad():
            for i in range(0, len(mods), 3):
                lin, bn = mods[i], mods[i + 2]
                w = lin.weight.double().numpy().T.copy()
                b = lin.bias.double().numpy().copy()
                if scale is not None:  # previous BN: h' = h * scale + shift feeds this layer
                    b = b + shift @ w
                    w = w * scale[:, None]
                self.layers.append((w.astype(np.float32), b.astype(np.float32)))
                g = bn.weight.double().numpy() / np.sqrt(bn.running_var.double().numpy() + bn.eps)
                scale, shift = g, bn.bias.double().numpy() - bn.running_mean.double().numpy() * g
            wh = torch.cat([net.status.weight, net.value.weight]).double().numpy().T
            bh = torch.cat([net.status.bias, net.value.bias]).double().numpy()
            self.head = ((wh * scale[:, None]).astype(np.float32), (bh + shift @ wh).astype(np.float32))

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = np.asarray(x, np.float32)
        libs = _blas_libraries() if len(h) >= ONE_THREAD_FROM else ()
        threads = [lib.get_num_threads() for lib in libs]
        for lib in libs:
            lib.set_num_threads(1)
        try:
            return self._forward(h)
        finally:
            for lib, n in zip(libs, threads):
                lib.set_num_threads(n)

    def _forward(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for w, b in self.layers:
            h = h @ w
            h += b
            np.maximum(h, 0, out=h)
        out = h @ self.head[0] + self.head[1]
        return out[:, 0], out[:, 1]
