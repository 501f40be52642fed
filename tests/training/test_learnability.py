"""The learnability gate (issue 7): lite networks + losses learn the synthetic two-style task.

Slow (15 minutes of 2 cores). Run with ``pytest -m slow tests/training/test_learnability.py``;
``bench/learnability.py`` is the same run with a curve (PNG) and history (CSV).
"""

from __future__ import annotations

import pytest
import torch
from linestyle_training.configs import get_config
from linestyle_training.synthetic import LEARNABILITY_OVERRIDES, SyntheticLineTask, train_synthetic

MINUTES = 15.0
THREADS = 2


@pytest.mark.slow
def test_lite_learns_both_styles_within_15_minutes_on_2_cores():
    torch.set_num_threads(THREADS)
    cfg = get_config("lite", list(LEARNABILITY_OVERRIDES))
    task = SyntheticLineTask(cfg.resolution, seed=0)
    history, _ = train_synthetic(
        cfg,
        task,
        seconds=MINUTES * 60 * 4,  # wall cap on a shared machine
        cpu_seconds=MINUTES * 60 * THREADS,  # = 15 minutes of 2 dedicated cores
        eval_every=60.0,
        seed=0,
    )
    final = history[-1]
    for s in (0, 1):
        assert final[f"iou_s{s}"] >= 0.5, final
        # the two styles differ: each prediction is closer to its own style's target
        assert final[f"iou_s{s}"] > final[f"cross_s{s}"], final
    assert final["pred_iou_between_styles"] < 0.95, final
