"""The demo and the calibration loop on the sim's clock at two time rates: does the pace matter?

`make demo` with ``--sim-time`` (sim and driver under ``use_sim_time``, the sim publishing
/clock) at ``rate_factor`` 1 and 3, each a fresh pair of processes:

- sim_time_demo_rms_c_rate1 / _rate3: the estimate's RMS against the sim's truth, the
  truth interpolated at each state's stamp, both stamps in simulated time;
- sim_time_demo_max_c_rate1 / _rate3: the largest error, same samples;
- sim_time_demo_rms_diff_c: |RMS at 3x - RMS at 1x|. With one clock the stamps align
  exactly at any rate; what differs is the loop's latency in simulated time (3x at 3x),
  and whether the machine keeps up with 3x the frames.

The calibration loop of test/system/test_calibration_loop.py (sim seed 5, the driver on
the seed's values, the excitation through the action, `record`, `calibrate`) with both
processes under ``use_sim_time``, at each rate:

- sim_time_calibration_rms_c_rate1 / _rate3: the fitted calibration's estimate RMS against
  the truth on the same plant in simulated time (the loopback, goals cycling), which
  judges the calibration alone;
- sim_time_calibration_rms_diff_c: their difference.

Run: ``scripts/in_netns.sh python -m bench bench_sim_time`` (udp_multicast needs the netns).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TEST = Path(__file__).resolve().parents[1] / 'test'
for _path in (TEST, TEST / 'system'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from hand import SystemHand  # noqa: E402
from support import Proc, executable_path  # noqa: E402
from test_calibration_loop import SIM_SEED, loopback_rms, run_excitation  # noqa: E402

from ted_array_driver.core.calibration_file import Calibration  # noqa: E402

RATES = (1.0, 3.0)


def demo_errors(rate_factor: float, folder: Path) -> tuple[float, float]:
    """Run the demo at ``rate_factor`` in sim time; return its estimate RMS and max, degC."""
    subprocess.run(
        [sys.executable, '-m', 'ted_array_driver.tools.demo', '--sim-time',
         '--rate-factor', str(rate_factor), '-o', str(folder)],
        check=True, stdout=subprocess.DEVNULL, timeout=600.0)
    summary = (folder / 'summary.txt').read_text()
    found = re.search(r'estimate against truth: RMS ([\d.]+) degC, max ([\d.]+) degC', summary)
    if found is None:
        raise RuntimeError(f'no estimate figures in {folder / "summary.txt"}:\n{summary}')
    return float(found[1]), float(found[2])


def calibration_rms(rate_factor: float, folder: Path) -> float:
    """Excite, record and calibrate at ``rate_factor`` in sim time; the fit's RMS, degC."""
    hand = SystemHand(driver={'calibration_file': "''", 'use_sim_time': True},
                      sim={'seed': SIM_SEED, 'rate_factor': rate_factor,
                           'truth_rate_hz': 50.0, 'use_sim_time': True}, priority=True)
    bag, output = folder / 'excitation', folder / 'hand.yaml'
    recorder = None
    try:
        hand.start()
        recorder = Proc.executable('record', '-o', str(bag), 'readings', 'reference_temperature')
        time.sleep(2.0)      # as the test: the recorder subscribes
        result = run_excitation(hand, plateau_s=0.0)
        if not result.success:
            raise RuntimeError(f'excitation at {rate_factor:g}x: {result.message}')
    finally:
        if recorder is not None:
            recorder.stop(signal.SIGINT, timeout_s=30.0)
        hand.close()
    done = Proc([executable_path('calibrate'), str(bag), '-o', str(output)]).wait(300.0)
    if done.returncode != 0:
        raise RuntimeError(f'calibrate at {rate_factor:g}x: {done.stderr[-2000:]}')
    return loopback_rms(Calibration.load(output).params)


def run() -> dict[str, float]:
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='bench_sim_time_') as tmp:
        for rate in RATES:
            rms, worst = demo_errors(rate, Path(tmp) / f'rate{rate:g}')
            figures[f'sim_time_demo_rms_c_rate{rate:g}'] = rms
            figures[f'sim_time_demo_max_c_rate{rate:g}'] = worst
            print(f'   demo in sim time at {rate:g}x: estimate RMS {rms:.2f} degC, max '
                  f'{worst:.2f} (load {" ".join(f"{v:.1f}" for v in os.getloadavg())})',
                  flush=True)
        for rate in RATES:
            rms = calibration_rms(rate, Path(tmp) / f'calibration{rate:g}')
            figures[f'sim_time_calibration_rms_c_rate{rate:g}'] = rms
            print(f'   calibration loop in sim time at {rate:g}x: the fit estimates with RMS '
                  f'{rms:.2f} degC', flush=True)
    for what in ('demo', 'calibration'):
        figures[f'sim_time_{what}_rms_diff_c'] = abs(
            figures[f'sim_time_{what}_rms_c_rate3'] - figures[f'sim_time_{what}_rms_c_rate1'])
    return figures
