"""Running the calibrate tool in-process, as its console script would, and judging its answer."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ted_array_driver.core.identification import Recording, detect_steady_state
from ted_array_driver.tools.calibrate import main

#: The small synthetic array of the tests, (axes, segments).
SMALL = (2, 8)


@dataclass(frozen=True)
class Run:
    code: int
    out: str
    err: str


def calibrate(*args: object) -> Run:
    """Run the tool in-process as the console script would, capturing its output."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return Run(code, out.getvalue(), err.getvalue())


def assert_refused(run: Run, output: Path, *phrases: str, notes: bool = False) -> str:
    """Exit 2, one error line naming ``phrases``, no traceback, no output file."""
    assert run.code == 2, run
    lines = run.err.strip().splitlines()
    errors = [line for line in lines if line.startswith('calibrate: error: ')]
    assert len(errors) == 1, run.err
    assert notes or lines == errors, run.err
    assert 'Traceback' not in run.err
    for phrase in phrases:
        assert phrase in errors[0], errors[0]
    assert not output.exists()
    return errors[0]


def refuses(bag: Path, output: Path, *phrases: str, options: tuple[object, ...] = (),
            notes: bool = False) -> str:
    """Calibrate ``bag`` into ``output`` (with ``options``) and assert it refused, naming
    ``phrases``; return the error line."""
    return assert_refused(calibrate(bag, '-o', output, *options), output, *phrases, notes=notes)


def cut(path: Path, fraction: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * fraction)])


# --- fixtures ----------------------------------------------------------------------------------


def replaced(recording: Recording, **changes: object) -> Recording:
    """The recording with some of its arrays replaced."""
    fields: dict[str, object] = dict(
        time_s=recording.time_s, reference_c=recording.reference_c,
        heat_exchanger_c=recording.heat_exchanger_c, joule_a2=recording.joule_a2,
        seebeck_v=recording.seebeck_v, peltier_w=recording.peltier_w, valid=recording.valid)
    fields.update(changes)
    return Recording(**fields)  # type: ignore[arg-type]


def one_window_only(recording: Recording, index: tuple[int, int]) -> Recording:
    """The recording with segment ``index`` usable over one steady run only, the one of 2 s
    or more at the highest V_S (and the 4 s before it): one steady state, which cannot
    tell P from V_S."""
    mask = detect_steady_state(recording).mask[(slice(None), *index)]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    starts, ends = edges[::2], edges[1::2]
    seebeck = recording.seebeck_v[(slice(None), *index)]
    level = [np.nanmean(seebeck[a:b]) if b - a >= 100 else -np.inf
             for a, b in zip(starts, ends, strict=True)]
    longest = int(np.argmax(level))
    valid = recording.valid.copy()
    valid[(slice(None), *index)] = False
    valid[(slice(max(0, int(starts[longest]) - 200), int(ends[longest])), *index)] = True
    return replaced(recording, valid=valid)
