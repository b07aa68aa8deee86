"""Motor frequency and vibration amplitude from a window of accelerometer samples.

Method (plain numpy/scipy, no ROS):

1. **Masking.** Non-finite samples (missing, NaN) are excluded. Samples at or beyond the
   sensor range (``clip_level``) are *clipped*: their value says only "at least this
   much", so they are excluded from the fit (the unclipped samples of a clipped sinusoid
   still follow the sinusoid exactly, so amplitude and frequency stay unbiased even above
   the range). With ``clip_level=None`` flat tops (the window's maximum or minimum value
   repeated at least ``auto_clip_run`` times) are treated as clipped.
2. **Coarse search.** Hann-windowed, zero-padded periodogram of the de-meaned samples
   (missing samples set to zero). The fundamental is searched within the physical speed
   range ``[w_min, w_max]`` (the motor cannot turn faster than its free speed): the
   strongest line in ``[w_min, harmonic_order * w_max]`` is found, and the lowest
   significant line at ``peak / k`` (k = harmonic_order ... 1) inside ``[w_min, w_max]``
   is taken as the fundamental, so a harmonic that is stronger than the fundamental
   (clipping, speed ripple) is not mistaken for the motor speed. A line is *significant*
   when its periodogram power exceeds ``detection_threshold`` times the mean noise power
   per bin (estimated from the spectrum's median) and ``-harmonic_rel_db`` dB of the
   strongest line.
3. **Interpolation.** Gaussian (log-parabolic) interpolation of the peak gives a start
   well inside one DFT bin.
4. **Maximum-likelihood refinement.** For white Gaussian noise the ML estimate is the
   nonlinear least-squares fit of ``c + sum_h a_h cos(h w n) + b_h sin(h w n)`` to the
   unmasked samples. The linear parameters are solved exactly for each ``w`` (variable
   projection) and the concentrated residual is minimised over ``w`` within +-1 bin of
   the start (bounded Brent). Harmonics h >= 2 are included only where the periodogram
   shows them (they then also carry frequency information).
5. **Uncertainty.** The covariance is ``sigma^2 (J^T J)^-1`` at the solution, with
   ``sigma^2`` the residual variance and J the Jacobian of the model over the samples
   actually used (so masks and gaps are accounted for). For a pure sinusoid over N
   contiguous samples this equals the Cramer-Rao bound
   ``var(w) = 24 sigma^2 / (A^2 N (N^2 - 1))`` [rad^2/sample^2] and ``var(A) = 2 sigma^2/N``
   (see :func:`crb_frequency_variance` for the factor 2 against the 12 sigma^2 form).
6. **Chirp.** With ``fit_chirp`` the phase is refined to ``w n + beta n^2 / 2`` (Gauss-
   Newton, variable projection) and ``frequency_end`` = the frequency at the window's last
   sample and ``chirp_rate`` (rad/s^2) are reported with their covariance; ``frequency``
   stays the stationary ML estimate (the window's mean frequency).

Units: frequencies in rad/s, amplitudes in the unit of the samples (m/s^2).
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from .flags import FLAG_NO_SIGNAL, FLAG_SATURATED, FLAG_GAP

__all__ = ['ToneEstimate', 'SpectralConfig', 'estimate_tone', 'crb_frequency_variance',
           'crb_amplitude_variance',
           'clip_mask', 'FIT_FLAG_FEW_SAMPLES', 'FIT_FLAG_HEAVY_CLIPPING']

#: Extra, estimator-internal bits (above the message's flag bits, never published).
FIT_FLAG_FEW_SAMPLES = 1 << 16     # too few usable samples for a fit
FIT_FLAG_HEAVY_CLIPPING = 1 << 17  # most samples clipped, fit from the few unclipped ones


@dataclass(frozen=True)
class SpectralConfig:
    """Settings of :func:`estimate_tone` (all frequencies in rad/s)."""

    w_min: float = 2.0 * np.pi * 5.0      # lowest speed searched [rad/s]
    w_max: float = 2.0 * np.pi * 500.0    # highest speed searched [rad/s] (free speed + margin)
    harmonic_order: int = 4               # sub-harmonic check down to peak / harmonic_order
    fit_harmonics: int = 5                # harmonics the ML fit may include (1 = fundamental only)
    detection_threshold: float = 30.0     # line power / mean noise power per bin (~15 dB)
    harmonic_rel_db: float = 40.0         # a harmonic weaker than peak - this [dB] is ignored
    subharmonic_rel_db: float = 20.0      # a sub-harmonic weaker than this is not the fundamental
    zero_pad: int = 4                     # zero-padding factor of the coarse DFT
    min_samples: int = 32                 # fewer usable samples -> no fit
    min_cycles: float = 2.0               # window must span this many periods of w_min
    auto_clip_run: int = 3                # flat-top detection when clip_level is None
    min_unclipped_fraction: float = 0.15  # below this the fit is flagged heavy clipping
    clip_harmonics_fraction: float = 0.05  # more clipped samples: fit the fundamental only
    fit_chirp: bool = True                # also fit a frequency sweep (frequency_end)
    chirp_order: int = 2                  # 1: linear sweep, 2: quadratic sweep

    def validate(self):
        if not (np.isfinite(self.w_min) and self.w_min > 0):
            raise ValueError(f'w_min must be > 0 rad/s, got {self.w_min}')
        if not (np.isfinite(self.w_max) and self.w_max > self.w_min):
            raise ValueError(f'w_max must be > w_min = {self.w_min} rad/s, got {self.w_max}')
        if self.harmonic_order < 1 or self.fit_harmonics < 1:
            raise ValueError('harmonic_order and fit_harmonics must be >= 1')
        if self.detection_threshold <= 1.0:
            raise ValueError(f'detection_threshold must be > 1, got {self.detection_threshold}')
        return self


@dataclass
class ToneEstimate:
    """Result of :func:`estimate_tone`. NaN fields when no line was found."""

    frequency: float = float('nan')            # [rad/s] fundamental (motor speed)
    frequency_variance: float = float('nan')   # [rad^2/s^2]
    amplitude: float = float('nan')            # [unit of samples] amplitude of the fundamental
    amplitude_variance: float = float('nan')
    phase: float = float('nan')                # [rad] of the fundamental at the window centre
    offset: float = float('nan')               # mean (DC, gravity) of the fit
    noise_variance: float = float('nan')       # residual variance per sample
    snr_db: float = float('nan')               # 10 log10(A^2 / (2 sigma^2))
    harmonics: tuple = ()                      # amplitudes of the fitted harmonics h = 2, 3, ...
    n_samples: int = 0                         # samples in the window
    n_used: int = 0                            # samples used by the fit
    n_clipped: int = 0
    n_missing: int = 0
    coarse_frequency: float = float('nan')     # [rad/s] interpolated DFT start value
    frequency_end: float = float('nan')        # [rad/s] at the window's last sample (chirp fit)
    frequency_end_variance: float = float('nan')
    chirp_rate: float = float('nan')           # [rad/s^2] d(frequency)/dt within the window
    chirp_rate_variance: float = float('nan')
    cov_end_chirp: float = float('nan')        # [rad^2/s^3] covariance(frequency_end, chirp_rate)
    flags: int = 0                             # FLAG_* bits of StiffnessEstimate + FIT_FLAG_*
    extra: dict = field(default_factory=dict)

    @property
    def ok(self):
        return np.isfinite(self.frequency) and not (self.flags & (FLAG_NO_SIGNAL | FIT_FLAG_FEW_SAMPLES))


def crb_frequency_variance(amplitude, noise_variance, n, sample_rate=1.0):
    """Cramer-Rao bound of the frequency of a real sinusoid in white noise [rad^2/s^2].

    For ``x[n] = A cos(w n + phi) + e[n]``, ``e`` white with variance ``sigma^2``, and
    unknown A, w, phi (Kay, *Fundamentals of Statistical Signal Processing I*, Ex. 3.14):
    ``var(w) >= 12 / (eta N (N^2 - 1))`` rad^2/sample^2 with ``eta = A^2 / (2 sigma^2)``,
    i.e. ``24 sigma^2 / (A^2 N (N^2 - 1))``, times ``sample_rate^2`` for rad^2/s^2.

    Note: the often quoted ``12 sigma^2 / (A^2 N (N^2 - 1))`` is the same bound written
    with ``eta = A^2 / sigma^2`` (or for a complex exponential in complex noise of total
    variance ``2 sigma^2``); for a real sinusoid with real noise variance ``sigma^2`` it is
    a factor 2 too small, i.e. not attainable.
    """
    n = float(n)
    return 24.0 * noise_variance / (amplitude ** 2 * n * (n * n - 1.0)) * sample_rate ** 2


def crb_amplitude_variance(noise_variance, n):
    """Cramer-Rao bound of the amplitude of a real sinusoid in white noise: 2 sigma^2 / N."""
    return 2.0 * noise_variance / float(n)


def clip_mask(x, clip_level=None, auto_clip_run=3):
    """Boolean mask of clipped samples (NaN samples are never 'clipped').

    ``clip_level > 0``: samples with ``|x| >= clip_level`` (with a relative tolerance of
    1e-6 so a float32 copy of the range counts). ``clip_level`` 0 or None: flat tops, i.e.
    the window's max (min) value if it occurs at least ``auto_clip_run`` times.
    """
    x = np.asarray(x, dtype=float)
    finite = np.isfinite(x)
    mask = np.zeros(x.shape, dtype=bool)
    if not finite.any():
        return mask
    if clip_level is not None and clip_level > 0:
        mask[finite] = np.abs(x[finite]) >= clip_level * (1.0 - 1e-6)
        return mask
    xf = x[finite]
    hi, lo = xf.max(), xf.min()
    if hi == lo:
        return mask
    for v in (hi, lo):
        eq = finite & (x == v)
        if eq.sum() >= auto_clip_run:
            mask |= eq
    return mask


def _design(w, n, harmonics):
    """Design matrix [1, cos(h w n), sin(h w n) ...] for harmonic numbers ``harmonics``."""
    cols = [np.ones_like(n)]
    for h in harmonics:
        ph = h * w * n
        cols.append(np.cos(ph))
        cols.append(np.sin(ph))
    return np.column_stack(cols)


def _design_multi(ws, n):
    """Design matrix [1, cos(w_i n), sin(w_i n) ...] for independent lines ws."""
    cols = [np.ones_like(n)]
    for w in ws:
        cols.append(np.cos(w * n))
        cols.append(np.sin(w * n))
    return np.column_stack(cols)


def _lsq(a, y):
    """Least squares by the normal equations (a few well-conditioned columns: cos/sin of
    distinct frequencies over centred indices), falling back to lstsq if singular."""
    ata = a.T @ a
    aty = a.T @ y
    try:
        coef = np.linalg.solve(ata, aty)
    except np.linalg.LinAlgError:
        coef = np.linalg.lstsq(a, y, rcond=None)[0]
    return coef, ata


def _solve(w, n, y, harmonics):
    a = _design(w, n, harmonics)
    coef, _ = _lsq(a, y)
    r = y - a @ coef
    return coef, float(r @ r)


def estimate_tone(samples, sample_rate, config=None, *, clip_level=None, valid=None):
    """Estimate the fundamental of the vibration in ``samples``.

    samples: 1-D array on a uniform grid (NaN = missing sample).
    sample_rate: [Hz].
    config: :class:`SpectralConfig` (search range etc.).
    clip_level: sensor full-scale range in the unit of the samples (None/0: detect flat tops).
    valid: optional boolean mask of usable samples (False = missing).
    Returns a :class:`ToneEstimate`.
    """
    cfg = (config or SpectralConfig()).validate()
    fs = float(sample_rate)
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f'sample_rate must be > 0 Hz, got {sample_rate}')
    x = np.asarray(samples, dtype=float).ravel()
    n_total = x.size
    finite = np.isfinite(x)
    if valid is not None:
        finite &= np.asarray(valid, dtype=bool).ravel()
    clipped = clip_mask(np.where(finite, x, np.nan), clip_level, cfg.auto_clip_run)
    use = finite & ~clipped
    est = ToneEstimate(n_samples=n_total, n_used=int(use.sum()), n_clipped=int(clipped.sum()),
                       n_missing=int(n_total - finite.sum()))
    if est.n_clipped:
        est.flags |= FLAG_SATURATED
    if est.n_missing:
        est.flags |= FLAG_GAP
    if est.n_used < cfg.min_samples or n_total < cfg.min_samples:
        est.flags |= FIT_FLAG_FEW_SAMPLES | FLAG_NO_SIGNAL
        return est
    if finite.sum() and est.n_used < cfg.min_unclipped_fraction * finite.sum():
        est.flags |= FIT_FLAG_HEAVY_CLIPPING

    # --- 2. coarse search on the zero-padded Hann periodogram (all finite samples) ------
    nyq = np.pi * fs                                  # [rad/s]
    w_min = cfg.w_min
    w_max = min(cfg.w_max, 0.98 * nyq)
    if n_total / fs < cfg.min_cycles * 2.0 * np.pi / w_min:
        # the window is too short for the lowest speeds: raise the lower limit
        w_min = cfg.min_cycles * 2.0 * np.pi * fs / n_total
    if w_min >= w_max:
        est.flags |= FLAG_NO_SIGNAL
        est.extra['reason'] = 'window too short for the speed range'
        return est
    mean = x[finite].mean()
    xc = np.where(finite, x - mean, 0.0)
    nfft = int(2 ** np.ceil(np.log2(n_total * cfg.zero_pad)))
    win = np.hanning(n_total)
    spec = np.abs(np.fft.rfft(xc * win, nfft)) ** 2
    dw = 2.0 * np.pi * fs / nfft                      # [rad/s] per padded bin
    # mean noise power per bin from the median (exponential distribution: mean = median/ln2)
    noise = np.median(spec[1:]) / np.log(2.0)
    noise = max(noise, np.finfo(float).tiny)
    k_lo = max(1, int(np.floor(w_min / dw)))
    k_hi_ext = min(len(spec) - 2, int(np.ceil(min(cfg.harmonic_order * w_max, 0.98 * nyq) / dw)))
    k_hi = min(len(spec) - 2, int(np.ceil(w_max / dw)))
    seg = spec[k_lo:k_hi_ext + 1]
    if seg.size == 0:
        est.flags |= FLAG_NO_SIGNAL
        return est
    k_peak = k_lo + int(np.argmax(seg))
    p_peak = spec[k_peak]
    rel = 10.0 ** (-cfg.harmonic_rel_db / 10.0)

    def significant(p):
        return p >= cfg.detection_threshold * noise and p >= rel * p_peak

    bin_pad = nfft / n_total                          # padded bins per DFT resolution bin
    n_idx = np.arange(n_total, dtype=float) - 0.5 * (n_total - 1)   # centred index
    nu, yu = n_idx[use], x[use]

    def local_peak(centre, half):
        """Index of a local maximum of the periodogram within centre +- half, or None."""
        a = max(k_lo, int(np.floor(centre - half)))
        b = min(len(spec) - 2, int(np.ceil(centre + half)))
        if b < a:
            return None
        kk = a + int(np.argmax(spec[a:b + 1]))
        if spec[kk] >= spec[kk - 1] and spec[kk] >= spec[kk + 1]:
            return kk
        return None

    def line_z(ws, j):
        """Significance of line j in a joint least-squares fit of lines ws [rad/sample]
        on the samples used: (a, b) Mahalanobis norm / 2, ~ Exp(1) if there is no line.
        Exact for masks and gaps (no spectral leakage through the holes)."""
        a = _design_multi(ws, nu)
        coef, ata = _lsq(a, yu)
        r = yu - a @ coef
        s2 = max(float(r @ r) / max(1, len(yu) - a.shape[1]), np.finfo(float).tiny)
        cov = s2 * np.linalg.pinv(ata)
        sl = slice(1 + 2 * j, 3 + 2 * j)
        p = coef[sl]
        amp2 = [float(coef[1 + 2 * i] ** 2 + coef[2 + 2 * i] ** 2) for i in range(len(ws))]
        try:
            z = 0.5 * float(p @ np.linalg.solve(cov[sl, sl], p))
        except np.linalg.LinAlgError:
            z = 0.0
        return z, amp2

    def significant_line(ws, j, rel_power=rel):
        z, amp2 = line_z(ws, j)
        return z >= cfg.detection_threshold and amp2[j] >= rel_power * max(amp2)

    rel_sub = 10.0 ** (-cfg.subharmonic_rel_db / 10.0)

    k_fund = None
    w_peak = k_peak * dw / fs
    for k in range(cfg.harmonic_order, 1, -1):
        centre = k_peak / k
        if centre < k_lo or centre > k_hi:
            continue
        kk = local_peak(centre, max(1.0, 0.6 * bin_pad))
        if kk is None or spec[kk] < cfg.detection_threshold * noise:
            continue
        # the fundamental of a vibration motor dominates (clipping and speed ripple make
        # weaker harmonics); a sub-harmonic far below the peak is a spur / sideband
        if spec[kk] >= rel_sub * p_peak and significant_line([kk * dw / fs, w_peak], 0, rel_sub):
            k_fund = kk
            break
    if k_fund is None and k_lo <= k_peak <= k_hi:
        k_fund = k_peak if spec[k_peak] >= cfg.detection_threshold * noise else None
    if k_fund is None:
        # strongest line is outside [w_min, w_max] without an in-range sub-harmonic:
        # take the strongest in-range line if it is significant
        inrange = spec[k_lo:k_hi + 1]
        kk = k_lo + int(np.argmax(inrange))
        if (inrange.size and spec[kk] >= cfg.detection_threshold * noise
                and significant_line([kk * dw / fs], 0)):
            k_fund = kk
    if k_fund is None:
        est.flags |= FLAG_NO_SIGNAL
        est.extra['peak_to_noise'] = float(p_peak / noise)
        return est

    # --- 3. Gaussian interpolation (log-parabola through the three bins) ---------------
    lm, l0, lp = np.log(spec[k_fund - 1:k_fund + 2] + noise * 1e-12)
    den = lm - 2.0 * l0 + lp
    delta = 0.5 * (lm - lp) / den if den < 0 else 0.0
    delta = float(np.clip(delta, -0.5, 0.5))
    w0 = (k_fund + delta) * dw                        # [rad/s]
    est.coarse_frequency = w0
    est.extra['peak_to_noise'] = float(spec[k_fund] / noise)

    # harmonics visible in the spectrum at h * w0 (h >= 2) that a joint fit confirms
    # join the fit (a line near, but not at, a multiple is interference: left out)
    harmonics = [1]
    wn0 = w0 / fs                                     # rad/sample
    # with clipping, the spectrum's harmonics are mostly the clipping's, and over the few
    # unclipped stretches (near the zero crossings) harmonics are nearly collinear with the
    # fundamental: fit the fundamental alone (a small real harmonic biases A by a few %,
    # a collinear fit by tens of %)
    clipped_heavily = est.n_clipped > cfg.clip_harmonics_fraction * max(1, n_total - est.n_missing)
    for h in range(2, 1 if clipped_heavily else cfg.fit_harmonics + 1):
        kc = h * (k_fund + delta)
        if h * w0 >= 0.95 * nyq or kc + 2 >= len(spec):
            break
        kk = local_peak(kc, max(1.0, 0.6 * bin_pad))
        if kk is None or spec[kk] < cfg.detection_threshold * noise:
            continue
        ws = [hh * wn0 for hh in harmonics] + [h * wn0]
        if significant_line(ws, len(ws) - 1):
            harmonics.append(h)

    # --- 4. ML (nonlinear least squares) refinement on the unmasked samples -------------
    bin_w = 2.0 * np.pi / n_total
    lo, hi = max(wn0 - bin_w, 0.5 * w_min / fs), min(wn0 + bin_w, np.pi / max(harmonics) * 0.999)
    res = minimize_scalar(lambda wn: _solve(wn, nu, yu, harmonics)[1], bounds=(lo, hi),
                          method='bounded', options={'xatol': 1e-10 * np.pi})
    wn_hat = float(res.x)
    # guard: a bounded minimiser may stop at an edge if the start was off; accept anyway
    coef, rss = _solve(wn_hat, nu, yu, harmonics)

    # --- 5. covariance sigma^2 (J^T J)^-1 over the samples used ------------------------
    n_par = 1 + 2 * len(harmonics) + 1
    dof = max(1, est.n_used - n_par)
    sigma2 = rss / dof
    # coloured noise (the accelerometer's low-pass): the bound depends on the noise density
    # AT the line, not on the broadband residual variance. Estimate the white-equivalent
    # variance from the residual's periodogram around the fundamental and use it where it
    # is larger (never smaller: white noise keeps exactly the CRB).
    resid = np.zeros(n_total)
    resid[use] = yu - _design(wn_hat, nu, harmonics) @ coef
    wu = win * use
    pr = np.abs(np.fft.rfft(resid * wu, nfft)) ** 2
    k0 = (k_fund + delta)
    kk = np.arange(len(pr))
    # around the line, but not on it: a periodic misfit (clip edges, speed ripple) leaves
    # residual power exactly at the fundamental that is not noise
    sel = (kk >= max(1, 0.5 * k0)) & (kk <= 1.5 * k0) & (np.abs(kk - k0) > 2.5 * bin_pad)
    denom = float(np.sum(wu * wu))
    noise_scale = 1.0
    if sel.sum() >= 3 and denom > 0:
        sigma2_line = float(np.median(pr[sel]) / np.log(2.0)) / denom
        ratio = sigma2_line / max(sigma2, np.finfo(float).tiny)
        # the band holds only a few independent bins (~40 % scatter): correct only clearly
        # coloured noise, so white noise is not inflated by the scatter
        noise_scale = ratio if ratio > 2.0 else 1.0
    est.extra['noise_scale'] = noise_scale
    a_mat = _design(wn_hat, nu, harmonics)
    dmodel_dw = _dphase(wn_hat, 0.0, nu, harmonics, coef) * nu
    jac = np.column_stack([dmodel_dw, a_mat])
    try:
        cov = noise_scale * sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((jac.shape[1], jac.shape[1]), np.inf)
    a1, b1 = coef[1], coef[2]
    amp = float(np.hypot(a1, b1))
    g = np.array([a1, b1]) / amp if amp > 0 else np.zeros(2)
    var_amp = float(g @ cov[2:4, 2:4] @ g)

    est.frequency = wn_hat * fs
    est.frequency_variance = float(cov[0, 0]) * fs * fs
    est.amplitude = amp
    est.amplitude_variance = var_amp
    est.phase = float(np.arctan2(-b1, a1))
    est.offset = float(coef[0])
    est.noise_variance = float(sigma2)
    est.snr_db = float(10.0 * np.log10(amp * amp / (2.0 * sigma2))) if sigma2 > 0 else float('inf')
    est.harmonics = tuple(float(np.hypot(coef[1 + 2 * i], coef[2 + 2 * i]))
                          for i in range(1, len(harmonics)))
    est.extra['harmonic_numbers'] = tuple(harmonics)
    est.frequency_end = est.frequency
    est.frequency_end_variance = est.frequency_variance
    est.chirp_rate = 0.0
    est.chirp_rate_variance = 0.0
    est.cov_end_chirp = 0.0
    if cfg.fit_chirp:
        # every harmonic below Nyquist joins the chirp fit: a chirped harmonic is smeared
        # in the spectrum (h times the sweep), so the line test above can miss it, and an
        # unmodelled harmonic biases the sweep rate (2 extra parameters cost ~nothing)
        hs = [h for h in range(1, (1 if clipped_heavily else cfg.fit_harmonics) + 1)
              if h * wn_hat < 0.95 * np.pi]
        c0, r0 = _solve(wn_hat, nu, yu, hs)
        _fit_chirp(est, wn_hat, nu, yu, hs, c0, r0, n_total, fs, order=cfg.chirp_order,
                   noise_scale=noise_scale)
    return est


def _dphase(w, beta, n, harmonics, coef):
    """d(model)/d(phase) per sample for phase(n) = w n + beta n^2 / 2 (times h per harmonic)."""
    return _dphase_poly(w * n + 0.5 * beta * n * n, harmonics, coef)


def _dphase_poly(ph0, harmonics, coef):
    out = np.zeros_like(ph0)
    for i, h in enumerate(harmonics):
        ah, bh = coef[1 + 2 * i], coef[2 + 2 * i]
        ph = h * ph0
        out += h * (-ah * np.sin(ph) + bh * np.cos(ph))
    return out


def _design_phase(ph0, harmonics):
    cols = [np.ones_like(ph0)]
    for h in harmonics:
        cols.append(np.cos(h * ph0))
        cols.append(np.sin(h * ph0))
    return np.column_stack(cols)


def _fit_chirp(est, w0, nu, yu, harmonics, coef0, rss0, n_total, fs, order=2, iterations=8,
               noise_scale=1.0):
    """Refine to a polynomial phase ``sum_k q_k u^k`` (k = 1 .. order + 1, u = n / (N/2)
    in [-1, 1]): order 1 is a linear chirp, order 2 a quadratic frequency sweep. Gauss-
    Newton with variable projection (the linear amplitudes are re-solved every step).
    Reports the frequency at the window's last sample and its time derivative there, with
    their covariance. Used to track a speed that changes within the window (a 2 Hz grip)
    without the window's lag; order 2 keeps the end value unbiased for a curved sweep."""
    half = 0.5 * n_total
    u = nu / half
    powers = np.arange(1, order + 2)
    q = np.zeros(order + 1)
    q[0] = w0 * half                                 # phase = w n = (w half) u
    coef, rss = coef0, rss0

    def phase(qv):
        return sum(qv[k] * u ** (k + 1) for k in range(len(qv)))

    for _ in range(iterations):
        ph0 = phase(q)
        d = _dphase_poly(ph0, harmonics, coef)
        a = _design_phase(ph0, harmonics)
        jac = np.column_stack([d * u ** p for p in powers] + [a])
        r = yu - a @ coef
        try:
            step = np.linalg.solve(jac.T @ jac, jac.T @ r)
        except np.linalg.LinAlgError:
            return
        dq = step[:order + 1]
        # trust region: the phase may move by at most pi/2 anywhere in the window per
        # step (|u| <= 1), so Gauss-Newton cannot jump to an aliased solution
        big = float(np.sum(np.abs(dq)))
        if big > 0.5 * np.pi:
            dq = dq * (0.5 * np.pi / big)
        q_new = q + dq
        a_new = _design_phase(phase(q_new), harmonics)
        c_new, _ = _lsq(a_new, yu)
        r_new = yu - a_new @ c_new
        rss_new = float(r_new @ r_new)
        if rss_new > rss * (1 + 1e-12):
            break
        q, coef, rss = q_new, c_new, rss_new
        if np.all(np.abs(dq) < 1e-10):
            break
    dof = max(1, len(yu) - (len(coef) + order + 1))
    sigma2 = rss / dof
    ph0 = phase(q)
    d = _dphase_poly(ph0, harmonics, coef)
    jac = np.column_stack([d * u ** p for p in powers] + [_design_phase(ph0, harmonics)])
    try:
        cov = noise_scale * sigma2 * np.linalg.inv(jac.T @ jac)[:order + 1, :order + 1]
    except np.linalg.LinAlgError:
        return
    u_end = (n_total - 1) / 2.0 / half
    # frequency [rad/sample] = dphase/dn = sum k q_k u^(k-1) / half; its derivative per
    # sample = sum k (k-1) q_k u^(k-2) / half^2
    g_w = np.array([p * u_end ** (p - 1) / half for p in powers])
    g_d = np.array([p * (p - 1) * u_end ** max(p - 2, 0) / half ** 2 if p >= 2 else 0.0
                    for p in powers])
    w_end = float(g_w @ q) * fs
    w_mean = float(q[0] / half * fs)
    if not (np.isfinite(w_end) and abs(w_end - w_mean) <= 0.25 * abs(w_mean)):
        est.extra['chirp_rejected'] = w_end          # implausible sweep: keep the mean
        return
    est.frequency_end = w_end
    est.frequency_end_variance = float(g_w @ cov @ g_w) * fs * fs
    est.chirp_rate = float(g_d @ q) * fs * fs             # [rad/s^2] at the last sample
    est.chirp_rate_variance = float(g_d @ cov @ g_d) * fs ** 4
    est.cov_end_chirp = float(g_w @ cov @ g_d) * fs ** 3
    est.extra['chirp_centre_frequency'] = float(q[0] / half * fs)
