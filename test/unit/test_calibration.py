"""Calibration files: seed defaults, round trips, corruption, atomic saves, rate conversion."""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib

import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose, assert_array_equal

import ted_array_driver
from ted_array_driver.core.calibration_file import (
    FORMAT,
    FORMAT_UNCERTAINTY,
    FORMAT_WIRE,
    Calibration,
    CalibrationQuality,
    Provenance,
    WireCalibration,
)
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import discretise, seed_params
from ted_array_driver.core.estimation.uncertainty import UncertaintyParams
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.identification import (
    DynamicFit,
    FitFailure,
    FitMethod,
    Identification,
    PeltierTerm,
    StaticFit,
)
from ted_array_driver.core.identification.wire_fit import WireFitMethod

REPO = pathlib.Path(__file__).resolve().parents[2]
SHAPE = DEFAULT_SHAPE.shape
PARAMETERS = ('b_ss_c_per_v', 'd_ss_c_per_a2', 'e_ss_c_per_w', 'b0_c_per_v', 'b1_c_per_v')
QUALITY = ('static_r2', 'static_rms_c', 'static_samples', 'peltier_term', 'dynamic_r2',
           'dynamic_rms_c', 'dynamic_samples', 'method')


def fitted_calibration(peltier: bool = True) -> Calibration:
    rng = np.random.default_rng(0)
    e_ss = rng.uniform(6, 9, SHAPE) if peltier else 0.0
    params = discretise(rng.uniform(90, 106, SHAPE), rng.uniform(6, 9, SHAPE),
                        rng.uniform(2, 4, SHAPE), rng.uniform(0.3, 0.7, SHAPE), 50.0,
                        e_ss_c_per_w=e_ss)
    method = np.full(SHAPE, FitMethod.OUTPUT_ERROR, dtype=np.uint8)
    method[0, :3] = FitMethod.EQUATION_ERROR
    method[11, 7] = FitMethod.FALLBACK
    r2 = rng.uniform(0.99, 1.0, SHAPE)
    r2[11, 7] = math.nan
    term = np.full(SHAPE, PeltierTerm.FITTED if peltier else PeltierTerm.OFF, dtype=np.uint8)
    if peltier:
        term[2, 2] = PeltierTerm.NOT_SEPARABLE
        term[2, 3] = PeltierTerm.CONSTRAINED
    quality = CalibrationQuality(
        static_r2=r2, static_rms_c=rng.uniform(0.05, 0.2, SHAPE),
        static_samples=rng.integers(100, 10000, SHAPE), dynamic_r2=rng.uniform(0.5, 0.9, SHAPE),
        dynamic_rms_c=rng.uniform(0.05, 0.2, SHAPE), dynamic_samples=rng.integers(1, 9, SHAPE),
        method=method, peltier_term=term)
    provenance = Provenance('bags/calibration_2026-12-14', '2026-12-14T10:00:00+00:00', '0.1.0')
    return Calibration(params, provenance, quality)


def assert_same(a: Calibration, b: Calibration) -> None:
    assert a.rate_hz == b.rate_hz and a.provenance == b.provenance
    for name in PARAMETERS:
        assert_array_equal(getattr(a.params, name), getattr(b.params, name))
    assert (a.quality is None) == (b.quality is None)
    if a.quality is not None and b.quality is not None:
        for name in QUALITY:
            assert_array_equal(getattr(a.quality, name), getattr(b.quality, name))


def test_the_seed_default_has_the_seed_values_for_every_segment() -> None:
    calibration = Calibration.seed_default(rate_hz=50.0)
    assert_allclose(calibration.params.b_ss_c_per_v, 98.4)
    assert_allclose(calibration.params.d_ss_c_per_a2, 7.37)
    assert_array_equal(calibration.params.e_ss_c_per_w, 0.0)   # the seed's eq. 5: no term
    assert_allclose(calibration.params.time_constant_s, 3.0, rtol=1e-12)
    assert calibration.provenance.source == 'seed defaults'
    assert calibration.provenance.software_version == ted_array_driver.__version__
    assert calibration.quality is None and calibration.shape == SHAPE


