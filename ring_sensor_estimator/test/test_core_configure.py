"""Finding 7 (source following): applying a configuration with identical values (the
node re-applies its source's parameters at the startup sync and on parameter events)
must not rebuild the model table nor reset the estimator's state (continuity prior with
its branch, sliding window); a real change must."""

import numpy as np
import pytest

from ring_sensor_sim.model import Simulator, presets
from ring_sensor_sim.sensor import SensorConfig, SensorModel
from ring_sensor_estimator.core.estimator import EstimatorSettings, StiffnessEstimator
from ring_sensor_estimator.core.flags import FLAG_TABLE_STALE
from ring_sensor_estimator.core.inversion import TableBuilder, build_table
from ring_sensor_estimator.core.window import Chunk

FS, CHUNK = 10_000.0, 500


class CountingBuild:
    def __init__(self):
        self.specs = []

    def __call__(self, spec):
        self.specs.append(spec)
        return build_table(spec, refine=False)


def stream(ex, nfl, seconds, settle=1.5):
    sim = Simulator(ex.configuration(nfl), sample_rate=FS)
    sim.advance(int(settle * FS))
    sm = SensorModel(SensorConfig(axes='x', vibration_axis='x'), sample_rate=FS)
    first = int(settle * FS)
    for k in range(int(seconds * FS) // CHUNK):
        r = sm.measure_accel(sim.advance(CHUNK).acceleration)
        yield Chunk(first, FS, r.x, r.saturated_count, first / FS, k, r.range)
        first += CHUNK


@pytest.fixture
def running():
    ex = presets.ring_experiment(1)
    build = CountingBuild()
    est = StiffnessEstimator(EstimatorSettings(voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                                               eccentricity=ex.eccentricity, ode_points=0),
                             builder=TableBuilder(builder=build), defer_table=True)
    # the node's startup sync: the source's (identical) values arrive, the table is released
    est.configure(est.settings.replace())
    assert est.builder.wait(60.0)
    chunks = stream(ex, 0.8, 2.0)          # stiff side of ring #1's dip (K ~ 4000 N/m)
    out = []
    for _ in range(20):
        out += est.push(next(chunks))
    assert out[-1].valid and est._prior is not None
    yield est, build, chunks
    est.close()


def test_same_values_keep_table_prior_and_window(running):
    est, build, chunks = running
    builds, prior, window, table = len(build.specs), est._prior, est._window, est.builder.table
    # a parameter event / startup sync re-applying the very same configuration, as new objects
    s = est.settings
    est.configure(EstimatorSettings(**{f: getattr(s, f) for f in s.__dataclass_fields__}))
    est.configure(est.settings.replace(voltage=float(s.voltage)))
    assert not est.builder.stale
    assert est.builder.wait(5.0)
    assert len(build.specs) == builds, 'identical values rebuilt the table'
    assert est.builder.table is table
    assert est._prior is prior, 'identical values reset the continuity prior (branch history)'
    assert est._window is window, 'identical values restarted the window'
    out = []
    for _ in range(4):
        out += est.push(next(chunks))
    assert out and all(e.valid and not e.flags & FLAG_TABLE_STALE for e in out)
    assert est._prior is not None and np.isfinite(est._prior.stiffness)


def test_a_real_change_rebuilds_and_drops_the_prior(running):
    """The contrast (so the test above can tell): a new voltage is a new table."""
    est, build, _ = running
    builds = len(build.specs)
    est.configure(est.settings.replace(voltage=0.8))
    assert est._prior is None
    assert est.builder.wait(60.0)
    assert len(build.specs) == builds + 1 and build.specs[-1].voltage == pytest.approx(0.8)


def test_prior_carried_onto_a_new_table_by_branch_not_index():
    """A table replaced for the same configuration (the ODE-refined one landing mid-grip)
    may number its curves/pieces differently: the continuity prior keeps its branch."""
    import dataclasses
    from ring_sensor_estimator.core.estimator import _remap_prior
    from ring_sensor_estimator.core.inversion import Prior, refine_table
    ex = presets.ring_experiment(1)
    spec = EstimatorSettings(voltage=ex.voltage, off_balance_mass=ex.off_balance_mass,
                             eccentricity=ex.eccentricity, ode_points=9).table_spec()
    t0 = build_table(spec, refine=False)
    c = t0.curves[0]
    assert len(c.extrema) >= 1                      # ring #1 has its speed dip
    K = ex.ring.stiffness(0.8)                      # stiff side, beyond the dip
    i = int(np.searchsorted(c.stiffness, K))
    w = float(np.interp(K, c.stiffness, c.speed))
    prior = Prior(K, 100.0, 1.0, 0, int(c.piece[i - 1]), w, 0.0)
    t1 = refine_table(t0)
    # the new table lists a far-away decoy curve first: index 0 is no longer this branch
    decoy = dataclasses.replace(t1.curves[0], speed=t1.curves[0].speed + 1000.0)
    t2 = dataclasses.replace(t1, curves=[decoy] + list(t1.curves))
    p = _remap_prior(prior, t2)
    c1 = t2.curves[1]
    assert p.curve == 1
    assert p.piece == int(c1.piece[int(np.searchsorted(c1.stiffness, K)) - 1])
    assert (p.stiffness, p.variance, p.time, p.speed) == (prior.stiffness, prior.variance,
                                                         prior.time, prior.speed)
