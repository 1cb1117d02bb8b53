"""The calibrate tool: real bags (mcap and sqlite3) in, calibration files and reports out.

The bags are synthesised from the extended eq. 23 with known per-segment parameters
(test/calibration_bags.py) and written with rosbags, as the driver and the sim publish.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from calibrate_support import SMALL, Run, assert_refused, calibrate, refuses
from calibration_bags import (
    RATE_HZ,
    READINGS,
    TEMPERATURES,
    Synthetic,
    messages,
    storage_file,
    synthesise,
    write_bag,
)
from numpy.testing import assert_allclose, assert_array_equal
from rosbags.typesys.store import Typestore

import ted_array_driver
from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.estimation.wire import prior_contact_time_s
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import FitMethod, PeltierTerm
from ted_array_driver.core.identification.wire_fit import WireFitMethod

HELPER = Path(__file__).resolve().parents[1] / 'calibration_bags.py'
RESTLESS = ((0, 5), (1, 2))
PNG = b'\x89PNG\r\n\x1a\n'
Items = list[tuple[str, str, int, bytes]]




@dataclass(frozen=True)
class Calibrated:
    bag: Path
    output: Path
    report: Path | None
    run: Run


@pytest.fixture(scope='module')
def calibrations(tmp_path_factory: pytest.TempPathFactory,
                 full_bags: dict[str, Path]) -> dict[str, Calibrated]:
    """The full bag of each storage calibrated once; the mcap one with --report."""
    done = {}
    for storage, bag in full_bags.items():
        root = tmp_path_factory.mktemp(f'out_{storage}')
        output = root / 'calibration.yaml'
        report = root / 'report' if storage == 'mcap' else None
        extra = ['--report', report] if report else []
        done[storage] = Calibrated(bag, output, report, calibrate(bag, '-o', output, *extra))
    return done


@pytest.fixture(params=['mcap', 'sqlite3'])
def calibrated(request: pytest.FixtureRequest,
               calibrations: dict[str, Calibrated]) -> Calibrated:
    return calibrations[request.param]


# --- recovering known parameters ---------------------------------------------------------------


def test_a_bag_synthesised_from_eq23_calibrates_to_its_true_parameters(
        calibrated: Calibrated, full: Synthetic) -> None:
    assert calibrated.run.code == 0, calibrated.run.err
    loaded = Calibration.load(calibrated.output)
    p, q = loaded.params, loaded.quality
    assert q is not None
    assert not np.any(q.method == FitMethod.FALLBACK)
    assert np.all(q.peltier_term == PeltierTerm.FITTED)
    assert_allclose(p.b_ss_c_per_v, full.b_ss, rtol=0.005)
    assert_allclose(p.d_ss_c_per_a2, full.d_ss, rtol=0.01)
    assert_allclose(p.e_ss_c_per_w, full.e_ss, rtol=0.05)
    assert_allclose(p.time_constant_s, full.tau_s, rtol=0.01)
    assert_allclose(p.alpha, full.alpha, atol=0.005)
    assert_allclose(p.b0_c_per_v, full.b0, rtol=0.01)
    assert_allclose(p.b1_c_per_v, full.b1, rtol=0.01)
    assert np.all(q.static_r2 > 0.999)


def test_the_file_names_the_bag_the_rate_and_the_software(calibrated: Calibrated) -> None:
    loaded = Calibration.load(calibrated.output)
    assert loaded.provenance.source == str(calibrated.bag.resolve())
    assert loaded.provenance.software_version == ted_array_driver.__version__
    assert re.match(r'\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00$', loaded.provenance.created)
    assert loaded.rate_hz == RATE_HZ
    assert 'e_ss_c_per_w:' in calibrated.output.read_text()


def test_the_wire_stage_finds_no_lag_in_a_bag_of_eq23_alone(calibrated: Calibrated) -> None:
    # The synthetic reference is eq. 23 itself: no wire lags it, so every segment whose
    # data shows transients gets a short contact time, half or more the shortest (the fast parts
    # of the Peltier work and the gradient move the wire's face off eq. 23's by a little),
    # the others the prior.
    loaded = Calibration.load(calibrated.output)
    assert loaded.wire is not None
    method, tau = loaded.wire.method, loaded.wire.contact_time_s
    seen = method != WireFitMethod.PRIOR
    bounded = method == WireFitMethod.BOUNDED
    assert np.count_nonzero(bounded) >= 0.5 * np.count_nonzero(seen) > 0
    assert_allclose(tau[bounded], 0.4 * prior_contact_time_s())
    assert np.all(tau[seen] <= 0.8 * prior_contact_time_s())
    assert re.search(r'wire contact time \(estimator thermal; [0-9.]+ of the Peltier work at '
                     r'once, [a-z ,.]+, and 0.02 of the gradient\)', calibrated.run.out)


def test_stdout_summarises_the_fit_and_lists_the_worst_segments(calibrated: Calibrated) -> None:
    out = calibrated.run.out
    assert 'fitted: 96 of 96 segments' in out
    assert 'aligned: 6650 readings with a reference within 15 ms' in out
    assert 'worst 8 segments by dynamic RMS:' in out
    table = out.split('worst 8 segments by dynamic RMS:')[1].splitlines()
    assert table[1].split()[:4] == ['axis', 'seg', 'b_ss', 'd_ss']
    assert len([line for line in table if re.match(r'\s+\d+\s+\d+\s+\d', line)]) == 8
    assert f'wrote {calibrated.output}' in out
    assert calibrated.run.err == ''   # nothing to warn about, no progress bar off a terminal


def test_the_report_holds_three_pngs_and_a_summary_of_every_segment(
        calibrations: dict[str, Calibrated]) -> None:
    calibrated = calibrations['mcap']
    assert calibrated.report is not None
    for name in ('static_fit.png', 'dynamic_validation.png', 'parameters.png'):
        data = (calibrated.report / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000, name
    summary = (calibrated.report / 'summary.txt').read_text()
    rows = summary.split('every segment')[1].splitlines()[2:]
    assert len([r for r in rows if r.strip()]) == 96
    pooled = float(re.search(r'pooled R\^2 ([\d.]+)', summary)[1])
    assert pooled > 0.9999
    cal, seed = re.search(r'calibrated median ([\d.]+) .*seed defaults median ([\d.]+)',
                          summary).groups()
    assert float(cal) < 0.1 < float(seed)   # the calibrated model tracks the true plant
    assert sorted(p.name for p in calibrated.report.iterdir()) == [
        'dynamic_validation.png', 'parameters.png', 'static_fit.png', 'summary.txt']


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_the_storage_file_of_a_bag_is_accepted_as_the_bag(
        small_bags: dict[str, Path], tmp_path: Path, storage: str) -> None:
    run = calibrate(storage_file(small_bags[storage]), '-o', tmp_path / 'c.yaml')
    assert run.code == 0 and run.err == '', run.err
    Calibration.load(tmp_path / 'c.yaml', ArrayShape(*SMALL))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bare_storage_file_without_metadata_is_read_whole(
        small_bags: dict[str, Path], tmp_path: Path, storage: str) -> None:
    bare = tmp_path / f'copied{storage_file(small_bags[storage]).suffix}'
    shutil.copyfile(storage_file(small_bags[storage]), bare)
    run = calibrate(bare, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    assert 'a bare storage file (no metadata.yaml)' in run.err
    assert 'recovered 13300 messages' in run.err and 'truncated' not in run.err


@pytest.fixture(scope='module')
def old_store() -> Typestore:
    """A typestore with BoardReadings as it was before the peltier_w field."""
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    share = Path(get_package_share_directory('ted_array_msgs')) / 'msg'
    for name, msgtype in (('BoardReadings', READINGS), ('SegmentTemperatures', TEMPERATURES)):
        text = (share / f'{name}.msg').read_text()
        text = '\n'.join(line for line in text.splitlines() if 'peltier_w' not in line)
        store.register(get_types_from_msg(text, msgtype))
    assert 'peltier_w' not in dict(store.fielddefs[READINGS][1])
    return store


def test_a_bag_recorded_before_peltier_w_existed_calibrates_with_its_own_definitions(
        old_store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'bag', 'mcap', old_store, messages(old_store, small))
    run = calibrate(bag, '-o', tmp_path / 'a.yaml')
    assert run.code == 0, run.err
    # Read past rosbags, the bag's schemas decode it, not the installed (newer) type.
    bare = tmp_path / 'bare.mcap'
    shutil.copyfile(storage_file(bag), bare)
    run = calibrate(bare, '-o', tmp_path / 'b.yaml')
    assert run.code == 0, run.err
    a = Calibration.load(tmp_path / 'a.yaml', ArrayShape(*SMALL))
    b = Calibration.load(tmp_path / 'b.yaml', ArrayShape(*SMALL))
    assert_array_equal(a.params.e_ss_c_per_w, b.params.e_ss_c_per_w)
    assert_allclose(a.params.e_ss_c_per_w, small.e_ss, rtol=0.05)


def test_an_existing_calibration_file_is_replaced_whole(
        small_bags: dict[str, Path], tmp_path: Path) -> None:
    output = tmp_path / 'c.yaml'
    output.write_text('old calibration\n')
    assert calibrate(small_bags['mcap'], '-o', output).code == 0
    Calibration.load(output, ArrayShape(*SMALL))
    assert [p.name for p in tmp_path.iterdir()] == ['c.yaml']   # no temporary file left


def test_the_progress_bar_is_drawn_on_stderr_only_when_asked(
        small_bags: dict[str, Path], tmp_path: Path) -> None:
    shown = calibrate(small_bags['mcap'], '-o', tmp_path / 'a.yaml', '--progress')
    assert shown.code == 0
    assert '\rreading bag' in shown.err and '100.0%' in shown.err and '13300/13300' in shown.err
    assert 'calibrate: identifying 16 segments over 6650 samples' in shown.err
    assert calibrate(small_bags['mcap'], '-o', tmp_path / 'b.yaml').err == ''


# --- bad input ---------------------------------------------------------------------------------


def test_a_missing_path_is_refused(tmp_path: Path) -> None:
    refuses(tmp_path / 'nowhere', tmp_path / 'c.yaml', f'no bag at {tmp_path / "nowhere"}')


def test_a_plain_file_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / 'data.csv').write_text('1,2,3\n')
    refuses(tmp_path / 'data.csv', tmp_path / 'c.yaml', 'is not a rosbag2 bag')


def test_a_directory_without_metadata_or_storage_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'notes.txt').write_text('hello')
    refuses(tmp_path / 'bag', tmp_path / 'c.yaml',
            'is not a rosbag2 bag: it has no metadata.yaml')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_storage_file_overwritten_with_garbage_is_corrupt(
        small_bags: dict[str, Path], tmp_path: Path, storage: str) -> None:
    bag = shutil.copytree(small_bags[storage], tmp_path / 'bag')
    storage_file(bag).write_bytes(b'this is not a bag at all' * 1000)
    refuses(bag, tmp_path / 'c.yaml', 'is truncated or corrupt')


def test_a_missing_topic_is_named_with_the_topics_the_bag_has(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = [m for m in messages(store, small) if m[0] == '/readings']
    bag = write_bag(tmp_path / 'bag', 'mcap', store, items)
    refuses(bag, tmp_path / 'c.yaml', 'has no topic /reference_temperature',
            '(its topics: /readings)')


def test_renamed_topics_in_a_namespace_are_found_with_the_options(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = messages(store, small, readings_topic='/hand/readings',
                     reference_topic='/hand/thermocouples')
    bag = write_bag(tmp_path / 'bag', 'sqlite3', store, items)
    output = tmp_path / 'c.yaml'
    refuses(bag, output, 'has no topic /readings, /reference_temperature (its topics: '
            '/hand/readings, /hand/thermocouples)')
    run = calibrate(bag, '-o', output, '--namespace', 'hand', '--reference-topic', 'thermocouples')
    assert run.code == 0, run.err
    assert 'topics: /hand/readings (6650 readings), /hand/thermocouples' in run.out


def test_a_topic_of_the_wrong_type_is_refused(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = messages(store, small, readings_topic='/unused')
    items = [m for m in items if m[0] != '/unused']
    items += [('/readings', *m[1:]) for m in items]
    bag = write_bag(tmp_path / 'bag', 'mcap', store, sorted(items, key=lambda m: m[2]))
    refuses(bag, tmp_path / 'c.yaml', f'topic /readings has type {TEMPERATURES}, '
            f'expected {READINGS}')


@pytest.mark.parametrize(('changes', 'named'), [
    (lambda t: {'shape': (4, 4)} if t % 500 == 7 else {},
     '/readings mixes 2 x 8 segments (6636 messages), 4 x 4 segments (14 messages)'),
    (lambda t: {'rate_hz': 100.0} if t > 6000 else {},
     '/readings mixes rate_hz 50 (6001 messages), rate_hz 100 (649 messages)'),
], ids=['shapes', 'rates'])
def test_mixed_shapes_or_rates_in_one_bag_are_refused(
        store: Typestore, small: Synthetic, tmp_path: Path, changes, named: str) -> None:
    bag = write_bag(tmp_path / 'bag', 'mcap', store,
                    messages(store, small, reading_changes=changes))
    refuses(bag, tmp_path / 'c.yaml', named)


def test_readings_and_reference_that_do_not_overlap_are_refused(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = messages(store, small, reference_offset_ns=3600 * 10**9)
    bag = write_bag(tmp_path / 'bag', 'mcap', store, items)
    refuses(bag, tmp_path / 'c.yaml', 'the readings (2026-12-14T10:00:00.000+00:00 to',
            'do not overlap in time')


def test_a_reference_offset_beyond_the_tolerance_drops_every_reading(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    # Half a period off: the topics overlap in time, but no reference is within 5 ms.
    bag = write_bag(tmp_path / 'bag', 'mcap', store,
                    messages(store, small, reference_offset_ns=10_000_000))
    refuses(bag, tmp_path / 'c.yaml', 'no reading has a reference within 5 ms',
            'median distance 0.01 s', options=('--tolerance-ms', '5'))


def test_segments_without_steady_states_are_named_and_fail_the_calibration(
        store: Typestore, tmp_path: Path) -> None:
    data = synthesise(SMALL, seed=2, restless=RESTLESS)
    bag = write_bag(tmp_path / 'bag', 'mcap', store, messages(store, data))
    report = tmp_path / 'report'
    refuses(bag, tmp_path / 'c.yaml', '2 of 16 segments could not be fitted',
            'axis 0 segment 5: no steady-state windows',
            'axis 1 segment 2: no steady-state windows', '--allow-partial',
            options=('--report', report))
    assert not report.exists()


def test_allow_partial_keeps_the_seed_values_and_says_so(
        store: Typestore, tmp_path: Path) -> None:
    data = synthesise(SMALL, seed=2, restless=RESTLESS)
    bag = write_bag(tmp_path / 'bag', 'mcap', store, messages(store, data))
    run = calibrate(bag, '-o', tmp_path / 'c.yaml', '--allow-partial', '--report',
                    tmp_path / 'report')
    assert run.code == 0, run.err
    loaded = Calibration.load(tmp_path / 'c.yaml', ArrayShape(*SMALL))
    assert loaded.quality is not None
    fallback = np.zeros(SMALL, dtype=bool)
    fallback[tuple(np.array(RESTLESS).T)] = True
    assert_array_equal(loaded.quality.method == FitMethod.FALLBACK, fallback)
    assert np.all(np.isnan(loaded.quality.static_r2[fallback]))
    seed = seed_params(ArrayShape(*SMALL), RATE_HZ)
    for name in ('b_ss_c_per_v', 'd_ss_c_per_a2', 'e_ss_c_per_w', 'b0_c_per_v', 'b1_c_per_v'):
        assert_allclose(getattr(loaded.params, name)[fallback], getattr(seed, name)[fallback])
    assert_allclose(loaded.params.b_ss_c_per_v[~fallback], data.b_ss[~fallback], rtol=0.005)
    assert ('seed values kept (--allow-partial) for 2 segments: axis 0 segment 5: no '
            'steady-state windows; axis 1 segment 2: no steady-state windows') in run.out
    assert 'note: 2 segments kept the seed values' in run.out
    assert (tmp_path / 'report' / 'parameters.png').read_bytes().startswith(PNG)


def test_a_bag_too_short_to_identify_is_refused(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = messages(store, small)[:200]   # 2 s
    bag = write_bag(tmp_path / 'bag', 'sqlite3', store, items)
    refuses(bag, tmp_path / 'c.yaml', 'too little data')


def test_an_output_directory_that_does_not_exist_is_refused_before_reading(
        tmp_path: Path) -> None:
    refuses(tmp_path / 'nowhere', tmp_path / 'no' / 'c.yaml',
            f'output directory {tmp_path / "no"} does not exist')


def test_a_failed_run_leaves_an_existing_calibration_untouched(tmp_path: Path) -> None:
    output = tmp_path / 'c.yaml'
    output.write_text('the calibration in use\n')
    run = calibrate(tmp_path / 'nowhere', '-o', output)
    assert run.code == 2 and output.read_text() == 'the calibration in use\n'


@pytest.mark.parametrize(('args', 'named'), [
    (['-o', 'c.yaml', '--tolerance-ms', '-1'], '--tolerance-ms must be > 0, got -1'),
    (['-o', 'c.yaml', '--tolerance-ms', 'nan'], '--tolerance-ms must be > 0, got nan'),
    ([], 'the following arguments are required: -o/--output'),
    (['-o', 'c.yaml', '--no-such-option'], 'unrecognized arguments: --no-such-option'),
], ids=['negative', 'nan', 'no-output', 'unknown'])
def test_bad_options_are_one_line_and_exit_2(tmp_path: Path, args: list[str],
                                             named: str) -> None:
    args = [str(tmp_path / a) if a == 'c.yaml' else a for a in args]
    assert_refused(calibrate(tmp_path, *args), tmp_path / 'c.yaml', named)


def test_the_module_runs_as_a_program_and_refuses_without_a_traceback(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, '-m', 'ted_array_driver.tools.calibrate',
                           str(tmp_path / 'nowhere'), '-o', str(tmp_path / 'c.yaml')],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr == f'calibrate: error: no bag at {tmp_path / "nowhere"}: no such file ' \
                          'or directory\n'
    assert done.stdout == ''
