"""Device clock -> ROS time mapping: converges to the minimum latency, follows crystal
drift, never goes backwards, and re-anchors on a device restart with a visible gap."""

import numpy as np

from ring_sensor_daq.timing import Timeline

RATE, N = 5000.0, 50
PERIOD = N / RATE


def run(tl, chunks, t0=1000.0, min_lat=0.004, jitter=0.003, ppm=0.0, first_delay=0.0,
        start_index=0, seed=0):
    rng = np.random.default_rng(seed)
    out, truth = [], []
    for k in range(chunks):
        idx = start_index + k * N
        true_first = t0 + idx / RATE * (1 + ppm * 1e-6)     # host time of the first sample
        true_last_end = t0 + (idx + N) / RATE * (1 + ppm * 1e-6)
        host = true_last_end + min_lat + rng.exponential(jitter)
        if k == 0:
            host += first_delay
        out.append(tl.map(idx, N, RATE, host))
        truth.append(true_first)
    return out, np.array(truth)


def stamps(out):
    return np.array([m.stamp for m in out])


def test_converges_to_minimum_latency_and_is_monotonic():
    tl = Timeline()
    out, truth = run(tl, 400, first_delay=0.2)
    s = stamps(out)
    assert np.all(np.diff(s) > 0)
    err = s - truth
    # the first stamp carries the 0.2 s delay; slewing at <= 1 ms per chunk removes it
    assert err[0] > 0.19
    # after 250 chunks the error is the minimum latency plus the smallest jitter seen
    assert np.all(np.abs(err[250:] - 0.004) < 0.002)
    # consecutive stamps agree with the sample clock to within the slew step
    assert np.max(np.abs(np.diff(s) - PERIOD)) <= 1e-3 + 1e-9
    assert [m.index for m in out] == [k * N for k in range(400)]
    assert not any(m.reanchored for m in out[1:])


def test_follows_crystal_drift():
    for ppm in (-100.0, 100.0):
        tl = Timeline()
        out, truth = run(tl, 3000, ppm=ppm, seed=1)        # 30 s of data
        err = stamps(out) - truth
        # without tracking the error would grow to 30 s * 100 ppm = 3 ms (plus latency)
        assert np.all(np.abs(err[100:] - 0.004) < 0.0025), ppm


def test_device_restart_reanchors_with_gap_and_never_goes_back():
    tl = Timeline()
    a, _ = run(tl, 100)                                  # 1 s of data
    last = a[-1]
    # device re-plugged 1.5 s later with counters back at 0
    b, _ = run(tl, 50, t0=1000.0 + 1.0 + 1.5, start_index=0)
    assert b[0].reanchored and tl.anchors == 1
    assert b[0].stamp > last.stamp + PERIOD
    assert b[0].index > last.index + N
    # the index gap is the elapsed time at the sample rate (1.5 s, within latency jitter)
    assert abs(b[0].gap / RATE - 1.5) < 0.02
    assert b[0].index == last.index + N + b[0].gap
    idx = [m.index for m in a + b]
    assert all(j > i for i, j in zip(idx, idx[1:]))
    assert np.all(np.diff(stamps(a + b)) > 0)


def test_dropped_frames_show_as_index_gap_without_reanchor():
    tl = Timeline()
    m1 = tl.map(0, N, RATE, 10.0)
    m2 = tl.map(3 * N, N, RATE, 10.0 + 3 * PERIOD)     # two frames lost in transport
    assert not m2.reanchored and m2.gap == 2 * N and m2.index == 3 * N
    assert abs((m2.stamp - m1.stamp) - 3 * PERIOD) < 1e-9


def test_resume_after_a_pause_keeps_the_index_and_catches_the_stamps_up():
    """A replay held for 2 s while inactive lost nothing: the index continues without a
    gap, the stamps jump to the present (not 2 s behind), never backwards."""
    tl = Timeline()
    before, _ = run(tl, 20, jitter=0.0)
    tl.resume()
    pause = 2.0
    after, truth = run(tl, 20, t0=1000.0 + pause, start_index=20 * N, jitter=0.0)
    assert after[0].index == before[-1].index + N and after[0].gap == 0
    assert not after[0].reanchored and all(m.gap == 0 for m in after)
    s = stamps(before + after)
    assert np.all(np.diff(s) > 0)
    # true first-sample times of the resumed stream, plus the 4 ms minimum latency
    np.testing.assert_allclose(stamps(after) - truth, 0.004, atol=1e-6)
    # without resume() the stamps would lag the present by the pause (slew 200 ppm)
    tl2 = Timeline()
    run(tl2, 20, jitter=0.0)
    lag, truth2 = run(tl2, 5, t0=1000.0 + pause, start_index=20 * N, jitter=0.0)
    assert np.all(truth2 - stamps(lag) > 0.9 * pause)
