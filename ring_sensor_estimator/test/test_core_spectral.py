"""Spectral estimator on synthetic signals: CRB efficiency, harmonics, clipping, gaps."""

import numpy as np
import pytest

from ring_sensor_estimator.core.flags import FLAG_GAP, FLAG_NO_SIGNAL, FLAG_SATURATED
from ring_sensor_estimator.core.spectral import (
    SpectralConfig, clip_mask, crb_amplitude_variance, crb_frequency_variance, estimate_tone)

FS = 10_000.0


def tone(w, n, amp=1.0, phase=0.0, offset=0.0):
    t = np.arange(n) / FS
    return offset + amp * np.cos(w * t + phase)


def test_crb_formula_matches_fisher_information_numerically():
    # Fisher information of w for A cos(w n + phi) with A, phi known is sum (A n sin)^2 / s2;
    # with A and phi unknown (centred n) the bound is 24 s2 / (A^2 N (N^2-1)) for large N.
    n, amp, s2 = 400, 1.3, 0.2
    k = np.arange(n) - (n - 1) / 2
    w, phi = 0.3, 0.4
    jac = np.column_stack([-amp * k * np.sin(w * k + phi), np.cos(w * k + phi),
                           -amp * np.sin(w * k + phi)])
    var_w = s2 * np.linalg.inv(jac.T @ jac)[0, 0]
    assert var_w == pytest.approx(crb_frequency_variance(amp, s2, n), rel=0.02)


def test_frequency_within_2x_crb_at_10db_monte_carlo():
    rng = np.random.default_rng(12345)
    n, amp = 1000, 1.0
    s2 = amp ** 2 / 2.0 / 10.0            # SNR = A^2 / (2 sigma^2) = 10 dB
    errs, reported, aerr = [], [], []
    for _ in range(300):
        w = 2 * np.pi * rng.uniform(60.0, 300.0)
        x = tone(w, n, amp, rng.uniform(0, 2 * np.pi), 0.5) + rng.normal(0, np.sqrt(s2), n)
        e = estimate_tone(x, FS)
        assert e.ok
        errs.append(e.frequency - w)
        reported.append(e.frequency_variance)
        aerr.append(e.amplitude - amp)
    crb = crb_frequency_variance(amp, s2, n, FS)
    mse = np.mean(np.square(errs))
    # an efficient estimator has mse/crb = 1; 300 trials give a relative spread of ~8 %,
    # so 0.75 is a safe floor (a lower value would mean a wrong bound or a wrong test)
    assert 0.75 < mse / crb < 2.0
    # the reported variance is an honest uncertainty: close to the measured spread
    assert np.mean(reported) == pytest.approx(mse, rel=0.25)
    amse = np.mean(np.square(aerr))
    assert 0.7 < amse / crb_amplitude_variance(s2, n) < 2.0
    # the 12 sigma^2 form of the bound is a factor 2 below the attainable one
    assert mse > crb_frequency_variance(amp, s2, n, FS) / 2.0


def test_sub_bin_precision_noise_free():
    n = 2000
    w = 2 * np.pi * 83.37                 # 16.674 DFT bins: between bins
    e = estimate_tone(tone(w, n, 2.0, 1.0), FS)
    bin_w = 2 * np.pi * FS / n
    assert abs(e.frequency - w) < 1e-6 * bin_w
    assert e.amplitude == pytest.approx(2.0, rel=1e-6)


def test_harmonic_stronger_than_fundamental_is_not_taken_for_the_speed():
    rng = np.random.default_rng(1)
    n, w = 2000, 2 * np.pi * 80.0
    x = tone(w, n, 0.5) + tone(2 * w, n, 2.0, 1.0) + tone(3 * w, n, 0.8, 2.0)
    x += rng.normal(0, 0.1, n)
    e = estimate_tone(x, FS, SpectralConfig(w_max=2 * np.pi * 200.0))
    assert e.frequency == pytest.approx(w, abs=5 * np.sqrt(e.frequency_variance))
    assert e.amplitude == pytest.approx(0.5, abs=5 * np.sqrt(e.amplitude_variance))
    assert e.extra['harmonic_numbers'][:3] == (1, 2, 3)
    # harmonics tied to the same w improve the frequency: variance below the
    # fundamental-only bound
    crb_fund = crb_frequency_variance(0.5, e.noise_variance, n, FS)
    assert e.frequency_variance < crb_fund


def test_no_octave_error_when_fundamental_dominates():
    rng = np.random.default_rng(2)
    n, w = 2000, 2 * np.pi * 70.0
    x = tone(w, n, 2.0) + tone(2 * w, n, 0.3) + rng.normal(0, 0.2, n)
    e = estimate_tone(x, FS)
    assert e.frequency == pytest.approx(w, rel=1e-3)


