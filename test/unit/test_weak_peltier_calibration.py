"""Calibration of a simulated hand whose Peltier work is weakly excited: a file for every
healthy segment, and the report says why each simplified model was simplified (issue 12).

The sim variant: one axis (seed 2, 15% spread) excited with a single shallow cooling plateau
(duty -0.08) and heating-only random steps, so that Q = i duty V_S is small and the steady
states few; the seed's calibrate refused such segments on a plant written apart from the
project (e_ss 0-10 against a true 7). The run is the driver core and the sim in one process
(ted_array_sim.loopback).
"""

from __future__ import annotations

import numpy as np
import pytest
from calibrate_support import one_window_only, replaced

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.calibration_fit import calibrate_recording
from ted_array_driver.core.excitation import ExcitationParams
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import (
    SIMPLIFIED,
    FitMethod,
    IdentificationOptions,
    PeltierTerm,
    detect_steady_state,
    fit_static,
)
from ted_array_driver.tools.report import summary_text
from ted_array_sim.experiments.calibration_loop import excite, recording
from ted_array_sim.loopback import Loopback, default_driver_config

WEAK_PELTIER = ExcitationParams(heat_levels=(0.14, 0.46), cool_levels=(-0.08,),
                                transient_s=30.0, transient_duty=(0.0, 0.6))


@pytest.fixture(scope='module')
def weak():
    loop = Loopback(default_driver_config(axes=1), seed=2, spread=0.15)
    loop.keep_states = False
    return recording(excite(loop, WEAK_PELTIER, seed=3))


def test_every_healthy_segment_is_calibrated(weak, tmp_path) -> None:
    calibration, identification, fallback = calibrate_recording(weak, 'weak peltier', False)
    assert fallback == []
    quality = calibration.quality
    assert quality is not None
    assert np.all(quality.method != FitMethod.FALLBACK)
    assert 'simplified models' not in summary_text(calibration, ['weak'], full=False)
    # A segment whose Q the recording cannot tell from P (here made proportional to it):
    # the seed's two-regressor model there, and the report says why, in words.
    peltier = weak.peltier_w.copy()
    peltier[:, 0, 3] = 0.12 * weak.joule_a2[:, 0, 3]
    calibration, identification, fallback = calibrate_recording(
        replaced(weak, peltier_w=peltier), 'weak peltier', False)
    assert fallback == []
    quality = calibration.quality
    assert quality is not None
    simplified = np.isin(quality.peltier_term, SIMPLIFIED)
    assert np.argwhere(simplified).tolist() == [[0, 3]]
    text = summary_text(calibration, ['weak'], full=False)
    assert 'simplified models, 1 of 8 fitted segments' in text
    assert f'axis 0 segment 3: {PeltierTerm.NOT_SEPARABLE.description}' in text
    # the file keeps the model each segment got
    path = tmp_path / 'weak.yaml'
    calibration.save(path)
    loaded = Calibration.load(path, ArrayShape(1, 8)).quality
    assert loaded is not None and np.array_equal(loaded.peltier_term, quality.peltier_term)
    # the fit never trades the weak term against the others: e_ss >= 0, the gains in range
    static = identification.static
    assert np.all(static.e_ss_c_per_w >= 0.0)
    # nor lets two windows at nearly proportional P and V_S set b_ss on their own (one
    # such segment here fitted b_ss 163 by itself; the array's are 86-114)
    assert np.all((static.b_ss_c_per_v > 80.0) & (static.b_ss_c_per_v < 120.0))


def test_a_segment_left_with_one_steady_state_is_fitted_toward_the_array(weak) -> None:
    # Of the same recording, a segment with several steady windows keeps one heating
    # window only: fitted toward the array's segments, and refused as before without
    # enough of them to lean on.
    segment = int(np.argmax(detect_steady_state(weak).windows[0]))
    thin = one_window_only(weak, (0, segment))
    assert detect_steady_state(thin).windows[0, segment] == 1
    degraded = fit_static(thin)
    assert degraded.ok.all()
    assert degraded.peltier_term[0, segment] == PeltierTerm.PRIOR
    # and says so for that segment alone
    notes = degraded.peltier_notes()
    assert len(notes) == 1
    assert notes[0].startswith(f'axis 0 segment {segment}: {PeltierTerm.PRIOR.description}')
    strict = fit_static(thin, IdentificationOptions(min_prior_segments=8))
    assert not strict.ok[0, segment] and strict.ok.sum() == 7
