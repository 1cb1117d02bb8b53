"""Calibration files: the estimator parameters the driver loads and the calibrate tool writes.

Pure (numpy, PyYAML); no ROS, no logging. Schema ``ted_array_calibration/1``::

    # comments are allowed; keys are exactly these
    format: ted_array_calibration/1
    axes: 12
    segments_per_axis: 8
    rate_hz: 50.0              # the estimation rate b0, b1 belong to (the rate fitted at)
    provenance:
      source: <bag path, or 'seed defaults'>
      created: <ISO 8601 time with UTC offset, e.g. 2026-12-14T10:00:00+00:00>
      software_version: <ted_array_driver.__version__ that wrote the file>
    parameters:                # nested lists: one row per axis, one column per segment
      b_ss_c_per_v:  [[...], ...]   # eq. 5 Seebeck gain, degC/V, finite, > 0
      d_ss_c_per_a2: [[...], ...]   # eq. 5 Joule gain, degC/A^2, finite, >= 0
      e_ss_c_per_w:  [[...], ...]   # eq. 5 Peltier-work gain (R_HE), degC/W, finite, >= 0;
                                    # optional: absent means 0 (the seed's eq. 5)
      b0_c_per_v:    [[...], ...]   # eq. 23, degC/V, finite
      b1_c_per_v:    [[...], ...]   # eq. 23, degC/V, finite; 0 < (b0 + b1) / b_ss < 1
    quality:                   # optional; the seven keys, plus one optional, same lists
      static_r2:       [[...]]  # eq. 5 fit on the steady samples (.nan: not fitted)
      static_rms_c:    [[...]]  # degC
      static_samples:  [[...]]  # steady samples used (integers)
      peltier_term:    [[...]]  # fitted | off | not_separable | constrained | dropped |
                                # negative | prior (how e_ss was obtained and why the fit
                                # simplified, identification.PeltierTerm); optional: absent
                                # means off where e_ss is 0, fitted elsewhere
      dynamic_r2:      [[...]]  # R^2 of the one-step increments of eq. 23
      dynamic_rms_c:   [[...]]  # degC, eq. 23 run open-loop on V_S against the reference
      dynamic_samples: [[...]]  # consecutive sample pairs used (integers)
      method:          [[...]]  # equation_error | output_error | fallback

The ``thermal`` estimator's wire stage adds a section, and with it the format becomes
``ted_array_calibration/2`` (a file without it stays ``/1``, and both load)::

    wire:                      # optional; each segment's wire
      contact_time_s:  [[...]] # C_wire / G, s, in (0, 1]
      heating_shift_c: [[...]] # As, Af from the driver's as_c, af_c, degC, within +-10
      cooling_shift_c: [[...]] # Mf, Ms from the driver's mf_c, ms_c, degC, within +-10
      method:          [[...]] # fitted | bounded | prior (identification.wire_fit)
      rms_c:           [[...]] # wire stage against the reference, degC (.nan: no data)
      prior_rms_c:     [[...]] # the same with the data-sheet prior, degC

Files without it give ``thermal`` the prior (core/estimation/wire.py) and the fast shares
a new calibration is fitted with.
Format ``ted_array_calibration/3`` is ``/2`` whose wire section also holds the estimate's
uncertainty (core/estimation/uncertainty.py; a ``/2`` file gives its prior) and the share
of the Peltier work that the wire was fitted with (core/estimation/thermal.py; a ``/2``
file was fitted without, and runs with 0)::

      sigma_floor_c:     [[...]] # 1 sigma at rest, degC, in [0.01, 2]
      sigma_rate_gain_s: [[...]] # its growth per K/s of the face's recent motion, s, [0, 1]
      fast_peltier_share: 0.15   # the share of e_ss Q that reaches the face at once, [0, 1]
                                 # (calibrate fits it in [0, 0.15], the wire with it)
      fast_gradient_share: 0.02  # b_ss V_S's, [-1, 1] (optional: without it, fitted with 0)

Q = i * duty * V_S (:mod:`ted_array_driver.core.estimation`) came after the first files:
files without ``e_ss_c_per_w`` (and ``peltier_term``) load as the seed's model; ``save``
writes both, under ``ted_array_calibration/1`` (older software refuses the unknown key).

:meth:`Calibration.load` raises :class:`CalibrationError` for a missing, unreadable or
corrupt file, a wrong format or shape, NaN or infinite parameters and unstable dynamics;
:meth:`Calibration.save` writes atomically (:mod:`ted_array_driver.core.atomic_write`).
"""

