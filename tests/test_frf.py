"""Tests for posturob_mj.analysis.frf: cycle-averaged FRFs against linear filters with known response."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from posturob_mj.analysis import frf as F
from posturob_mj.analysis.comtest import prts_stimulus

RATE_HZ = 100.0
PERIOD_S = 20.0
CYCLE = int(RATE_HZ * PERIOD_S)  # 2000 samples
ODD_HARMONICS = np.arange(1, 50, 2)  # COMTEST's 25 PRTS harmonics, 0.05..2.45 Hz

# A 2nd-order Butterworth low-pass at 1 Hz followed by a 3-sample (30 ms) delay:
# gain and phase change over the PRTS band, and the delay makes the phase pass -pi.
_B, _A = signal.butter(2, 1.0, fs=RATE_HZ)
FILTER_B = np.concatenate([np.zeros(3), _B])
FILTER_A = _A


def filter_response(freq_hz: np.ndarray) -> np.ndarray:
    """The filter's exact frequency response H(e^{i 2 pi f / fs}), shape like freq_hz."""
    return signal.freqz(FILTER_B, FILTER_A, worN=np.asarray(freq_hz), fs=RATE_HZ)[1]


def prts_cycles(n_cycles: int) -> np.ndarray:
    """COMTEST's PRTS tilt, ``n_cycles`` whole 20 s cycles at 100 Hz, shape (n_cycles*2000,)."""
    one = prts_stimulus()[197 : 197 + CYCLE]  # the first cycle after the 197 leading zeros
    return np.tile(one, n_cycles)


def sum_of_sines_cycles(n_cycles: int) -> np.ndarray:
    """Sum of sines at harmonics 1, 2, 4, 8, 16, 32 with fixed phases, shape (n_cycles*2000,)."""
    t = np.arange(n_cycles * CYCLE) / RATE_HZ
    phases = [0.3, 2.1, -1.2, 0.7, 2.9, -2.4]
    return sum(np.sin(2 * np.pi * k / PERIOD_S * t + p) for k, p in zip([1, 2, 4, 8, 16, 32], phases))


@pytest.fixture(params=["prts", "sum_of_sines"], ids=["prts", "sum-of-sines"])
def stimulus(request) -> np.ndarray:
    """A noise-free periodic stimulus of 4 cycles at 100 Hz (20 s period)."""
    make = {"prts": prts_cycles, "sum_of_sines": sum_of_sines_cycles}[request.param]
    return make(4)