def test_line_outside_physical_range_is_ignored():
    rng = np.random.default_rng(3)
    n = 2000
    w_motor, w_hum = 2 * np.pi * 90.0, 2 * np.pi * 347.0     # hum not a harmonic of 90 Hz
    x = tone(w_motor, n, 1.0) + tone(w_hum, n, 3.0) + rng.normal(0, 0.2, n)
    e = estimate_tone(x, FS, SpectralConfig(w_min=2 * np.pi * 20, w_max=2 * np.pi * 150))
    assert e.frequency == pytest.approx(w_motor, rel=1e-3)


@pytest.mark.parametrize('auto', [False, True])
def test_clipping_is_masked_and_amplitude_recovered_above_range(auto):
    rng = np.random.default_rng(4)
    n, w, amp, rng_level = 2000, 2 * np.pi * 75.0, 5.0, 3.0
    x = np.clip(tone(w, n, amp, 0.3) + rng.normal(0, 0.05, n), -rng_level, rng_level)
    e = estimate_tone(x, FS, clip_level=None if auto else rng_level)
    assert e.flags & FLAG_SATURATED
    # expected clipped fraction of a sinusoid: 1 - (2/pi) asin(range/A)
    frac = 1 - 2 / np.pi * np.arcsin(rng_level / amp)
    assert e.n_clipped / n == pytest.approx(frac, abs=0.03)
    assert e.amplitude == pytest.approx(amp, abs=5 * np.sqrt(e.amplitude_variance))
    assert e.frequency == pytest.approx(w, abs=5 * np.sqrt(e.frequency_variance))
    # a fit that ignores the clipping would see roughly the range, not the amplitude
    naive = estimate_tone(x, FS, clip_level=100.0)
    assert naive.amplitude < amp - 20 * np.sqrt(e.amplitude_variance)


def test_clip_mask_auto_needs_repeated_extremes():
    x = np.array([0.0, 1.0, 0.5, -1.0, 0.3])
    assert not clip_mask(x).any()
    x = np.array([0.0, 1.0, 1.0, 1.0, 0.3, -0.2])
    assert clip_mask(x).sum() == 3


def test_missing_samples_are_masked_and_flagged():
    rng = np.random.default_rng(5)
    n, w, s = 2000, 2 * np.pi * 64.0, 0.1
    x = tone(w, n, 1.0) + rng.normal(0, s, n)
    x[700:1100] = np.nan
    e = estimate_tone(x, FS)
    assert e.flags & FLAG_GAP and e.n_missing == 400
    assert e.frequency == pytest.approx(w, abs=5 * np.sqrt(e.frequency_variance))
    # the reported variance is the bound for the samples actually present: Fisher
    # information (A^2 / 2 sigma^2) sum (n - mean n)^2 over the used indices
    idx = np.flatnonzero(np.isfinite(x)).astype(float)
    bound = 2 * s * s / (1.0 * np.sum((idx - idx.mean()) ** 2)) * FS ** 2
    assert e.frequency_variance == pytest.approx(bound, rel=0.15)
    # a hole at the end removes more information than one in the middle
    y = tone(w, n, 1.0) + rng.normal(0, s, n)
    y[1600:] = np.nan
    e_end = estimate_tone(y, FS)
    assert e_end.frequency_variance > 1.5 * e.frequency_variance


def test_noise_only_reports_no_signal():
    rng = np.random.default_rng(6)
    e = estimate_tone(rng.normal(0, 1.0, 2000), FS)
    assert e.flags & FLAG_NO_SIGNAL
    assert not e.ok and np.isnan(e.frequency)


def test_bad_input_is_rejected_with_field_name():
    with pytest.raises(ValueError, match='sample_rate'):
        estimate_tone(np.zeros(100), 0.0)
    with pytest.raises(ValueError, match='w_max'):
        estimate_tone(np.zeros(100), FS, SpectralConfig(w_min=10.0, w_max=5.0))


def test_reported_variance_honest_in_low_pass_coloured_noise():
    """The accelerometer's 400 Hz low-pass makes the noise density at the motor line ~7x
    the broadband residual variance / (fs/2); the reported variance must follow the
    density at the line (what the bound depends on), not the broadband variance."""
    from scipy import signal
    rng = np.random.default_rng(8)
    sos = signal.butter(1, 400.0, fs=FS, output='sos')
    n, errs, rep = 1500, [], []
    for _ in range(200):
        w = 2 * np.pi * rng.uniform(35, 60)
        noise = signal.sosfilt(sos, rng.normal(0, 0.3, n + 2000))[2000:]
        e = estimate_tone(tone(w, n, 1.0, rng.uniform(0, 6.3)) + noise, FS,
                          SpectralConfig(w_min=2 * np.pi * 20, w_max=2 * np.pi * 100))
        errs.append(e.frequency - w)
        rep.append(e.frequency_variance)
    mse = np.mean(np.square(errs))
    assert np.mean(rep) == pytest.approx(mse, rel=0.35)
