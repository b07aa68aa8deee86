"""Inversion against the model library: round trip, variance, branches, ambiguity, builder."""

import threading

import numpy as np
import pytest

from ring_sensor_sim.model import RingParams, presets, stationary_speeds
from ring_sensor_estimator.core.flags import (BRANCH_SUBCRITICAL, BRANCH_SUPERCRITICAL,
                                              FLAG_AMBIGUOUS, FLAG_OUT_OF_RANGE, FLAG_TABLE_STALE)
from ring_sensor_estimator.core.inversion import (Prior, TableBuilder, TableSpec, build_table,
                                                  invert)

_TABLES = {}


def ring_table(name):
    if name not in _TABLES:
        ex = presets.get(name)
        # energy balance only (ode_points=0): the round trip compares with the model's
        # own energy-balance solver; the ODE correction is tested separately
        _TABLES[name] = build_table(TableSpec(kind='ring', voltage=ex.voltage,
                                              off_balance_mass=ex.off_balance_mass,
                                              eccentricity=ex.eccentricity, ode_points=0))
    return _TABLES[name]


def beam_table():
    if 'beam1' not in _TABLES:
        ex = presets.beam_experiment(1)
        _TABLES['beam1'] = build_table(TableSpec(kind='beam', voltage=ex.voltage,
                                                 off_balance_mass=ex.off_balance_mass,
                                                 eccentricity=ex.eccentricity, ode_points=0))
    return _TABLES['beam1']


def truth(cfg):
    """Stable stationary speeds and amplitudes from the model's single-configuration solver."""
    ss = stationary_speeds(cfg)
    return [(ss.speeds[j], ss.acceleration_amplitude[j]) for j in np.flatnonzero(ss.stable)]


@pytest.mark.parametrize('name', ['ring1', 'ring2', 'optimum'])
def test_ring_round_trip_within_one_grid_cell(name):
    ex = presets.get(name)
    table = ring_table(name)
    rng = np.random.default_rng(0)
    for nfl in rng.uniform(0.0, 1.0, 25):
        cfg = ex.configuration(nfl)
        (w, a), = truth(cfg)
        r = invert(table, w, 1e-6, a, 1e-6)
        tol = table.grid_spacing(cfg.stiffness)       # linear interpolation inside one cell
        if r.flags & FLAG_AMBIGUOUS:
            # ambiguity is allowed, but the truth must be one of the candidates
            assert min(abs(k - cfg.stiffness) for k, _, _ in r.candidates) <= tol
        else:
            assert r.stiffness == pytest.approx(cfg.stiffness, abs=tol), nfl
            expected_branch = (BRANCH_SUBCRITICAL if w < cfg.natural_frequency()
                               else BRANCH_SUPERCRITICAL)
            assert r.branch == expected_branch
            # damping follows the ring's skin damping at that stiffness
            assert r.damping == pytest.approx(cfg.damping, abs=0.02 * (17 - 1))
        assert r.predicted_amplitude == pytest.approx(a, rel=0.02) or r.flags & FLAG_AMBIGUOUS


def test_ring_round_trip_mostly_unambiguous_away_from_the_dip():
    ex = presets.ring_experiment(2)
    table = ring_table('ring2')
    ok = 0
    nfls = np.linspace(0.3, 1.0, 15)                   # well above the dip (near NFL 0.1)
    for nfl in nfls:
        cfg = ex.configuration(nfl)
        (w, a), = truth(cfg)
        r = invert(table, w, 1e-4, a, 1e-4)
        ok += not (r.flags & FLAG_AMBIGUOUS)
    assert ok == len(nfls)


def test_variance_is_the_local_slope_propagation():
    ex = presets.ring_experiment(2)
    table = ring_table('ring2')
    cfg = ex.configuration(0.6)
    (w, a), = truth(cfg)
    sd_w = 0.5
    c = table.curves[0]
    # the table's model tolerance adds in quadrature to the measurement's variance
    tol = np.interp(cfg.stiffness, c.stiffness, c.speed_tolerance) * w
    sd_tot = np.sqrt(sd_w ** 2 + tol ** 2)
    r0 = invert(table, w, sd_w ** 2, a, 0.01)
    r1 = invert(table, w + sd_tot, sd_w ** 2, a, 0.01)
    assert np.sqrt(r0.stiffness_variance) == pytest.approx(abs(r1.stiffness - r0.stiffness), rel=0.05)
    # a more precise measurement gives a proportionally smaller variance (model part fixed)
    r2 = invert(table, w, 0.0, a, 0.01)
    assert np.sqrt(r2.stiffness_variance) == pytest.approx(
        np.sqrt(r0.stiffness_variance) * tol / sd_tot, rel=0.05)
    # and the damping variance follows (dC/dK)^2 var_K
    dcdk = (RingParams().skin_damping(1.0) - RingParams().skin_damping(0.0)) / (
        RingParams().stiffness(1.0) - RingParams().stiffness(0.0))
    assert r0.damping_variance == pytest.approx(dcdk ** 2 * r0.stiffness_variance, rel=1e-3)