def test_per_harmonic_frf_equals_filter_response(stimulus):
    """With one bin per excited harmonic the estimate is the filter's H at that harmonic."""
    response = signal.lfilter(FILTER_B, FILTER_A, stimulus)
    est = F.periodic_frf(stimulus, response, sample_rate_hz=RATE_HZ, period_s=PERIOD_S)
    truth = filter_response(est.freq_hz)
    # After the skipped first cycle the filter transient has decayed by |pole|^2000 < 1e-30,
    # so the cycle DFT ratio is H exactly up to FFT rounding (~1e-13): 1e-9 is a safe bound.
    np.testing.assert_allclose(est.h, truth, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(est.gain, np.abs(truth), rtol=1e-9)
    np.testing.assert_allclose(est.phase_rad, np.unwrap(np.angle(truth)), atol=1e-9)
    np.testing.assert_allclose(est.phase_deg, np.degrees(est.phase_rad))
    assert est.n_cycles == 3
    # Noise-free linear response: coherence 1 to rounding (1e-12), limits collapse onto H.
    np.testing.assert_allclose(est.coherence, 1.0, atol=1e-12)
    np.testing.assert_allclose(est.gain_hi - est.gain_lo, 0.0, atol=1e-6)


def test_excited_harmonics_of_prts_are_the_odd_ones():
    """COMTEST's PRTS is antisymmetric over half a cycle, so only odd harmonics carry power."""
    harmonics = F.excited_harmonics(prts_cycles(1), samples_per_cycle=CYCLE)
    assert np.all(harmonics % 2 == 1)
    assert set(ODD_HARMONICS) <= set(harmonics)


def test_comtest_bins_average_the_filter_response_over_each_bin():
    """A multi-harmonic bin returns the stimulus-power-weighted mean of H over its harmonics."""
    x = prts_cycles(3)
    y = signal.lfilter(FILTER_B, FILTER_A, x)
    est = F.periodic_frf(
        x, y, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS, bins=F.COMTEST_PRTS_BINS
    )
    f_harm = ODD_HARMONICS / PERIOD_S
    h_harm = filter_response(f_harm)
    power = np.abs(F.cycle_spectra(x, samples_per_cycle=CYCLE, harmonics=ODD_HARMONICS)[0]) ** 2
    for b, idx in enumerate(F.COMTEST_PRTS_BINS):
        idx = list(idx)
        weighted = np.sum(power[idx] * h_harm[idx]) / np.sum(power[idx])
        # Exact identity G_xy/G_xx = sum|X|^2 H / sum|X|^2 up to rounding.
        assert est.h[b] == pytest.approx(weighted, rel=1e-9)
        assert est.freq_hz[b] == pytest.approx(f_harm[idx].mean(), rel=1e-12)
        # The weighted mean is a convex combination of the bin's H values, so it lies within
        # their largest distance from H at the bin centre (plus rounding).
        centre = filter_response(np.array([est.freq_hz[b]]))[0]
        spread = np.max(np.abs(h_harm[idx] - centre))
        assert abs(est.h[b] - centre) <= spread + 1e-12
    assert list(est.n_points) == [1, 1, 2, 2, 3, 4, 4, 4, 5, 5, 6]


def test_noise_lowers_coherence():
    """Output noise makes the coherence < 1 in every bin, more noise lowers it further."""
    rng = np.random.default_rng(1)
    x = prts_cycles(6)
    y = signal.lfilter(FILTER_B, FILTER_A, x)
    kwargs = dict(
        sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS, bins=F.COMTEST_PRTS_BINS
    )
    noise = rng.standard_normal(x.size)
    quiet = F.periodic_frf(x, y + 0.01 * noise, **kwargs)
    loud = F.periodic_frf(x, y + 0.1 * noise, **kwargs)
    # Any noise component uncorrelated with x drives gamma^2 below 1; 1e-6 is far above rounding.
    assert np.all(quiet.coherence < 1 - 1e-6)
    assert np.all(loud.coherence < quiet.coherence)
    assert np.all((loud.coherence >= 0) & (loud.coherence <= 1))


def test_confidence_region_covers_the_truth_at_its_nominal_rate():
    """Over many noisy trials the 95 % disc |H_est - H| <= r contains H about 95 % of the time."""
    rng = np.random.default_rng(2024)
    x = prts_cycles(6)  # 5 cycles averaged: dof = 10 per harmonic
    y_clean = signal.lfilter(FILTER_B, FILTER_A, x)
    truth = filter_response(ODD_HARMONICS / PERIOD_S)
    inside_disc, inside_gain, inside_phase = [], [], []
    for _ in range(80):
        y = y_clean + 0.05 * rng.standard_normal(x.size)
        est = F.periodic_frf(x, y, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS)
        radius = est.gain_hi - est.gain
        inside_disc.append(np.abs(est.h - truth) <= radius)
        inside_gain.append((est.gain_lo <= np.abs(truth)) & (np.abs(truth) <= est.gain_hi))
        # Compare phases modulo 2 pi around the estimate.
        d_phase = np.angle(truth * np.exp(-1j * est.phase_rad))
        inside_phase.append(
            (est.phase_lo_rad - est.phase_rad <= d_phase) & (d_phase <= est.phase_hi_rad - est.phase_rad)
        )
    disc = np.mean(inside_disc)
    # 80 trials x 25 harmonics = 2000 independent Bernoulli(0.95) draws (white noise: DFT bins
    # and cycles independent, and the region is exact for that case): standard deviation
    # 0.0049, so [0.93, 0.97] is +-4 sd (this seed gives 0.947).  With the prefactor 2/dof
    # instead of 2/(dof - 2) the same trials give 0.912, without the factor 2 they give 0.817.
    assert 0.93 <= disc <= 0.97
    # Gain and phase intervals each contain the disc, so they cover at least as often.
    assert np.mean(inside_gain) >= disc
    assert np.mean(inside_phase) >= disc


def test_limits_are_nan_when_undefined():
    """One cycle and one harmonic per bin leaves no degrees of freedom for the limits."""
    x = prts_cycles(2)
    y = signal.lfilter(FILTER_B, FILTER_A, x)
    single = F.periodic_frf(x, y, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS)
    assert single.n_cycles == 1
    assert np.all(np.isnan(single.gain_lo)) and np.all(np.isnan(single.phase_hi_rad))
    binned = F.periodic_frf(
        x, y, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS, bins=F.COMTEST_PRTS_BINS
    )
    multi = binned.n_points > 1
    assert np.all(np.isfinite(binned.gain_lo[multi])) and np.all(np.isnan(binned.gain_lo[~multi]))


@pytest.mark.parametrize("per_decade", [4.0, 8.0, 16.0], ids=["4/dec", "8/dec", "16/dec"])
def test_log_spaced_bins_partition_with_growing_width(per_decade):
    """Bins are contiguous, cover each point once, and are wider at high than at low frequency."""
    freq = ODD_HARMONICS / PERIOD_S
    bins = F.log_spaced_bins(freq, bins_per_decade=per_decade)
    flat = [i for b in bins for i in b]
    assert flat == list(range(freq.size))
    assert all(list(b) == list(range(b[0], b[-1] + 1)) for b in bins)
    widths = [len(b) for b in bins]
    # The lowest bin holds one point and the widest bin is in the upper half.  (The last bin
    # may be narrow: it is the part of a log interval that ends at the highest harmonic.)
    assert widths[0] == 1 and max(widths[: len(widths) // 2]) < max(widths)
    ratio = [freq[b[-1]] / freq[b[0]] for b in bins]
    assert max(ratio) <= 10 ** (1 / per_decade) + 1e-12  # each bin spans < one log step


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(period_s=20.005), "whole number of samples"),
        (dict(skip_cycles=4), "no whole cycle"),
        (dict(harmonics=[0, 1]), "harmonics"),
        (dict(bins=((0, 99),)), "bin indices"),
        (dict(confidence=1.5), "confidence"),
    ],
    ids=["fractional-period", "too-few-cycles", "harmonic-0", "bin-out-of-range", "confidence"],
)
def test_periodic_frf_rejects_bad_arguments(kwargs, message):
    x = prts_cycles(3)
    args = dict(sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS) | kwargs
    with pytest.raises(ValueError, match=message):
        F.periodic_frf(x, x, **args)


