"""Soak: all 12 tendons cycling through goals for TED_SOAK_S (default 180 s), a bag recorded.

The run of test/system/test_soak.py (test/system/soak.py), measured instead of asserted:

- soak_missed_cycles: control cycles due (elapsed x 50 Hz, elapsed on the sim's clock
  over the states' window: the boards' pace) that the driver's cycle counter did not
  advance by (0 if it advanced by more: a cycle closed at its deadline and its late
  reports ran as one more);
- soak_late_cycles: cycles closed at the deadline with a board's report missing;
- soak_states_not_ok: states with a board not ok (stale, fault, disabled);
- soak_rss_growth_mb: the driver's VmRSS, largest after the warm-up minus its value at
  the end of the warm-up;
- soak_bag_messages_lost: cycles missing in the bag (readings + state) within its range;
- soak_bag_messages: messages in the bag; soak_driver_cpu_pct: the driver's CPU.

Run: ``TED_SOAK_S=600 scripts/in_netns.sh python -m bench bench_soak`` for 10 minutes.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

TEST = Path(__file__).resolve().parents[1] / 'test'
for _path in (TEST, TEST / 'system'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from soak import run_soak  # noqa: E402

SOAK_S = float(os.environ.get('TED_SOAK_S', '180'))


def run() -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix='bench_soak_') as tmp:
        result = run_soak(SOAK_S, Path(tmp) / 'bag')
    print(f'   {result.summary()} (load {" ".join(f"{v:.1f}" for v in os.getloadavg())})',
          flush=True)
    if result.recorder.returncode != 0:
        raise RuntimeError(f'record failed: {result.recorder.stderr[-2000:]}')
    return {
        'soak_duration_s': result.duration_s,
        'soak_missed_cycles': max(0.0, round(result.cycles.missed)),
        'soak_late_cycles': float(result.late_cycles),
        'soak_states_not_ok': float(result.states_not_ok),
        'soak_rss_growth_mb': result.rss_growth_mb,
        'soak_bag_messages_lost': float(result.bag_lost),
        'soak_bag_messages': float(sum(t.count for t in result.bag.values())),
        'soak_driver_cpu_pct': result.driver_cpu_pct,
    }