from __future__ import annotations

import datetime
import math
import numbers
import os
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from ted_array_driver import __version__
from ted_array_driver.core.atomic_write import atomic_write_text
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import SEED_ESTIMATION_RATE_HZ, EstimatorParams, seed_params
from ted_array_driver.core.estimation.thermal import FAST_GRADIENT_SHARE, FAST_PELTIER_SHARE
from ted_array_driver.core.estimation.uncertainty import UncertaintyParams
from ted_array_driver.core.estimation.wire import WireParams
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.identification import FitMethod, Identification, PeltierTerm
from ted_array_driver.core.identification.wire_fit import WireFit, WireFitMethod

FORMAT = 'ted_array_calibration/1'
#: The format of a file with a ``wire`` section.
FORMAT_WIRE = 'ted_array_calibration/2'
#: ... whose wire section has the uncertainty's keys.
FORMAT_UNCERTAINTY = 'ted_array_calibration/3'
SEED_SOURCE = 'seed defaults'

FloatArray = npt.NDArray[np.float64]
CountArray = npt.NDArray[np.int64]
CodeArray = npt.NDArray[np.uint8]

_PARAMETER_KEYS = ('b_ss_c_per_v', 'd_ss_c_per_a2', 'e_ss_c_per_w', 'b0_c_per_v', 'b1_c_per_v')
_OPTIONAL_PARAMETERS = ('e_ss_c_per_w',)
_FLOAT_QUALITY = ('static_r2', 'static_rms_c', 'dynamic_r2', 'dynamic_rms_c')
_COUNT_QUALITY = ('static_samples', 'dynamic_samples')
_QUALITY_KEYS = ('static_r2', 'static_rms_c', 'static_samples', 'peltier_term', 'dynamic_r2',
                 'dynamic_rms_c', 'dynamic_samples', 'method')
_OPTIONAL_QUALITY = ('peltier_term',)
_TOP_KEYS = ('format', 'axes', 'segments_per_axis', 'rate_hz', 'provenance', 'parameters',
             'quality', 'wire')
_OPTIONAL_TOP = ('quality', 'wire')
_WIRE_FLOATS = ('contact_time_s', 'heating_shift_c', 'cooling_shift_c', 'rms_c', 'prior_rms_c')
_WIRE_KEYS = ('contact_time_s', 'heating_shift_c', 'cooling_shift_c', 'method', 'rms_c',
              'prior_rms_c')
_SIGMA_KEYS = ('sigma_floor_c', 'sigma_rate_gain_s')
_FORMAT_3_KEYS = (*_SIGMA_KEYS, 'fast_peltier_share', 'fast_gradient_share')
_WIRE_METHOD_NAMES = {method: method.name.lower() for method in WireFitMethod}
_METHOD_NAMES = {method: method.name.lower() for method in FitMethod}
_PELTIER_NAMES = {term: term.name.lower() for term in PeltierTerm}


def _peltier_from_params(e_ss_c_per_w: FloatArray) -> CodeArray:
    """Return the PeltierTerm codes a file without them implies: off at 0, fitted elsewhere."""
    return np.where(e_ss_c_per_w == 0.0, PeltierTerm.OFF, PeltierTerm.FITTED).astype(np.uint8)