@pytest.mark.parametrize(
    "response, message",
    [(np.zeros(10), "one shape"), (np.full(6000, np.nan), "NaN"), (np.zeros((6000, 1)), r"\(n,\)")],
    ids=["length-mismatch", "nan", "2-d"],
)
def test_periodic_frf_rejects_bad_signals(response, message):
    with pytest.raises(ValueError, match=message):
        F.periodic_frf(prts_cycles(3), response, sample_rate_hz=RATE_HZ, period_s=PERIOD_S)


def test_frf_is_immutable():
    x = prts_cycles(2)
    est = F.periodic_frf(x, 2 * x, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS)
    with pytest.raises(ValueError):
        est.gain[0] = 0.0
    with pytest.raises(AttributeError):
        est.n_cycles = 5


@pytest.fixture
def noisy_frf() -> F.FRF:
    """FRF of the filter from 4 PRTS cycles with output noise, COMTEST bins."""
    rng = np.random.default_rng(7)
    x = prts_cycles(4)
    y = signal.lfilter(FILTER_B, FILTER_A, x) + 0.02 * rng.standard_normal(x.size)
    return F.periodic_frf(
        x, y, sample_rate_hz=RATE_HZ, period_s=PERIOD_S, harmonics=ODD_HARMONICS, bins=F.COMTEST_PRTS_BINS
    )


@pytest.mark.slow
def test_plot_bode_writes_png_atomically_and_refuses_overwrite(tmp_path, noisy_frf):
    f_model = np.geomspace(0.03, 3.0, 200)
    path = F.plot_bode(
        noisy_frf, tmp_path / "bode.png", predicted=(f_model, filter_response(f_model)), title="filter"
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["bode.png"]  # no temporary file left
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        F.plot_bode(noisy_frf, path)
    assert path.read_bytes() == before
    F.plot_bode(noisy_frf, path, overwrite=True)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_plot_bode_rejects_mismatched_prediction(tmp_path, noisy_frf):
    with pytest.raises(ValueError, match="predicted"):
        F.plot_bode(noisy_frf, tmp_path / "bode.png", predicted=(np.arange(3.0), np.ones(4)))
    assert not (tmp_path / "bode.png").exists()