def _dip(table):
    c = table.curves[0]
    k, wmin = c.extrema[0]
    return c, k, wmin


def test_ambiguity_reported_near_the_dip_and_resolved_by_continuity():
    ex = presets.ring_experiment(2)
    table = ring_table('ring2')
    c, k, wmin = _dip(table)
    w = wmin * 1.03                                   # 3 % above the minimum: two preimages
    # amplitude between the two sides' predictions: the measurement cannot tell
    cands = invert(table, w, 0.01).candidates
    assert len(cands) == 2
    ks = sorted(kk for kk, _, _ in cands)
    a_lo = c.amplitude[np.searchsorted(c.stiffness, ks[0])]
    a_hi = c.amplitude[np.searchsorted(c.stiffness, ks[1])]
    r = invert(table, w, 0.01, 0.5 * (a_lo + a_hi), 0.01)
    assert r.flags & FLAG_AMBIGUOUS
    # continuity with a previous estimate on the stiff side selects the subcritical one
    prior_sub = Prior(stiffness=ks[1] + 50.0, variance=25.0, time=0.0, curve=0,
                      piece=int(c.piece[np.searchsorted(c.stiffness, ks[1])]), speed=w * 1.01)
    r_sub = invert(table, w, 0.01, 0.5 * (a_lo + a_hi), 0.01, prior=prior_sub, time_now=0.05)
    assert not (r_sub.flags & FLAG_AMBIGUOUS)
    assert r_sub.stiffness == pytest.approx(ks[1], abs=1.0)
    # the branch label follows the natural frequency sqrt(K / (M + m)) at the solution
    M = ex.ring.system_mass + ex.off_balance_mass
    wn = np.sqrt(r_sub.stiffness / M)
    assert r_sub.natural_frequency == pytest.approx(wn, rel=1e-3)
    assert r_sub.branch == (BRANCH_SUBCRITICAL if w < wn else BRANCH_SUPERCRITICAL)
    prior_sup = Prior(stiffness=ks[0] - 20.0, variance=25.0, time=0.0, curve=0,
                      piece=int(c.piece[np.searchsorted(c.stiffness, ks[0]) - 1]), speed=w * 1.01)
    r_sup = invert(table, w, 0.01, 0.5 * (a_lo + a_hi), 0.01, prior=prior_sup, time_now=0.05)
    assert r_sup.stiffness == pytest.approx(ks[0], abs=1.0)
    assert not (r_sup.flags & FLAG_AMBIGUOUS)


def test_amplitude_disambiguates_when_sides_differ():
    table = ring_table('ring2')
    c, k, wmin = _dip(table)
    w = wmin * 1.25
    cands = sorted(kk for kk, _, _ in invert(table, w, 0.01).candidates)
    assert len(cands) == 2
    for kk in cands:
        a = c.amplitude[np.searchsorted(c.stiffness, kk)]
        r = invert(table, w, 0.01, a, 1e-4)
        assert r.stiffness == pytest.approx(kk, abs=1.0)


def test_speed_just_below_the_minimum_gives_the_dip_flagged_ambiguous():
    table = ring_table('ring2')
    c, k, wmin = _dip(table)
    r = invert(table, wmin - 0.1, 0.2 ** 2)
    assert r.flags & FLAG_AMBIGUOUS
    assert r.stiffness == pytest.approx(c.stiffness[k], abs=2 * table.grid_spacing(c.stiffness[k]))
    assert np.sqrt(r.stiffness_variance) > 5 * table.grid_spacing(c.stiffness[k])


def test_out_of_range_speed():
    table = ring_table('ring2')
    lo, hi = table.speed_range
    r = invert(table, hi * 1.2, 1.0)
    assert r.flags & FLAG_OUT_OF_RANGE
    r = invert(table, lo * 0.5, 1.0)
    assert r.flags & FLAG_OUT_OF_RANGE