def now_iso() -> str:
    """Return the current UTC time as ISO 8601 with offset, to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


def _parse_time(text: str) -> datetime.datetime:
    # Python 3.10's fromisoformat does not take a 'Z' suffix.
    return datetime.datetime.fromisoformat(text[:-1] + '+00:00' if text.endswith('Z') else text)


@dataclass(frozen=True)
class Provenance:
    """Where a calibration came from.

    Attributes:
        source: the recording (bag path) it was fitted on, or 'seed defaults'.
        created: creation time, ISO 8601.
        software_version: version of ted_array_driver that made it.

    """

    source: str
    created: str
    software_version: str = __version__

    def __post_init__(self) -> None:
        for name in ('source', 'created', 'software_version'):
            if not isinstance(getattr(self, name), str):
                raise CalibrationError(f'provenance {name} must be a string')
        try:
            _parse_time(self.created)
        except ValueError as exc:
            raise CalibrationError(
                f'provenance created {self.created!r} is not an ISO 8601 time') from exc


@dataclass(frozen=True, eq=False)
class CalibrationQuality:
    """Per-segment fit quality; arrays shape (axes, segments), NaN / 0 where not fitted.

    Attributes:
        static_r2: R^2 of the eq. 5 fit on the steady samples.
        static_rms_c: RMS residual of the eq. 5 fit, degC.
        static_samples: steady samples used, int64.
        dynamic_r2: R^2 of the one-step increments of eq. 23.
        dynamic_rms_c: RMS error of eq. 23 run open-loop on V_S, degC.
        dynamic_samples: consecutive sample pairs used, int64.
        method: :class:`~ted_array_driver.core.identification.FitMethod` codes, uint8.
        peltier_term: :class:`~ted_array_driver.core.identification.PeltierTerm` codes, uint8:
            how e_ss was obtained (OFF for fallback segments whose e_ss is 0).

    """

    static_r2: FloatArray
    static_rms_c: FloatArray
    static_samples: CountArray
    dynamic_r2: FloatArray
    dynamic_rms_c: FloatArray
    dynamic_samples: CountArray
    method: CodeArray
    peltier_term: CodeArray

    def __post_init__(self) -> None:
        shapes = {np.shape(getattr(self, name)) for name in _QUALITY_KEYS}
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise CalibrationError(f'quality arrays must share one 2-D shape, got {shapes}')
        for name in _FLOAT_QUALITY:
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=np.float64))
        for name in _COUNT_QUALITY:
            counts = np.array(getattr(self, name), dtype=np.int64)
            if np.any(counts < 0):
                raise CalibrationError(f'quality {name} must be >= 0')
            object.__setattr__(self, name, counts)
        method = np.array(self.method, dtype=np.uint8)
        if not np.all(np.isin(method, [int(m) for m in FitMethod])):
            raise CalibrationError('quality method holds an unknown code')
        object.__setattr__(self, 'method', method)
        term = np.array(self.peltier_term, dtype=np.uint8)
        if not np.all(np.isin(term, [int(t) for t in PeltierTerm])):
            raise CalibrationError('quality peltier_term holds an unknown code')
        object.__setattr__(self, 'peltier_term', term)

    @property
    def shape(self) -> tuple[int, int]:
        """Per-segment shape (axes, segments)."""
        return (int(self.method.shape[0]), int(self.method.shape[1]))


@dataclass(frozen=True, eq=False)
class WireCalibration:
    """The wire stage's fitted contact times and how each was got (arrays (axes, segments)).

    Attributes:
        contact_time_s: C_wire / G, s, > 0.
        heating_shift_c, cooling_shift_c: the fitted As, Af and Mf, Ms from the data sheet's
            (the fit's prior), degC; the driver adds them to its own ``as_c`` .. ``ms_c``.
        method: :class:`~ted_array_driver.core.identification.wire_fit.WireFitMethod` codes.
        rms_c, prior_rms_c: the wire stage against the reference with the result and with
            the prior, degC (NaN: no data).
        sigma: the estimate's uncertainty, or None (format /2: the prior's).
        fast_peltier_share: the share of e_ss Q passed to the wire's face at once, that the
            wire was fitted with (0: format /2, fitted without), in [0, 1].
        fast_gradient_share: the same for b_ss V_S, on top of eq. 23's own (0: fitted
            without, files before it), in [-1, 1].
    """

    contact_time_s: FloatArray
    heating_shift_c: FloatArray
    cooling_shift_c: FloatArray
    method: CodeArray
    rms_c: FloatArray
    prior_rms_c: FloatArray
    sigma: UncertaintyParams | None = None
    fast_peltier_share: float = 0.0
    fast_gradient_share: float = 0.0

    def __post_init__(self) -> None:
        tau = np.array(self.contact_time_s, dtype=np.float64)
        if tau.ndim != 2 or not np.all(np.isfinite(tau) & (tau > 0.0) & (tau <= 1.0)):
            raise CalibrationError('wire.contact_time_s must be a grid of values in (0, 1] s')
        object.__setattr__(self, 'contact_time_s', tau)
        for name in ('heating_shift_c', 'cooling_shift_c', 'rms_c', 'prior_rms_c'):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=np.float64))
        if not np.all((np.abs(self.heating_shift_c) <= 10.0)
                      & (np.abs(self.cooling_shift_c) <= 10.0)):
            raise CalibrationError('wire shifts must be finite and within +-10 degC')
        method = np.array(self.method, dtype=np.uint8)
        if not np.all(np.isin(method, [int(m) for m in WireFitMethod])):
            raise CalibrationError('wire.method holds an unknown code')
        object.__setattr__(self, 'method', method)
        if any(np.shape(getattr(self, n)) != tau.shape for n in _WIRE_KEYS) or (
                self.sigma is not None and self.sigma.shape != tau.shape):
            raise CalibrationError('wire arrays must share one shape')
        for name, low in (('fast_peltier_share', 0.0), ('fast_gradient_share', -1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
                    low <= float(value) <= 1.0):
                raise CalibrationError(f'wire.{name} must lie in [{low:g}, 1], got {value!r}')
            object.__setattr__(self, name, float(value))
        if (self.fast_peltier_share or self.fast_gradient_share) and self.sigma is None:
            raise CalibrationError('a wire fitted with a fast Peltier or gradient share needs '
                                   f'its uncertainty too (format {FORMAT_UNCERTAINTY!r})')

    @classmethod
    def from_fit(cls, fit: WireFit, sigma: UncertaintyParams | None = None,
                 fast_peltier_share: float = 0.0,
                 fast_gradient_share: float = 0.0) -> WireCalibration:
        """Keep what a :func:`~ted_array_driver.core.identification.wire_fit.fit_wire` found."""
        return cls(fit.params.contact_time_s, fit.heating_shift_c, fit.cooling_shift_c,
                   fit.method, fit.rms_c, fit.prior_rms_c, sigma, fast_peltier_share,
                   fast_gradient_share)

    def apply(self, alloy: WireParams) -> WireParams:
        """Return ``alloy`` (the driver's prior) with these contact times and shifts."""
        heat, cool = self.heating_shift_c, self.cooling_shift_c
        return WireParams(self.contact_time_s, alloy.latent_temp_k, alloy.mf_c + cool,
                          alloy.ms_c + cool, alloy.as_c + heat, alloy.af_c + heat)


@dataclass(frozen=True, eq=False)
class Calibration:
    """Estimator parameters with their quality and provenance: the file the driver loads.

    Attributes:
        params: eq. 5 / eq. 23 parameters at ``params.rate_hz``.
        provenance: where they came from.
        quality: per-segment fit quality, or None (seed defaults).
        wire: the wire stage's contact times, or None (the thermal estimator's prior).

    """

    params: EstimatorParams
    provenance: Provenance
    quality: CalibrationQuality | None = None
    wire: WireCalibration | None = None

    def __post_init__(self) -> None:
        if self.quality is not None and self.quality.shape != self.params.shape:
            raise CalibrationError(f'quality shape {self.quality.shape} does not match the '
                                   f'parameters {self.params.shape}')
        if self.wire is not None and self.wire.contact_time_s.shape != self.params.shape:
            raise CalibrationError(f'wire shape {self.wire.contact_time_s.shape} does not '
                                   f'match the parameters {self.params.shape}')

    @property
    def format(self) -> str:
        """The file format this calibration is written in (module docstring)."""
        if self.wire is None:
            return FORMAT
        return FORMAT_WIRE if self.wire.sigma is None else FORMAT_UNCERTAINTY

    def with_wire(self, wire: WireCalibration | None) -> Calibration:
        """Return this calibration with the wire section replaced."""
        return Calibration(self.params, self.provenance, self.quality, wire)

    @property
    def rate_hz(self) -> float:
        """Estimation rate the dynamic coefficients belong to, Hz."""
        return self.params.rate_hz

    @property
    def shape(self) -> tuple[int, int]:
        """Per-segment shape (axes, segments)."""
        return self.params.shape

    @classmethod
    def seed_default(cls, shape: ArrayShape = DEFAULT_SHAPE,
                     rate_hz: float = SEED_ESTIMATION_RATE_HZ,
                     created: str | None = None) -> Calibration:
        """Return the seed's parameters for every segment (see estimation.seed_params)."""
        return cls(seed_params(shape, rate_hz),
                   Provenance(SEED_SOURCE, created or now_iso(), __version__))

    @classmethod
    def from_identification(cls, identification: Identification, source: str,
                            fallback: EstimatorParams | None = None,
                            created: str | None = None) -> Calibration:
        """Build a calibration from :func:`~ted_array_driver.core.identification.identify`.

        A segment that either fit failed for takes all five parameters from ``fallback``
        (converted to the identification's rate; method FALLBACK, quality NaN, peltier_term
        OFF where the fallback's e_ss is 0, else FITTED). Without a fallback any failure
        raises CalibrationError naming the segments.
        """
        static, dynamic = identification.static, identification.dynamic
        failed = ~(static.ok & dynamic.ok)
        if np.any(failed) and fallback is None:
            lines = static.failures() + [f'{line} (dynamic)' for line in dynamic.failures()]
            raise CalibrationError(
                f'{int(failed.sum())} of {failed.size} segments could not be fitted:\n  '
                + '\n  '.join(lines))
        rate_hz = identification.rate_hz
        fitted = [static.b_ss_c_per_v, static.d_ss_c_per_a2, dynamic.b0_c_per_v,
                  dynamic.b1_c_per_v, static.e_ss_c_per_w]
        if fallback is not None:
            if fallback.shape != failed.shape:
                raise CalibrationError(
                    f'fallback shape {fallback.shape} does not match {failed.shape}')
            other = fallback.at_rate(rate_hz)
            backup = (other.b_ss_c_per_v, other.d_ss_c_per_a2, other.b0_c_per_v,
                      other.b1_c_per_v, other.e_ss_c_per_w)
            fitted = [np.where(failed, b, f) for f, b in zip(fitted, backup, strict=True)]
        params = EstimatorParams(b_ss_c_per_v=fitted[0], d_ss_c_per_a2=fitted[1],
                                 b0_c_per_v=fitted[2], b1_c_per_v=fitted[3], rate_hz=rate_hz,
                                 e_ss_c_per_w=fitted[4])
        nan = np.where(failed, np.nan, 1.0)
        zero = np.where(failed, 0, 1)
        quality = CalibrationQuality(
            static_r2=static.r2 * nan, static_rms_c=static.rms_c * nan,
            static_samples=static.samples * zero, dynamic_r2=dynamic.increment_r2 * nan,
            dynamic_rms_c=dynamic.simulation_rms_c * nan,
            dynamic_samples=dynamic.samples * zero,
            method=np.where(failed, FitMethod.FALLBACK, dynamic.method).astype(np.uint8),
            peltier_term=np.where(failed, _peltier_from_params(params.e_ss_c_per_w),
                                  static.peltier_term).astype(np.uint8))
        return cls(params, Provenance(source, created or now_iso(), __version__), quality)

    def at_rate(self, rate_hz: float) -> Calibration:
        """Return this calibration with b0, b1 re-expressed at ``rate_hz`` (eq. 20).

        Provenance and quality are kept: they describe the fit, made at the original rate.
        """
        params = self.params.at_rate(rate_hz)
        if params is self.params:
            return self
        return Calibration(params, self.provenance, self.quality, self.wire)

    def to_document(self) -> dict[str, Any]:
        """Return the YAML document (plain Python types) of this calibration."""
        p = self.params
        document: dict[str, Any] = {
            'format': self.format,
            'axes': self.shape[0],
            'segments_per_axis': self.shape[1],
            'rate_hz': float(p.rate_hz),
            'provenance': {'source': self.provenance.source,
                           'created': self.provenance.created,
                           'software_version': self.provenance.software_version},
            'parameters': {key: getattr(p, key).tolist() for key in _PARAMETER_KEYS},
        }
        q = self.quality
        if q is not None:
            quality: dict[str, Any] = {key: getattr(q, key).tolist()
                                       for key in _FLOAT_QUALITY + _COUNT_QUALITY}
            quality['method'] = [[_METHOD_NAMES[FitMethod(int(c))] for c in row]
                                 for row in q.method]
            quality['peltier_term'] = [[_PELTIER_NAMES[PeltierTerm(int(c))] for c in row]
                                       for row in q.peltier_term]
            document['quality'] = {key: quality[key] for key in _QUALITY_KEYS}
        w = self.wire
        if w is not None:
            wire: dict[str, Any] = {key: getattr(w, key).tolist() for key in _WIRE_FLOATS}
            wire['method'] = [[_WIRE_METHOD_NAMES[WireFitMethod(int(c))] for c in row]
                              for row in w.method]
            document['wire'] = {key: wire[key] for key in _WIRE_KEYS}
            if w.sigma is not None:
                document['wire'].update(sigma_floor_c=w.sigma.floor_c.tolist(),
                                        sigma_rate_gain_s=w.sigma.rate_gain_s.tolist(),
                                        fast_peltier_share=float(w.fast_peltier_share),
                                        fast_gradient_share=float(w.fast_gradient_share))
        return document

    def to_yaml(self) -> str:
        """Return the file text: a header comment and the document, one array row a line."""
        header = ('# TED array calibration: estimator parameters per segment, rows = axes, '
                  'columns = segments.\n# Schema: ted_array_driver/core/calibration_file.py.\n')
        return header + yaml.safe_dump(self.to_document(), sort_keys=False,
                                       default_flow_style=None, width=4096)

    @classmethod
    def from_document(cls, document: Any, shape: ArrayShape = DEFAULT_SHAPE) -> Calibration:
        """Validate a parsed YAML document; raise CalibrationError saying what is wrong."""
        if not isinstance(document, Mapping):
            raise CalibrationError('the document is not a mapping')
        unknown = sorted(str(k) for k in set(document) - set(_TOP_KEYS))
        if unknown:
            raise CalibrationError(f'unknown key(s): {", ".join(unknown)}')
        missing = [k for k in _TOP_KEYS if k not in _OPTIONAL_TOP and k not in document]
        if missing:
            raise CalibrationError(f'missing key(s): {", ".join(missing)}')
        formats = (FORMAT, FORMAT_WIRE, FORMAT_UNCERTAINTY)
        if document['format'] not in formats:
            raise CalibrationError(f'format is {document["format"]!r}, this software reads '
                                   f'{", ".join(map(repr, formats))}')
        if ('wire' in document) != (document['format'] != FORMAT):
            raise CalibrationError(f'a wire section needs format {FORMAT_WIRE!r} or '
                                   f'{FORMAT_UNCERTAINTY!r}, and those formats need one')
        found = (document['axes'], document['segments_per_axis'])
        if found != shape.shape:
            raise CalibrationError(f'shape {found[0]} x {found[1]} does not match the array '
                                   f'{shape.axes} x {shape.segments_per_axis}')
        rate_hz = _number('rate_hz', document['rate_hz'])
        provenance_doc = _mapping('provenance', document['provenance'],
                                  ('source', 'created', 'software_version'))
        created = provenance_doc['created']
        if isinstance(created, datetime.date):   # an unquoted time is a YAML timestamp
            created = created.isoformat()
        provenance = Provenance(provenance_doc['source'], created,
                                provenance_doc['software_version'])
        parameters = _mapping('parameters', document['parameters'], _PARAMETER_KEYS,
                              _OPTIONAL_PARAMETERS)
        arrays = {key: _grid(f'parameters.{key}', parameters[key], shape) for key in
                  _PARAMETER_KEYS if key in parameters}
        params = EstimatorParams(**arrays, rate_hz=rate_hz)   # no e_ss: 0, the seed's eq. 5
        quality = None
        if document.get('quality') is not None:
            q = _mapping('quality', document['quality'], _QUALITY_KEYS, _OPTIONAL_QUALITY)
            values: dict[str, Any] = {
                key: _grid(f'quality.{key}', q[key], shape) for key in _FLOAT_QUALITY}
            for key in _COUNT_QUALITY:
                counts = _grid(f'quality.{key}', q[key], shape)
                if not np.all(np.isfinite(counts) & (counts == np.round(counts))):
                    raise CalibrationError(f'quality.{key} must hold integers')
                values[key] = counts.astype(np.int64)
            values['method'] = _code_grid('quality.method', q['method'], _METHOD_NAMES, shape)
            values['peltier_term'] = (
                _code_grid('quality.peltier_term', q['peltier_term'], _PELTIER_NAMES, shape)
                if 'peltier_term' in q else _peltier_from_params(params.e_ss_c_per_w))
            quality = CalibrationQuality(**values)
        wire = None
        if 'wire' in document:
            with_sigma = document['format'] == FORMAT_UNCERTAINTY
            w = _mapping('wire', document['wire'], _WIRE_KEYS + (_FORMAT_3_KEYS if with_sigma
                                                                 else ()),
                         ('fast_gradient_share',))
            arrays = {key: _grid(f'wire.{key}', w[key], shape) for key in _WIRE_FLOATS}
            sigma, share, gradient = None, 0.0, 0.0
            if with_sigma:
                share = _number('wire.fast_peltier_share', w['fast_peltier_share'])
                gradient = _number('wire.fast_gradient_share', w.get('fast_gradient_share', 0))
                grids = [_grid(f'wire.{key}', w[key], shape) for key in _SIGMA_KEYS]
                try:
                    sigma = UncertaintyParams(*grids)
                except CalibrationError as exc:
                    raise CalibrationError(f'wire.sigma_{exc}') from exc
            wire = WireCalibration(
                method=_code_grid('wire.method', w['method'], _WIRE_METHOD_NAMES, shape),
                sigma=sigma, fast_peltier_share=share, fast_gradient_share=gradient, **arrays)
        return cls(params, provenance, quality, wire)

    @classmethod
    def load(cls, path: str | os.PathLike[str],
             shape: ArrayShape = DEFAULT_SHAPE) -> Calibration:
        """Read and validate a calibration file for an array of ``shape``."""
        path = pathlib.Path(path)
        try:
            text = path.read_text(encoding='utf-8')
        except FileNotFoundError as exc:
            raise CalibrationError(f'calibration file {path} does not exist') from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise CalibrationError(f'cannot read calibration file {path}: {exc}') from exc
        try:
            document = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise CalibrationError(f'calibration file {path} is not valid YAML: {exc}') from exc
        try:
            return cls.from_document(document, shape)
        except CalibrationError as exc:
            raise CalibrationError(f'calibration file {path}: {exc}') from exc

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write this calibration to ``path`` atomically (never a half-written file)."""
        text = self.to_yaml()   # serialise first: a failure here touches no file
        try:
            atomic_write_text(path, text)
        except OSError as exc:
            raise CalibrationError(f'cannot write calibration file {path}: {exc}') from exc


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CalibrationError(f'{name} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise CalibrationError(f'{name} must be finite, got {value!r}')
    return float(value)


def _mapping(name: str, value: Any, keys: tuple[str, ...],
             optional: tuple[str, ...] = ()) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise CalibrationError(f'{name} must be a mapping')
    unknown = sorted(str(k) for k in set(value) - set(keys))
    missing = [k for k in keys if k not in value and k not in optional]
    if unknown or missing:
        described = ', '.join(f'{k} (optional)' if k in optional else k for k in keys)
        raise CalibrationError(
            f'{name} must have exactly the keys {described}'
            + (f'; unknown: {", ".join(unknown)}' if unknown else '')
            + (f'; missing: {", ".join(missing)}' if missing else ''))
    return value


def _rows(name: str, value: Any, shape: ArrayShape) -> list[list[Any]]:
    if not (isinstance(value, list) and len(value) == shape.axes
            and all(isinstance(row, list) and len(row) == shape.segments_per_axis
                    for row in value)):
        raise CalibrationError(f'{name} must be {shape.axes} rows (axes) of '
                               f'{shape.segments_per_axis} values (segments)')
    return value


def _grid(name: str, value: Any, shape: ArrayShape) -> FloatArray:
    rows = _rows(name, value, shape)
    for axis, row in enumerate(rows):
        for segment, item in enumerate(row):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise CalibrationError(
                    f'{name} at axis {axis} segment {segment} is not a number: {item!r}')
    return np.array(rows, dtype=np.float64)


def _code_grid(name: str, value: Any,
               names: Mapping[FitMethod, str] | Mapping[PeltierTerm, str]
               | Mapping[WireFitMethod, str], shape: ArrayShape) -> CodeArray:
    codes = {text: int(code) for code, text in names.items()}
    rows = _rows(name, value, shape)
    try:
        return np.array([[codes[item] for item in row] for row in rows], dtype=np.uint8)
    except (KeyError, TypeError) as exc:
        raise CalibrationError(f'{name} must hold {", ".join(codes)}; found {exc}') from exc


def thermal_calibration(wire: WireCalibration | None, alloy: WireParams,
                        ) -> tuple[WireParams, UncertaintyParams | None, float, float]:
    """Return the thermal estimator's wire, uncertainty and fast Peltier and gradient shares.

    ``alloy``: the driver's prior (its ``mf_c`` .. ``af_c``); without a wire section, the
    priors (the uncertainty's, and the shares a new calibration is fitted with).
    """
    if wire is None:
        return alloy, None, FAST_PELTIER_SHARE, FAST_GRADIENT_SHARE
    return wire.apply(alloy), wire.sigma, wire.fast_peltier_share, wire.fast_gradient_share
