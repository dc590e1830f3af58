"""Seeds of the optimizers: CMA-ES seeds numpy's legacy generator, which takes [0, 2**32 - 1], and reads
0 as "seed from the clock"."""
from __future__ import annotations

CMA_SEED_MAX = 2**32 - 1


def cma_seed(seed: int, offset: int = 0) -> int:
    """``seed + offset`` as CMA-ES's seed: unchanged in [1, 2**32 - 1], wrapped into that range beyond it
    (a run seed near the top of numpy's range plus an optimizer's offset), never 0."""
    s = int(seed) + int(offset)
    return s if 1 <= s <= CMA_SEED_MAX else 1 + (s - 1) % CMA_SEED_MAX
