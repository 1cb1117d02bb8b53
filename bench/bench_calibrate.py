"""Wall time of ``calibrate`` per minute of recorded data.

A loopback excitation of the standard calibration program (``ExcitationParams()``, about 4.6
simulated minutes: the driver core against the simulator,
ted_array_sim.experiments.calibration_loop) is written into an mcap bag as the driver and
the sim node publish it: ``readings``
(BoardReadings, stamped with the cycle times) and ``reference_temperature`` (the plant's SMA
temperature plus the thermocouples' 0.05 degC noise, stamped 3 ms later, so that the
alignment interpolates). Then ``python -m ted_array_driver.tools.calibrate BAG -o FILE`` runs
``RUNS`` times as a separate process: the whole wait of a user (start-up and imports,
reading, alignment, identification, the atomic write), first without the report, then with
``--report``. Figures:

- calibrate_seconds_per_recorded_minute: median wall seconds per recorded minute, no report;
- calibrate_with_report_seconds_per_recorded_minute: the same with ``--report DIR``;
- calibrate_recorded_minutes: the length of the bag, minutes.

Run: ``python -m bench bench_calibrate`` (about 1-2 minutes, most of it the excitation).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RUNS = 3
REFERENCE_OFFSET_NS = 3_000_000
START_NS = 1_797_242_400 * 1_000_000_000
READINGS = 'ted_array_msgs/msg/BoardReadings'
TEMPERATURES = 'ted_array_msgs/msg/SegmentTemperatures'


def write_excitation_bag(path: Path, storage: str = 'mcap', seed: int = 0) -> float:
    """Run the standard excitation in the loopback and write it as a bag; return seconds."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ted_array_driver.io.typestore import make_typestore
    from ted_array_sim.experiments.calibration_loop import REFERENCE_NOISE_C, excite
    from ted_array_sim.loopback import Loopback

    loop = Loopback()
    trace = excite(loop, seed=seed)
    rng = np.random.default_rng(seed)
    reference = trace.truth_c + REFERENCE_NOISE_C * rng.standard_normal(trace.truth_c.shape)
    store = make_typestore()
    names = {name for name, _ in store.fielddefs[READINGS][1]}
    time_cls = store.types['builtin_interfaces/msg/Time']
    header_cls = store.types['std_msgs/msg/Header']
    shape = trace.seebeck_v.shape[1:]

    def header(stamp_ns: int) -> Any:
        return header_cls(stamp=time_cls(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                          frame_id='ted_array')

    def f32(values: np.ndarray) -> np.ndarray:
        return np.asarray(values, dtype=np.float32).ravel()

    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        readings = writer.add_connection('/readings', READINGS, typestore=store)
        temps = writer.add_connection('/reference_temperature', TEMPERATURES, typestore=store)
        for t, time_s in enumerate(trace.time_s):
            stamp = START_NS + int(round(time_s * 1e9))
            fields = dict(
                header=header(stamp), axes=shape[0], segments_per_axis=shape[1],
                rate_hz=loop.config.estimation_rate_hz, cycle=t + 1,
                heat_exchanger_c=float(trace.heat_exchanger_c[t]),
                seebeck_v=f32(trace.seebeck_v[t]), current_a=f32(trace.current_a[t]),
                duty=f32(trace.duty[t]), joule_a2=f32(trace.joule_a2[t]),
                peltier_w=f32(trace.peltier_w[t]), valid=f32(trace.valid[t]).astype(np.uint8))
            message = store.types[READINGS](**{k: v for k, v in fields.items() if k in names})
            writer.write(readings, stamp + 1_000_000, store.serialize_cdr(message, READINGS))
            ref_stamp = stamp + REFERENCE_OFFSET_NS
            message = store.types[TEMPERATURES](
                header=header(ref_stamp), axes=shape[0], segments_per_axis=shape[1],
                temperature_c=f32(reference[t]))
            writer.write(temps, ref_stamp + 1_000_000,
                         store.serialize_cdr(message, TEMPERATURES))
    return float(trace.time_s[-1] - trace.time_s[0] + 1.0 / loop.config.estimation_rate_hz)


def time_calibrate(bag: Path, output: Path, *extra: str) -> float:
    """Return the wall seconds of one ``calibrate`` process (it must succeed)."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'ted_array_driver.tools.calibrate', str(bag),
                           '-o', str(output), '--no-progress', *extra],
                          capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f'calibrate failed ({done.returncode}): {done.stderr.strip()}')
    return elapsed


def run(runs: int = RUNS) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        started = time.perf_counter()
        recorded_s = write_excitation_bag(bag)
        print(f'   excitation bag: {recorded_s:.1f} s recorded, made in '
              f'{time.perf_counter() - started:.1f} s', flush=True)
        minutes = recorded_s / 60.0
        plain = [time_calibrate(bag, Path(tmp) / 'cal.yaml') for _ in range(runs)]
        report = [time_calibrate(bag, Path(tmp) / 'cal.yaml', '--report', str(Path(tmp) / 'r'))
                  for _ in range(runs)]
    print(f'   calibrate: {", ".join(f"{s:.2f}" for s in plain)} s; with --report: '
          f'{", ".join(f"{s:.2f}" for s in report)} s', flush=True)
    return {
        'calibrate_seconds_per_recorded_minute': statistics.median(plain) / minutes,
        'calibrate_with_report_seconds_per_recorded_minute': statistics.median(report) / minutes,
        'calibrate_recorded_minutes': minutes,
    }