def test_beam_bistable_branches_both_invert():
    ex = presets.beam_experiment(1)
    table = beam_table()
    assert len(table.curves) == 2                     # low-speed and high-speed branches
    for K in (1500.0, 2500.0):
        cfg = ex.configuration(K)
        roots = truth(cfg)
        assert len(roots) == 2
        for w, a in roots:
            r = invert(table, w, 1e-6, a, 1e-6)
            tol = table.grid_spacing(K)
            assert min(abs(kk - K) for kk, _, _ in r.candidates) <= tol
            if not r.flags & FLAG_AMBIGUOUS:
                assert r.stiffness == pytest.approx(K, abs=tol)


def test_table_builder_never_blocks_and_flags_stale():
    gate = threading.Event()
    started = threading.Event()

    def slow_builder(spec):
        started.set()
        assert gate.wait(10.0)
        return build_table(spec)

    tb = TableBuilder(builder=slow_builder)
    spec = TableSpec(kind='ring', n_points=201, ode_points=0)
    tb.request(spec)                                  # returns although the build is blocked
    assert started.wait(5.0)
    assert tb.stale and tb.flags() == FLAG_TABLE_STALE and tb.table is None
    gate.set()
    assert tb.wait(30.0)
    assert not tb.stale and tb.flags() == 0 and tb.table.spec == spec
    old = tb.table
    gate.clear()
    started.clear()
    spec2 = TableSpec(kind='ring', voltage=1.0, n_points=201, ode_points=0)
    tb.request(spec2)
    assert started.wait(5.0)
    assert tb.stale and tb.table is old               # old table stays usable meanwhile
    gate.set()
    assert tb.wait(30.0) and tb.table.spec == spec2
    tb.close()


def test_table_builder_reports_errors():
    def bad(spec):
        raise ValueError('voltage: boom')

    tb = TableBuilder(builder=bad)
    tb.request(TableSpec(n_points=64))
    assert not tb.wait(10.0)
    assert isinstance(tb.error, ValueError) and tb.stale
    tb.close()


def test_bad_spec_rejected():
    with pytest.raises(ValueError, match='kind'):
        TableSpec(kind='finger').validate()
    with pytest.raises(ValueError, match='n_points'):
        TableSpec(n_points=3).validate()


def test_ode_refined_table_matches_the_simulator_within_its_tolerance():
    """The refined table's speed at stiffnesses between its ODE points agrees with a
    spin-up from rest of the model's Eq. 9 integrator within the table's own stated
    relative tolerance (which the inversion puts into the variance)."""
    from ring_sensor_sim.model import Simulator
    ex = presets.ring_experiment(2)
    spec = TableSpec(kind='ring', voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                     eccentricity=ex.eccentricity, ode_points=41)
    table = build_table(spec)
    assert table.refined
    c = table.curves[0]
    eb = ring_table('ring2').curves[0]
    improved = 0
    for nfl in (0.03, 0.05, 0.12, 0.37, 0.81):
        cfg = ex.configuration(nfl)
        sim = Simulator(cfg, sample_rate=5000.0)
        sim.advance(10000)
        o = sim.advance(4000)                          # 0.8 s = two beat periods
        w_ode = (o.angle[-1] - o.angle[0]) / (o.t[-1] - o.t[0])
        w_tab = np.interp(cfg.stiffness, c.stiffness, c.speed)
        tol = np.interp(cfg.stiffness, c.stiffness, c.speed_tolerance)
        assert abs(w_tab / w_ode - 1) <= 3 * tol, nfl
        w_eb = np.interp(cfg.stiffness, eb.stiffness, eb.speed)
        improved += abs(w_tab - w_ode) < abs(w_eb - w_ode)
    assert improved >= 4


def test_two_stage_builder_serves_energy_balance_first_then_refined():
    tb = TableBuilder()
    tb.request(TableSpec(kind='ring', ode_points=21))
    assert tb.wait(60.0)                 # the energy-balance table, quickly
    assert tb.wait(120.0, refined=True) and tb.refined and not tb.stale
    tb.close()


def test_table_builder_in_a_separate_process_gives_the_same_table():
    spec = TableSpec(kind='ring', n_points=201, ode_points=11)
    tb = TableBuilder(use_process=True)
    tb.request(spec)
    assert tb.wait(180.0, refined=True) and tb.refined and not tb.stale
    local = build_table(spec)
    np.testing.assert_allclose(tb.table.curves[0].speed, local.curves[0].speed, rtol=1e-12)
    tb.close()
