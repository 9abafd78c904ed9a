"""The real-time budget (app/lab/snapshot.py `budget_info`) and its panel's table
(app/lab/ui_budget.py): the numbers are the timings' own percentiles, in the units shown."""

from __future__ import annotations

import numpy as np
import pytest

from app.lab.snapshot import LoopStats, budget_info
from app.lab.ui_budget import budget_markdown


def test_budget_holds_the_percentiles_of_the_loops_timings_and_the_table_shows_them():
    stats = LoopStats()
    rng = np.random.default_rng(3)
    ticks_s = rng.uniform(40e-6, 120e-6, 1999).tolist() + [2.1e-3]  # one MPC tick
    stats.tick_s.extend(ticks_s)
    stats.mpc_s.extend([0.8e-3, 1.0e-3, 1.2e-3, 5.0e-3])
    stats.stepping_s.extend([10e-6] * 99 + [40e-6])
    stats.dropped_sim_s = 0.25
    b = budget_info(stats, 0.5e-3, {"PIQP_MAX_ITER": 2})
    ticks = np.array(stats.tick_s)  # the deque keeps the newest 2000
    assert b["tick_share_mean"] == float(ticks.mean()) / 0.5e-3
    assert b["tick_share_max"] == np.float64(2.1e-3) * (1.0 / 0.5e-3)  # 420 %: behind there
    assert b["mpc_ms_p50"] == pytest.approx(1.1, rel=1e-12)
    assert b["mpc_ms_max"] == pytest.approx(5.0, rel=1e-12)
    assert b["stepping_us_p50"] == pytest.approx(10.0, rel=1e-12)
    text = budget_markdown(b)
    assert "| CP-MPC solve [ms] | 1.10 |" in text and "| 5.00 |" in text
    assert f"Tick mean **{100 * b['tick_share_mean']:.0f} %**" in text
    assert "| 420 |" in text
    assert "2× PIQP_MAX_ITER" in text and "0.25 s" in text


def test_an_empty_loop_has_no_numbers_yet():
    b = budget_info(LoopStats(), 0.5e-3, {})
    assert b["mpc_ms_p50"] is None and b["tick_share_mean"] is None
    assert "–" in budget_markdown(b) and "none" in budget_markdown(b)
