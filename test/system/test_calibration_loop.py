"""The calibration loop end to end, with the real processes: excite, record, fit, deploy.

sim (per-segment spread) + driver with the seed's default parameters; the driver's
run_excitation action plays the program while `record` writes readings and the sim's
reference thermocouples to a bag; `calibrate` fits the bag. The calibration estimates
clearly better than the defaults on the sim's plant, judged in simulated time (the loopback
of the same seed: one clock, so that the figure is the calibration's, not how a loaded
machine scheduled the processes); the driver restarted with it runs and tracks the truth.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
import yaml
from hand import AXES, LIVE_RMS_BOUND_C, SystemHand, estimate_error_c
from support import ActionClient, Proc, executable_path
from ted_array_msgs.action import RunExcitation
from ted_array_msgs.msg import ArrayState

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.io.bags import read_messages
from ted_array_sim.experiments import calibration_loop as ex
from ted_array_sim.loopback import Loopback

pytestmark = pytest.mark.system

#: The sim's time rate. Real time: on today's 2-core CI machines the driver takes 60-75% of a
#: core at 50 Hz and the sim ~55%, so at 2x they need more than the machine has, cycles close
#: with reports missing and the excitation's plateaus are lost (calibrate refused 57 of 96
#: segments so). The calibrate tool's time base is the driver's cycle counter either way.
RATE_FACTOR = 1.0
#: The sim's seed: its plant's per-segment spread, which the loopback evaluation shares.
SIM_SEED = 5
#: degC RMS of the calibrated estimates against the truth, goals cycling in simulated time
#: (measured 0.78, the seed defaults 2.54).
FITTED_RMS_BOUND_C = 1.2


def loopback_rms(params: EstimatorParams | None, seconds: float = 12.0) -> float:
    """Estimate RMS against the truth, goals cycling, on the sim's plant in simulated time."""
    loop = Loopback(params=params, seed=SIM_SEED)
    loop.keep_states = False
    return ex.estimate_errors(ex.cycle_goals(loop, seconds, seed=1)).rms_c


def cycle_goals_rms(hand: SystemHand, seconds: float, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    since = time.time()
    end = since + seconds
    while time.time() < end:
        hand.set_goals(list(range(AXES)), rng.integers(0, 9, AXES).tolist())
        time.sleep(min(8.0 / RATE_FACTOR, max(0.0, end - time.time())))
    return estimate_error_c(hand, since + 1.0)


def run_excitation(hand: SystemHand, plateau_s: float) -> RunExcitation.Result:
    client = ActionClient(hand.node, RunExcitation, 'run_excitation')
    # Discovery of an action server (three services, two topics) can take a while on a
    # loaded 2-core machine.
    if not client.wait_for_server(timeout_sec=30.0):
        driver = hand.driver
        alive = driver is not None and driver.alive()
        output = driver.output()[1][-2000:] if driver is not None else ''
        raise AssertionError(f'no run_excitation server after 30 s (driver alive: {alive})'
                             f'\n{output}')
    future = client.send_goal_async(RunExcitation.Goal(plateau_s=plateau_s, levels=0, seed=3))
    while not future.done():
        time.sleep(0.05)
    handle = future.result()
    assert handle.accepted
    result = handle.get_result_async()
    while not result.done():
        time.sleep(0.2)
    return result.result().result


@pytest.mark.timeout(900)   # the excitation alone is 275 s at real time
def test_excite_record_calibrate_deploy_makes_the_estimates_clearly_better(tmp_path) -> None:
    sim = {'seed': SIM_SEED, 'rate_factor': RATE_FACTOR, 'truth_rate_hz': 50.0}
    # The sim and the driver at nice -5 (SystemHand): a driver descheduled behind the
    # recorder or the probe loses samples of the excitation.
    hand = SystemHand(driver={'calibration_file': "''"}, sim=sim, priority=True)
    bag = tmp_path / 'excitation'
    output = tmp_path / 'hand.yaml'
    recorder = None
    try:
        hand.start()
        recorder = Proc.executable('record', '-o', str(bag), 'readings', 'reference_temperature')
        time.sleep(2.0)
        result = run_excitation(hand, plateau_s=0.0)   # the default program
        assert result.success, result.message
        finished = recorder.stop(signal.SIGINT, timeout_s=30.0)
        assert finished.returncode == 0, finished.stderr

        calibrate = Proc([executable_path('calibrate'), str(bag), '-o', str(output),
                          '--report', str(tmp_path / 'report')])
        done = calibrate.wait(300.0)
        assert done.returncode == 0, done.stderr
        calibration = Calibration.load(output)
        assert calibration.provenance.source.endswith('excitation')
        assert (tmp_path / 'report' / 'static_fit.png').stat().st_size > 10_000
        document = yaml.safe_load(output.read_text())
        assert document['rate_hz'] == 50.0

        hand.kill(hand.driver, signal.SIGINT)
        restarted = time.time()
        hand.start_driver(calibration_file=str(output))
        hand.wait_state(lambda s: s.cycle > 20 and all(
            b == ArrayState.BOARD_OK for b in s.board_status), 30.0, 'driver back',
            since=restarted)
        fitted_rms, _ = cycle_goals_rms(hand, 12.0, seed=1)
    finally:
        if recorder is not None and recorder.alive():       # a failed excitation
            recorder.stop(signal.SIGINT, timeout_s=30.0)
        hand.close()
    calibrated_c, defaults_c = loopback_rms(calibration.params), loopback_rms(None)
    print(f'\nestimate RMS against the sim truth in simulated time: seed defaults '
          f'{defaults_c:.2f} degC, calibrated {calibrated_c:.2f} degC; live, calibrated: '
          f'{fitted_rms:.2f} degC'
          f'{"" if hand.prioritised else " (sim and driver at normal priority)"}')
    # Clearly better, on the plant the bag came from.
    assert calibrated_c <= FITTED_RMS_BOUND_C
    assert calibrated_c < 0.5 * defaults_c
    # Deployed: the restarted driver runs on it and tracks the truth.
    assert fitted_rms <= LIVE_RMS_BOUND_C
    # The bag holds what the calibration was made from.
    topics = {m.topic for m in read_messages(bag, ['readings', 'reference_temperature'])}
    assert topics == {'/readings', '/reference_temperature'}
