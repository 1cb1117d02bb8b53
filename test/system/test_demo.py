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


def test_the_demo_on_the_sims_clock_compares_estimate_and_truth_in_sim_time(tmp_path) -> None:
    out = tmp_path / 'demo'
    with Proc.python('-m', 'ted_array_driver.tools.demo', '-o', str(out), '--steps', '2',
                     '--sim-time', '--rate-factor', '1', '--channel', '239.74.163.98') as demo:
        finished = demo.wait(300.0)
    assert finished.returncode == 0, finished.stdout[-3000:] + finished.stderr[-3000:]
    summary = (out / 'summary.txt').read_text()
    assert summary.count('ok ') == 2 and 'FAIL' not in summary
    assert 'use_sim_time' in (out / 'driver.log').read_text()     # the driver said so
    # The states' stamps (the driver's) and the truth's (the sim's) on one clock: the
    # estimate compared with the truth at its stamp (1.4 degC RMS measured; states
    # stamped on the wall clock would all be compared with the truth's last sample).
    rms = float(summary.split('estimate against truth: RMS ')[1].split()[0])
    assert rms < 5.0, summary


def test_the_demo_refuses_a_rate_factor_out_of_range(tmp_path) -> None:
    with Proc.python('-m', 'ted_array_driver.tools.demo', '-o', str(tmp_path / 'demo'),
                     '--sim-time', '--rate-factor', '0') as demo:
        finished = demo.wait(60.0)
    assert finished.returncode == 2 and 'rate-factor' in finished.stderr
    assert not (tmp_path / 'demo').exists()            # refused before anything started