@pytest.mark.parametrize('peltier', [True, False], ids=['with e_ss', 'e_ss zero'])
def test_save_then_load_round_trips_parameters_quality_and_provenance(tmp_path,
                                                                       peltier) -> None:
    calibration = fitted_calibration(peltier)
    path = tmp_path / 'calibration.yaml'
    calibration.save(path)
    loaded = Calibration.load(path)
    assert_same(loaded, calibration)
    assert (loaded.params.e_ss_c_per_w > 0).all() == peltier
    assert oct(path.stat().st_mode & 0o777) == oct(0o644)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['calibration.yaml']
    # e_ss is always written, zeros included
    document = yaml.safe_load(path.read_text())
    assert len(document['parameters']['e_ss_c_per_w']) == 12


def test_a_file_written_before_the_peltier_term_loads_as_the_seeds_model(tmp_path) -> None:
    document = fitted_calibration(peltier=False).to_document()
    del document['parameters']['e_ss_c_per_w']
    del document['quality']['peltier_term']
    path = tmp_path / 'old.yaml'
    path.write_text(yaml.safe_dump(document))
    old = Calibration.load(path)
    assert_array_equal(old.params.e_ss_c_per_w, np.zeros(SHAPE))
    assert old.quality is not None
    assert np.all(old.quality.peltier_term == PeltierTerm.OFF)
    assert_same(old, fitted_calibration(peltier=False))
    # a hand-edited file with e_ss but no peltier_term: fitted where e_ss > 0
    document = fitted_calibration().to_document()
    del document['quality']['peltier_term']
    document['parameters']['e_ss_c_per_w'][0][0] = 0.0
    path.write_text(yaml.safe_dump(document))
    edited = Calibration.load(path)
    assert edited.quality is not None
    assert edited.quality.peltier_term[0, 0] == PeltierTerm.OFF
    assert edited.quality.peltier_term[0, 1] == PeltierTerm.FITTED


def test_the_shipped_seed_default_file_loads_and_matches_the_code() -> None:
    shipped = Calibration.load(REPO / 'config' / 'calibration' / 'seed_default.yaml')
    expected = seed_params(DEFAULT_SHAPE, 50.0)
    assert shipped.rate_hz == 50.0 and shipped.provenance.source == 'seed defaults'
    for name in PARAMETERS:
        assert_array_equal(getattr(shipped.params, name), getattr(expected, name))


def test_the_file_follows_the_documented_schema(tmp_path) -> None:
    path = tmp_path / 'c.yaml'
    fitted_calibration().save(path)
    document = yaml.safe_load(path.read_text())
    assert list(document) == ['format', 'axes', 'segments_per_axis', 'rate_hz', 'provenance',
                              'parameters', 'quality']
    assert document['format'] == FORMAT and document['axes'] == 12
    assert list(document['parameters']) == list(PARAMETERS)
    assert list(document['quality']) == list(QUALITY)
    assert len(document['parameters']['b0_c_per_v']) == 12
    assert len(document['parameters']['b0_c_per_v'][0]) == 8
    assert document['quality']['method'][0][:4] == ['equation_error'] * 3 + ['output_error']
    assert document['quality']['method'][11][7] == 'fallback'
    assert document['quality']['peltier_term'][2][1:4] == ['fitted', 'not_separable',
                                                           'constrained']


def edited(tmp_path, edit) -> pathlib.Path:
    """Save a valid calibration, apply ``edit`` to its document, write it back."""
    document = fitted_calibration().to_document()
    edit(document)
    path = tmp_path / 'edited.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def set_at(document, section, key, axis, segment, value) -> None:
    document[section][key][axis][segment] = value


