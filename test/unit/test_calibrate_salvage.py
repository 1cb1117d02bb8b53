"""Bags cut off by a kill or a crash: salvaged up to the cut, or refused clearly."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from calibrate_support import SMALL, calibrate, cut, refuses
from calibration_bags import (
    Synthetic,
    messages,
    storage_file,
    write_bag,
)
from numpy.testing import assert_allclose
from rosbags.typesys.store import Typestore

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import FitFailure

HELPER = Path(__file__).resolve().parents[1] / 'calibration_bags.py'


def test_a_bag_with_a_stamp_offset_and_lost_messages_still_calibrates(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    n = small.time_s.shape[0]
    # 1 % of the readings: scattered losses cost steady-state windows (the identification
    # needs 2 s without a gap), 3 % would fail segments; references are interpolated across.
    lost_readings, lost_reference = rng.random(n) < 0.01, rng.random(n) < 0.03
    items = messages(store, small, reference_offset_ns=6_000_000, drop_readings=lost_readings,
                     drop_reference=lost_reference)
    bag = write_bag(tmp_path / 'bag', 'mcap', store, items)
    run = calibrate(bag, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    interior = lost_readings[np.flatnonzero(~lost_readings)[0]:np.flatnonzero(~lost_readings)[-1]]
    assert f'{int(interior.sum())} cycles missing' in run.out
    loaded = Calibration.load(tmp_path / 'c.yaml', ArrayShape(*SMALL))
    assert_allclose(loaded.params.b_ss_c_per_v, small.b_ss, rtol=0.005)
    assert_allclose(loaded.params.d_ss_c_per_a2, small.d_ss, rtol=0.02)
    assert_allclose(loaded.params.e_ss_c_per_w, small.e_ss, rtol=0.1)
    assert_allclose(loaded.params.time_constant_s, small.tau_s, rtol=0.03)


# --- truncated bags ----------------------------------------------------------------------------


def cut_copy(bags: dict[str, Path], tmp_path: Path, fraction: float) -> Path:
    """A copy of the mcap bag in ``bags``, its storage file cut to ``fraction`` of its size."""
    bag = shutil.copytree(bags['mcap'], tmp_path / 'bag')
    cut(storage_file(bag), fraction)
    return bag


def test_a_cut_mcap_file_is_salvaged_up_to_the_cut(
        full_bags: dict[str, Path], full: Synthetic, tmp_path: Path) -> None:
    bag = cut_copy(full_bags, tmp_path, 0.97)
    run = calibrate(bag, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    # The cut may part the last reading from its reference: a note may follow.
    warning = run.err.splitlines()[0]
    assert warning.startswith('calibrate: warning: bag truncated: ')
    assert 'rosbags cannot read it' in warning and 'the file ends before its footer' in warning
    assert 'Traceback' not in run.err
    recovered = int(re.search(r'recovered (\d+) messages', warning)[1])
    assert 0.9 * 2 * full.time_s.size < recovered < 2 * full.time_s.size
    loaded = Calibration.load(tmp_path / 'c.yaml')
    assert_allclose(loaded.params.b_ss_c_per_v, full.b_ss, rtol=0.005)


def test_a_killed_recording_without_metadata_is_salvaged(
        full_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = cut_copy(full_bags, tmp_path, 0.97)
    (bag / 'metadata.yaml').unlink()
    run = calibrate(bag, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    assert 'it has no metadata.yaml, so its recording was cut off' in run.err
    assert 'salvaged' in run.out


def test_a_split_recording_without_metadata_is_read_from_all_its_files(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    # rosbag2 splits long recordings into bag_0.mcap, bag_1.mcap, ...; here each file holds
    # one topic, so neither alone has both.
    items = messages(store, small)
    split = tmp_path / 'split'
    split.mkdir()
    for index, topic in enumerate(('/readings', '/reference_temperature')):
        part = write_bag(tmp_path / f'part{index}', 'mcap', store,
                         [m for m in items if m[0] == topic])
        shutil.copyfile(storage_file(part), split / f'split_{index}.mcap')
    run = calibrate(split, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    assert 'split_0.mcap, ' in run.err and 'recovered 13300 messages' in run.err


def test_a_killed_recording_without_a_topic_names_the_topics_it_has(
        store: Typestore, small: Synthetic, tmp_path: Path) -> None:
    items = [m for m in messages(store, small) if m[0] == '/readings']
    bag = write_bag(tmp_path / 'bag', 'sqlite3', store, items)
    (bag / 'metadata.yaml').unlink()
    refuses(bag, tmp_path / 'c.yaml',
            'has no topic /reference_temperature (its topics: /readings)')


def test_a_bag_cut_inside_its_first_chunk_is_refused_clearly(
        full_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = cut_copy(full_bags, tmp_path, 0.02)
    refuses(bag, tmp_path / 'c.yaml', 'is truncated or corrupt: no complete message in it')


def test_a_bag_cut_too_early_to_calibrate_says_so(
        full_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = cut_copy(full_bags, tmp_path, 0.3)
    error = refuses(bag, tmp_path / 'c.yaml', 'could not be fitted', 'the bag was cut off: only',
                    notes=True)
    # The simplified models take the segments with one steady state (PeltierTerm.PRIOR);
    # the ones left are named with their reason.
    assert any(f.description in error for f in FitFailure if f != FitFailure.NONE)


def sigkill_after_first_line(args: list[str]) -> str:
    """Run ``args``, SIGKILL it once it has printed its first line, and return that line."""
    writer = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    try:
        line = writer.stdout.readline() if writer.stdout else ''
        writer.send_signal(signal.SIGKILL)
        writer.wait(timeout=30)
    finally:
        if writer.poll() is None:
            writer.kill()
            writer.wait()
    return line


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_sigkilled_recording_is_salvaged(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / 'bag'
    line = sigkill_after_first_line([sys.executable, str(HELPER), str(bag), storage, '2x8', '1'])
    assert line.startswith('written '), line
    assert not (bag / 'metadata.yaml').exists()
    run = calibrate(bag, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    assert 'its recording was cut off' in run.err
    assert 'recovered 13300 messages' in run.err   # every flushed message
    assert ('the file ends before its footer' in run.err) == (storage == 'mcap')
    Calibration.load(tmp_path / 'c.yaml', ArrayShape(*SMALL))


HOT_JOURNAL_WRITER = """
import pathlib, sqlite3, sys, time
connection = sqlite3.connect(sys.argv[1], isolation_level=None)
connection.execute('PRAGMA cache_size=1')   # spill pages to the file: a hot journal
connection.execute('BEGIN')
for i in range(2000):
    connection.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                       (i, b'x' * 2000))
print('inside the transaction', flush=True)
time.sleep(600)
"""


def test_a_sqlite3_bag_killed_inside_a_transaction_is_read_without_changing_it(
        small_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = shutil.copytree(small_bags['sqlite3'], tmp_path / 'bag')
    (bag / 'metadata.yaml').unlink()
    database = storage_file(bag)
    line = sigkill_after_first_line([sys.executable, '-c', HOT_JOURNAL_WRITER, str(database)])
    assert line.startswith('inside'), line
    journal = database.with_name(database.name + '-journal')
    before = (database.read_bytes(), journal.read_bytes())
    run = calibrate(bag, '-o', tmp_path / 'c.yaml')
    assert run.code == 0, run.err
    assert 'after rolling back a cut off transaction on a copy' in run.err
    assert 'recovered 13300 messages' in run.err   # the committed ones, not the cut off 2000
    assert (database.read_bytes(), journal.read_bytes()) == before   # the bag is untouched
