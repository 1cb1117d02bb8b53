"""`make demo`'s main job runs: both processes, the action, the summary and the figure."""

from __future__ import annotations

import pytest
from support import Proc

pytestmark = pytest.mark.system


def test_the_demo_plays_its_goals_and_writes_its_summary_and_figure(tmp_path) -> None:
    out = tmp_path / 'demo'
    with Proc.python('-m', 'ted_array_driver.tools.demo', '-o', str(out), '--steps', '3',
                     '--channel', '239.74.163.99') as demo:
        finished = demo.wait(300.0)
    assert finished.returncode == 0, finished.stdout[-3000:] + finished.stderr[-3000:]
    summary = (out / 'summary.txt').read_text()
    assert summary.count('ok ') == 3 and 'FAIL' not in summary
    assert 'estimate against truth: RMS' in summary
    assert (out / 'demo.png').stat().st_size > 20_000
    assert "exit codes after SIGINT: {'sim': 0, 'driver': 0}" in summary