CORRUPTIONS = {
    'wrong format': (lambda d: d.update(format='ted_array_calibration/2'), 'format'),
    'wrong axes': (lambda d: d.update(axes=11), 'shape 11 x 8'),
    'missing parameters': (lambda d: d.pop('parameters'), 'missing key'),
    'unknown key': (lambda d: d.update(gain=1.0), 'unknown key'),
    'missing parameter': (lambda d: d['parameters'].pop('b1_c_per_v'), 'b1_c_per_v'),
    'nan parameter': (lambda d: set_at(d, 'parameters', 'b0_c_per_v', 2, 3, math.nan),
                      'not finite at axis 2 segment 3'),
    'infinite parameter': (lambda d: set_at(d, 'parameters', 'd_ss_c_per_a2', 0, 0, math.inf),
                           'not finite'),
    'unstable': (lambda d: set_at(d, 'parameters', 'b1_c_per_v', 4, 4,
                                  -d['parameters']['b0_c_per_v'][4][4]), 'unstable'),
    'negative b_ss': (lambda d: set_at(d, 'parameters', 'b_ss_c_per_v', 1, 1, -98.4),
                      'b_ss_c_per_v must be > 0'),
    'negative e_ss': (lambda d: set_at(d, 'parameters', 'e_ss_c_per_w', 6, 1, -0.5),
                      'e_ss_c_per_w must be >= 0 at axis 6 segment 1'),
    'nan e_ss': (lambda d: set_at(d, 'parameters', 'e_ss_c_per_w', 0, 4, math.nan),
                 'e_ss_c_per_w is not finite at axis 0 segment 4'),
    'short e_ss': (lambda d: d['parameters']['e_ss_c_per_w'].pop(), 'e_ss_c_per_w must be 12'),
    'unknown parameter': (lambda d: d['parameters'].update(f_ss=[[0.0]]), 'unknown: f_ss'),
    'bad peltier_term': (lambda d: set_at(d, 'quality', 'peltier_term', 1, 0, 'maybe'),
                         'quality.peltier_term must hold fitted, off'),
    'short row': (lambda d: d['parameters']['b_ss_c_per_v'][5].pop(), '12 rows'),
    'text value': (lambda d: set_at(d, 'parameters', 'b_ss_c_per_v', 0, 7, 'x'),
                   'axis 0 segment 7 is not a number'),
    'zero rate': (lambda d: d.update(rate_hz=0.0), 'rate_hz'),
    'text rate': (lambda d: d.update(rate_hz='fast'), 'rate_hz'),
    'bad time': (lambda d: d['provenance'].update(created='yesterday'), 'ISO 8601'),
    'bad method': (lambda d: set_at(d, 'quality', 'method', 0, 0, 'guess'), 'quality.method'),
    'fractional samples': (lambda d: set_at(d, 'quality', 'static_samples', 0, 0, 1.5),
                           'integers'),
    'quality key missing': (lambda d: d['quality'].pop('dynamic_r2'), 'dynamic_r2'),
}


