"""Atomic writes: a reader sees the old file or the whole new one (core/atomic_write.py)."""

from __future__ import annotations

import pathlib
import stat

import pytest

from ted_array_driver.core.atomic_write import atomic_write, atomic_write_text


def test_a_written_file_replaces_the_old_one_whole(tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'table.txt'
    path.write_text('old\n')
    atomic_write_text(path, 'new\n')
    assert path.read_text() == 'new\n'
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ['table.txt']


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'figure.png'
    path.write_bytes(b'old')

    def half_then_fail(temporary: pathlib.Path) -> None:
        temporary.write_bytes(b'ha')
        raise RuntimeError('disk full')

    with pytest.raises(RuntimeError, match='disk full'):
        atomic_write(path, half_then_fail)
    assert path.read_bytes() == b'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['figure.png']


def test_a_missing_directory_is_an_os_error_and_creates_nothing(
        tmp_path: pathlib.Path) -> None:
    with pytest.raises(OSError):
        atomic_write_text(tmp_path / 'absent' / 'x.yaml', 'x')
    assert list(tmp_path.iterdir()) == []
