"""Settings of the identification (:func:`~ted_array_driver.core.identification.identify`)."""

from __future__ import annotations

from dataclasses import dataclass

from ted_array_driver.core.identification.steady import SteadyStateCriteria


@dataclass(frozen=True)
class IdentificationOptions:
    """Settings of :func:`fit_static` and :func:`fit_dynamic`.

    Attributes:
        steady: steady-state detection for the static fit.
        min_static_samples: steady samples a segment needs for the static fit.
        min_joule_span_a2: the steady samples' P must span at least this (else d_ss is not
            told apart from an offset: no steady-state windows at different P).
        min_seebeck_span_v: V_S must span at least this, in the steady samples for the
            static fit and over the recording for the dynamic fit.
        rank_tolerance: smallest accepted det(G) / (G11 G22) of a 2x2 normal matrix G
            (1 - squared cosine between the two regressors).
        min_dynamic_samples: consecutive usable sample pairs needed for the dynamic fit.
        output_error_iterations: Gauss-Newton steps on the simulation error (0: equation
            error only).
        peltier_term: fit e_ss (three regressors P, Q, V_S); False fits the seed's eq. 5
            (P, V_S) and gives e_ss = 0 everywhere (:attr:`PeltierTerm.OFF`).
        min_peltier_span_w: the steady samples' Q must span at least this for e_ss to be
            fitted (else :attr:`PeltierTerm.NOT_SEPARABLE`, e_ss = 0).
        min_peltier_separation: smallest accepted 1 - R^2 of Q regressed on P and V_S over
            the steady samples (uncentred, as the model has no intercept; 1 / the variance
            inflation of e_ss); below it, :attr:`PeltierTerm.NOT_SEPARABLE`. At 0.001 the
            error of e_ss is at most ~30 times what it would be with Q at right angles to P
            and V_S: some 20% with the few hundredths of a degree of steady-state bias, which
            still predicts better than e_ss = 0 when the TED has the term (R_HE ~9 K/W). The
            simulator's excitation gives 0.03-0.11.
        peltier_negative_tolerance_c_per_w: an unconstrained e_ss in [-tolerance, 0) is
            noise around 0 and is put at 0 (:attr:`PeltierTerm.CONSTRAINED`); below
            -tolerance the segment fails (:attr:`FitFailure.PELTIER_NEGATIVE`): e_ss is R_HE,
            several K/W, so a clearly negative fit means Q has the wrong sign.
        peltier_sign_error_fraction: where at least this share of the segments with a
            separable Q fit e_ss clearly negative, Q's sign is taken to be wrong and those
            segments fail (:attr:`FitFailure.PELTIER_NEGATIVE`); below it, each such
            segment drops the term (:attr:`PeltierTerm.NEGATIVE`).
        min_prior_segments, min_prior_fraction: segments fitted with one model (a number,
            and a share of the array) that a segment whose steady states do not separate P
            from V_S needs for its prior (their median and spread,
            :attr:`PeltierTerm.PRIOR`); fewer, and such a segment fails as before: a
            recording that most segments cannot be fitted from is a bad recording.
        min_static_separation: smallest 1 - cos^2 of P and V_S over a segment's steady
            samples with which its own two-regressor fit stands; below it the fit is
            regularised toward the array (:attr:`PeltierTerm.PRIOR`): two windows both
            cooling (P and V_S nearly proportional, 1 - cos^2 8e-4) fitted b_ss 37 in a
            calibration-loop run, the array's median 97. Well-excited segments: 0.2-0.9.
        max_prior_rms_c: largest RMS residual on the steady samples, degC, with which a
            segment's fit toward the prior is kept (a healthy segment's fit reaches ~0.1-0.3
            degC; the seed's spec was 2-3 degC open loop).
        transient_refinements: rounds of :func:`identify` refitting on steady samples
            corrected by the fitted model (:func:`remaining_transient`); 0 is the plain
            steady-state fit.

    """

    steady: SteadyStateCriteria = SteadyStateCriteria()
    min_static_samples: int = 50
    min_joule_span_a2: float = 0.5
    min_seebeck_span_v: float = 0.02
    rank_tolerance: float = 1e-6
    min_dynamic_samples: int = 200
    output_error_iterations: int = 8
    peltier_term: bool = True
    min_peltier_span_w: float = 0.1
    min_peltier_separation: float = 0.001
    peltier_negative_tolerance_c_per_w: float = 1.0
    peltier_sign_error_fraction: float = 0.5
    min_prior_segments: int = 4
    min_prior_fraction: float = 0.5
    min_static_separation: float = 0.01
    max_prior_rms_c: float = 1.0
    transient_refinements: int = 1


#: The default settings, one object (a default argument is evaluated once anyway).
DEFAULT_OPTIONS = IdentificationOptions()