@pytest.mark.parametrize('case', sorted(CORRUPTIONS))
def test_every_corruption_is_a_calibration_error_naming_the_file(tmp_path, case) -> None:
    edit, message = CORRUPTIONS[case]
    path = edited(tmp_path, edit)
    with pytest.raises(CalibrationError, match=message) as info:
        Calibration.load(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize('text', ['', 'format: [unclosed', '- 1\n- 2\n', 'just text',
                                  '\x00\x01binary'])
def test_a_corrupt_file_is_a_calibration_error(tmp_path, text) -> None:
    path = tmp_path / 'corrupt.yaml'
    path.write_text(text)
    with pytest.raises(CalibrationError, match='corrupt.yaml'):
        Calibration.load(path)


def test_a_missing_file_is_a_calibration_error(tmp_path) -> None:
    with pytest.raises(CalibrationError, match='does not exist'):
        Calibration.load(tmp_path / 'absent.yaml')


def test_a_file_for_another_array_shape_is_refused(tmp_path) -> None:
    path = tmp_path / 'small.yaml'
    Calibration.seed_default(ArrayShape(2, 4)).save(path)
    assert Calibration.load(path, ArrayShape(2, 4)).shape == (2, 4)
    with pytest.raises(CalibrationError, match='does not match'):
        Calibration.load(path)


def test_a_hand_written_unquoted_timestamp_is_accepted(tmp_path) -> None:
    path = tmp_path / 'hand.yaml'
    Calibration.seed_default(created='2026-12-14T10:00:00+00:00').save(path)
    path.write_text(path.read_text().replace("'2026-12-14T10:00:00+00:00'",
                                             '2026-12-14T10:00:00+00:00'))
    assert Calibration.load(path).provenance.created.startswith('2026-12-14T10:00:00')


def test_a_failed_save_leaves_no_file_and_no_temporary(tmp_path, monkeypatch) -> None:
    path = tmp_path / 'calibration.yaml'

    def broken_replace(src, dst):
        raise OSError('disk full')

    monkeypatch.setattr(os, 'replace', broken_replace)
    with pytest.raises(CalibrationError, match='disk full'):
        fitted_calibration().save(path)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_save_keeps_the_previous_file_intact(tmp_path, monkeypatch) -> None:
    path = tmp_path / 'calibration.yaml'
    Calibration.seed_default().save(path)
    before = path.read_text()

    def broken_fsync(descriptor):
        raise OSError('I/O error')

    monkeypatch.setattr(os, 'fsync', broken_fsync)   # fails after the data was written
    with pytest.raises(CalibrationError, match='I/O error'):
        fitted_calibration().save(path)
    monkeypatch.undo()
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ['calibration.yaml']


def test_saving_into_a_missing_directory_is_a_calibration_error(tmp_path) -> None:
    with pytest.raises(CalibrationError, match='cannot write'):
        Calibration.seed_default().save(tmp_path / 'absent' / 'c.yaml')


def test_at_rate_converts_the_dynamics_and_keeps_provenance_and_quality() -> None:
    calibration = fitted_calibration()
    fast = calibration.at_rate(200.0)
    assert fast.rate_hz == 200.0 and fast.provenance == calibration.provenance
    assert fast.quality is calibration.quality
    assert_allclose(fast.params.time_constant_s, calibration.params.time_constant_s, rtol=1e-12)
    assert_allclose(fast.params.b_ss_c_per_v, calibration.params.b_ss_c_per_v)
    assert_array_equal(fast.params.e_ss_c_per_w, calibration.params.e_ss_c_per_w)
    back = fast.at_rate(50.0)
    assert_allclose(back.params.b1_c_per_v, calibration.params.b1_c_per_v, rtol=1e-12)
    assert calibration.at_rate(50.0) is calibration


def fake_identification(failed: tuple[int, int] | None) -> Identification:
    params = seed_params(DEFAULT_SHAPE, 50.0)
    reason = np.zeros(SHAPE, dtype=np.uint8)
    if failed is not None:
        reason[failed] = FitFailure.NO_STEADY_STATE
    nan_where_failed = np.where(reason > 0, math.nan, 1.0)
    ones, counts = np.ones(SHAPE), np.full(SHAPE, 500, dtype=np.int64)
    term = np.full(SHAPE, PeltierTerm.FITTED, dtype=np.uint8)
    term[1, 1] = PeltierTerm.NOT_SEPARABLE
    e_ss = np.where(term == PeltierTerm.FITTED, 8.0, 0.0)
    static = StaticFit(params.b_ss_c_per_v * 1.01 * nan_where_failed,
                       params.d_ss_c_per_a2 * nan_where_failed, e_ss * nan_where_failed, ones,
                       ones * 0.1, counts, counts // 100, reason, term, ones * 0.05)
    dynamic = DynamicFit(params.b0_c_per_v.copy(), params.b1_c_per_v.copy(), ones, ones * 0.07,
                         ones * 0.09, ones * 0.12, counts, np.ones(SHAPE, dtype=np.uint8),
                         np.zeros(SHAPE, dtype=np.uint8))
    return Identification(static, dynamic, 50.0)


def test_a_calibration_from_identification_names_unfitted_segments(tmp_path) -> None:
    with pytest.raises(CalibrationError, match='axis 3 segment 5: no steady-state windows'):
        Calibration.from_identification(fake_identification((3, 5)), 'bags/x')
    calibration = Calibration.from_identification(
        fake_identification((3, 5)), 'bags/x', fallback=seed_params(DEFAULT_SHAPE, 200.0))
    assert calibration.quality is not None
    assert calibration.quality.method[3, 5] == FitMethod.FALLBACK
    assert math.isnan(calibration.quality.static_r2[3, 5])
    assert calibration.params.b_ss_c_per_v[3, 5] == pytest.approx(98.4)
    assert calibration.params.b_ss_c_per_v[0, 0] == pytest.approx(98.4 * 1.01)
    assert calibration.quality.method[0, 0] == FitMethod.OUTPUT_ERROR
    # e_ss comes from the fit, or with the rest from the fallback (the seed's: 0)
    assert calibration.params.e_ss_c_per_w[0, 0] == 8.0
    assert calibration.params.e_ss_c_per_w[1, 1] == 0.0
    assert calibration.params.e_ss_c_per_w[3, 5] == 0.0
    assert calibration.quality.peltier_term[0, 0] == PeltierTerm.FITTED
    assert calibration.quality.peltier_term[1, 1] == PeltierTerm.NOT_SEPARABLE
    assert calibration.quality.peltier_term[3, 5] == PeltierTerm.OFF
    # a fallback with the term: its e_ss, and FITTED (what the fallback's own fit was)
    other = discretise(98.4, 7.37, 3.0, 0.5, 50.0, e_ss_c_per_w=9.0)
    with_term = Calibration.from_identification(fake_identification((3, 5)), 'bags/x',
                                                fallback=other)
    assert with_term.params.e_ss_c_per_w[3, 5] == 9.0
    assert with_term.quality is not None
    assert with_term.quality.peltier_term[3, 5] == PeltierTerm.FITTED
    path = tmp_path / 'fitted.yaml'
    calibration.save(path)
    assert_same(Calibration.load(path), calibration)


def with_wire(calibration: Calibration, sigma: bool = False) -> Calibration:
    rng = np.random.default_rng(3)
    method = np.full(SHAPE, WireFitMethod.FITTED, dtype=np.uint8)
    method[1, 1] = WireFitMethod.PRIOR
    method[2, 2] = WireFitMethod.BOUNDED
    rms = rng.uniform(0.2, 0.4, SHAPE)
    rms[1, 1] = math.nan
    return calibration.with_wire(WireCalibration(
        rng.uniform(0.02, 0.03, SHAPE), rng.uniform(-2, 2, SHAPE), rng.uniform(-2, 2, SHAPE),
        method, rms, rms + 0.01, UncertaintyParams(rng.uniform(0.1, 0.3, SHAPE),
                                                   rng.uniform(0.0, 0.05, SHAPE))
        if sigma else None, 0.3 if sigma else 0.0, -0.04 if sigma else 0.0))


def test_a_wire_section_round_trips_as_format_2_and_format_1_stays_without(tmp_path) -> None:
    path = tmp_path / 'wire.yaml'
    calibration = with_wire(fitted_calibration())
    calibration.save(path)
    document = yaml.safe_load(path.read_text())
    assert document['format'] == FORMAT_WIRE and list(document['wire']) == [
        'contact_time_s', 'heating_shift_c', 'cooling_shift_c', 'method', 'rms_c',
        'prior_rms_c']
    loaded = Calibration.load(path)
    assert_same(loaded, calibration)
    assert loaded.wire is not None and calibration.wire is not None
    assert_array_equal(loaded.wire.contact_time_s, calibration.wire.contact_time_s)
    assert_array_equal(loaded.wire.heating_shift_c, calibration.wire.heating_shift_c)
    assert_array_equal(loaded.wire.cooling_shift_c, calibration.wire.cooling_shift_c)
    assert_array_equal(loaded.wire.method, calibration.wire.method)
    assert_allclose(loaded.wire.rms_c, calibration.wire.rms_c, equal_nan=True)
    # at_rate keeps the wire (continuous time constants); without it, format 1.
    assert loaded.at_rate(100.0).wire is loaded.wire
    fitted_calibration().save(path)
    assert yaml.safe_load(path.read_text())['format'] == FORMAT
    assert Calibration.load(path).wire is None


@pytest.mark.parametrize(('edit', 'message'), [
    (lambda d: d.update(format=FORMAT), 'wire section needs format'),
    (lambda d: d.pop('wire'), 'those formats need one'),
    (lambda d: d['wire']['contact_time_s'][0].__setitem__(0, 0.0), 'contact_time_s'),
    (lambda d: d['wire']['contact_time_s'][0].__setitem__(0, '.nan'), 'not a number'),
    (lambda d: d['wire']['method'][0].__setitem__(0, 'guessed'), 'wire.method'),
    (lambda d: d['wire'].pop('rms_c'), 'missing: rms_c'),
    (lambda d: d['wire']['cooling_shift_c'][1].__setitem__(2, float('inf')), 'finite'),
])
def test_a_corrupt_wire_section_is_refused(tmp_path, edit, message) -> None:
    path = tmp_path / 'wire.yaml'
    with_wire(fitted_calibration()).save(path)
    document = yaml.safe_load(path.read_text())
    edit(document)
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(CalibrationError, match=message):
        Calibration.load(path)


def test_the_uncertainty_round_trips_as_format_3_and_format_2_gives_the_prior(tmp_path) -> None:
    path = tmp_path / 'sigma.yaml'
    calibration = with_wire(fitted_calibration(), sigma=True)
    calibration.save(path)
    document = yaml.safe_load(path.read_text())
    assert document['format'] == FORMAT_UNCERTAINTY
    assert list(document['wire'])[-4:] == ['sigma_floor_c', 'sigma_rate_gain_s',
                                           'fast_peltier_share', 'fast_gradient_share']
    assert document['wire']['fast_peltier_share'] == 0.3
    assert document['wire']['fast_gradient_share'] == -0.04
    loaded = Calibration.load(path)
    assert loaded.wire is not None and loaded.wire.sigma is not None
    assert calibration.wire is not None and calibration.wire.sigma is not None
    assert_array_equal(loaded.wire.sigma.floor_c, calibration.wire.sigma.floor_c)
    assert_array_equal(loaded.wire.sigma.rate_gain_s, calibration.wire.sigma.rate_gain_s)
    assert loaded.wire.fast_peltier_share == 0.3
    assert loaded.wire.fast_gradient_share == -0.04
    del document['wire']['fast_gradient_share']       # a format-3 file from before it
    path.write_text(yaml.safe_dump(document))
    loaded = Calibration.load(path)
    assert loaded.wire is not None and loaded.wire.fast_gradient_share == 0.0
    assert loaded.wire.fast_peltier_share == 0.3
    with_wire(fitted_calibration()).save(path)
    wire = Calibration.load(path).wire
    assert wire is not None and wire.sigma is None     # format 2: the thermal prior's sigma
    assert wire.fast_peltier_share == 0.0              # ... and fitted without the share
    with pytest.raises(CalibrationError, match='needs its uncertainty'):
        dataclasses.replace(wire, fast_peltier_share=0.15)
    with pytest.raises(CalibrationError, match='needs its uncertainty'):
        dataclasses.replace(wire, fast_gradient_share=0.02)


@pytest.mark.parametrize(('edit', 'message'), [
    (lambda d: d.update(format=FORMAT_WIRE),
     'unknown: fast_gradient_share, fast_peltier_share, sigma_floor_c, sigma_rate_gain_s'),
    (lambda d: d['wire'].pop('fast_peltier_share'), 'missing: fast_peltier_share'),
    (lambda d: d['wire'].update(fast_peltier_share=1.5), 'fast_peltier_share must lie'),
    (lambda d: d['wire'].update(fast_peltier_share=float('nan')), 'fast_peltier_share must be'),
    (lambda d: d['wire'].update(fast_peltier_share=True), 'fast_peltier_share must be'),
    (lambda d: d['wire'].update(fast_gradient_share=-1.5), 'fast_gradient_share must lie'),
    (lambda d: d['wire'].update(fast_gradient_share='x'), 'fast_gradient_share must be'),
    (lambda d: d['wire'].pop('sigma_rate_gain_s'), 'missing: sigma_rate_gain_s'),
    (lambda d: d['wire']['sigma_floor_c'][0].__setitem__(0, 0.0), 'floor_c must lie'),
    (lambda d: d['wire']['sigma_rate_gain_s'][2].__setitem__(1, -0.1), 'rate_gain_s must lie'),
    (lambda d: d['wire']['sigma_floor_c'][0].__setitem__(0, float('nan')), 'sigma_floor_c'),
])
def test_a_corrupt_uncertainty_is_refused(tmp_path, edit, message) -> None:
    path = tmp_path / 'sigma.yaml'
    with_wire(fitted_calibration(), sigma=True).save(path)
    document = yaml.safe_load(path.read_text())
    edit(document)
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(CalibrationError, match=message):
        Calibration.load(path)
