"""The dumbbell's hybrid C module: contacts, impacts, releases and the experiments of 7.1
in miniature (drop onto the plane, lift off with spinning wheels, touch down again), with
conservation and energy laws as the references, and its safe stops."""
import numpy as np
import pytest

from hapgen.runtime import dumbbell_hybrid as dh
from hapgen.derivations import dumbbell_identities as di

H = 1e-3        # s, the display's 1 kHz


def sim_(build_dir, **kw):
    return dh.Hybrid(build_dir=build_dir, rebuild=False, **kw)


def at_rest_on_plane(sim, spins=(0.0, 0.0), yaw=0.0, lift=0.0):
    p = sim.params
    rot = di.rz(yaw)
    return sim.state(pos=[0.0, 0.0, p["z_s"] + p["R"] + lift], rot=rot,
                     u=[0, 0, 0, 0, 0, 0, *spins])


ONE_WHEEL = ("sliding_w1", "sliding_w2", "rolling_w1", "rolling_w2")


@pytest.mark.parametrize("mode", dh.MODE_NAMES)
def test_each_mode_conserves_energy_and_keeps_its_constraints(build_dir, mode):
    """Every mode as a model of its own for 0.5 s (RK4, drift correction on): energy (and
    in free flight momentum) conserved, the touching wheels on the plane, the velocity
    constraints satisfied.  One-wheel contacts tip the axle over, through the near-vertical
    axle where the contact point runs round the rim (curvature ~ R / |cos beta|): they need
    a finer step than the display's 1 ms for the same accuracy (see `hapgen drift`)."""
    h = 1e-4 if mode in ONE_WHEEL else H
    d = dh.drift(mode, duration=0.5, h=h, correct_drift=True, build_dir=build_dir)
    assert d.energy < (1e-6 if mode in ONE_WHEEL else 1e-12), d
    if mode in ("free", "rigid", "locked"):
        assert d.momentum < 1e-12, d
    else:
        assert d.gap < 1e-12 and d.velocity < 1e-12, d


def test_energy_error_is_fourth_order_in_the_step(build_dir):
    """RK4: a 10x smaller step makes the energy error ~1e4 smaller (a one-wheel contact
    that swings the axle near vertical, the stiffest smooth case)."""
    e1 = dh.drift("sliding_w1", duration=0.5, h=2e-3, build_dir=build_dir).energy
    e2 = dh.drift("sliding_w1", duration=0.5, h=2e-4, build_dir=build_dir).energy
    assert e2 < e1 / 1000, (e1, e2)


def test_drop_onto_rolling_plane_sticks_and_conserves_angular_momentum(build_dir):
    """Dropped level with spinning wheels: a plastic, sticking impact at both wheels, then
    rolling; angular momentum about the contact line is conserved through the impact, and
    kinetic energy is lost, never gained."""
    sim = sim_(build_dir, params={"g": 9.81}, surface="rolling")
    p = sim.params
    s = at_rest_on_plane(sim, spins=(20.0, 20.0), lift=0.01)
    assert sim.settle(s).mode_name == "free"
    run = sim.run(s, H, 100)
    assert run.mode[-1] == "rolling_both" and run.impacts == 1
    assert run.impact_loss > 0
    # angular momentum about the contact line (x through the contact points), before and after
    i1w = p["m_w1"] * p["R"] ** 2 / 2 + p["m_w2"] * p["R"] ** 2 / 2
    m = p["m_D"] + p["m_w1"] + p["m_w2"]
    before = i1w * 20.0
    u = run.u[-1]
    after = i1w * u[6] - m * p["R"] * u[4]           # wheel spin plus translation along y
    assert after == pytest.approx(before, rel=1e-9)
    assert u[4] == pytest.approx(-p["R"] * u[6], rel=1e-12)     # rolling: v = -R w
    np.testing.assert_allclose(run.contact_force[-1][[2, 5]].sum(), m * 9.81, rtol=1e-12)


def test_energy_never_increases_through_random_impacts(build_dir):
    """No gravity, no load, random poses and speeds heading for the plane, both surfaces:
    T never increases across any step (the plane does no work, impacts only take)."""
    rng = np.random.default_rng(5)
    worst_gain, impacts = -np.inf, 0
    for surface in ("rolling", "frictionless"):
        sim = sim_(build_dir, params={"g": 0.0}, surface=surface)
        for _ in range(12):
            rot = di.random_rotation(rng)
            s = sim.state(pos=[0, 0, sim.params["z_s"] + 0.2], rot=rot,
                          u=[*rng.uniform(-3, 3, 3), *rng.uniform(-0.3, 0.3, 2),
                             -rng.uniform(0.5, 2.0), *rng.uniform(-30, 30, 2)])
            sim.settle(s)
            run = sim.run(s, H, 400)
            impacts += run.impacts
            worst_gain = max(worst_gain, float(np.max(np.diff(run.energy) / run.energy[0])))
    assert impacts >= 12
    assert worst_gain < 1e-9


def test_lift_off_keeps_the_spin_and_touch_down_accelerates_the_dumbbell(build_dir):
    """7.20-7.23: rolling, then lifted (the normal force would pull: release), the wheels
    keep spinning in flight, and on the next contact the dumbbell moves off by itself
    although the user's force has no horizontal component."""
    sim = sim_(build_dir, params={"g": 0.0}, surface="rolling")
    s = at_rest_on_plane(sim)
    sim.settle(s)
    assert s.contacts == 3
    def push(t, st):
        """Press and push forward (along y: the rolling direction), lift, stop the
        translation in flight with a backward push, press down again."""
        force = ((0.0, 8.0, -20.0) if t < 0.3 else (0.0, 0.0, 20.0) if t < 0.4
                 else (0.0, -8.0, 0.0) if t < 0.55 else (0.0, 0.0, -20.0))
        return force, (0.0, 0.0, 0.0)
    run = sim.run(s, H, 900, load=push)
    modes = run.mode
    assert modes[299] == "rolling_both" and "free" in modes[300:400]
    assert run.releases >= 1 and run.impacts >= 1
    i_flight = [i for i in range(400, 600) if modes[i] == "free"]
    spins = run.u[i_flight][:, 6:8]
    assert np.ptp(spins, axis=0).max() < 1e-12            # spin unchanged in free flight
    assert abs(spins[0, 0]) > 1.0
    # in flight the user stopped the translation (y-force back); at touch-down the spin
    # drives the dumbbell again with no horizontal force applied
    k = next(i for i in range(550, 900) if modes[i] == "rolling_both")
    v_before = run.u[k - 1][4]
    v_after = run.u[k][4]
    assert abs(v_after) > abs(v_before) + 0.01
    assert run.energy[k] <= run.energy[k - 1] + 1e-12


def test_tilted_touch_down_goes_through_one_wheel_to_both(build_dir):
    """Tilted 5 deg, falling under gravity onto the rolling plane: the low wheel touches
    first (rolling_w2), the dumbbell tips onto the other (rolling_both); T + V never
    increases."""
    sim = sim_(build_dir, params={"g": 9.81}, surface="rolling")
    p = sim.params
    rot = di.ry(np.radians(5.0))          # i_D tips down: W1 (at +L/2 i_D) is low
    s = sim.state(pos=[0, 0, p["z_s"] + p["R"] + 0.02], rot=rot, u=[0, 0, 0, 0, 0, 0, 5, 5])
    sim.settle(s)
    run = sim.run(s, H, 600)
    seen = [m for i, m in enumerate(run.mode) if m and (i == 0 or m != run.mode[i - 1])]
    assert seen[:3] == ["free", "rolling_w1", "rolling_both"], seen
    assert np.max(np.diff(run.energy)) < 1e-9 * abs(run.energy[0])


def test_grazing_contact_does_not_chatter(build_dir):
    """A wheel skimming the plane with no normal speed and no normal load: at most one
    event, no energy change."""
    sim = sim_(build_dir, params={"g": 0.0}, surface="rolling")
    s = at_rest_on_plane(sim, lift=1e-12)
    s.u[3] = 0.3                                   # moving along x, parallel to the plane
    sim.settle(s)
    run = sim.run(s, H, 300)
    assert run.impacts + run.releases <= 2
    assert np.abs(run.energy - run.energy[0]).max() < 1e-12


def test_repeated_bouncing_contacts(build_dir):
    """The user bangs the dumbbell on the plane 10 times (lift with +20 N for 50 ms, press
    with -80 N for 50 ms): every touch-down is an impact, every lift a release, no impact
    adds energy."""
    sim = sim_(build_dir, params={"g": 0.0}, surface="rolling")
    s = at_rest_on_plane(sim, spins=(3.0, -2.0))
    sim.settle(s)
    losses = []

    def load(t, st):
        return (0.0, 0.0, 20.0 if int(t / 0.05) % 2 == 0 else -80.0), (0.0, 0.0, 0.0)
    impacts = releases = 0
    for _ in range(1000):
        f, m = load(s.t, s)
        info = sim.step(s, f, m, H)
        impacts += info.impacts
        releases += info.releases
        if info.impacts:
            losses.append(info.impact_loss)
    assert impacts >= 9 and releases >= 9
    assert min(losses) >= -1e-12


def test_frictionless_plane_lets_the_dumbbell_slide(build_dir):
    sim = sim_(build_dir, params={"g": 9.81}, surface="frictionless")
    s = at_rest_on_plane(sim, spins=(20.0, 20.0))
    s.u[3] = 0.5
    assert sim.settle(s).mode_name == "sliding_both"
    run = sim.run(s, H, 200)
    # no tangential force: the slide and the spins go on unchanged
    assert np.abs(run.u[:, 3] - 0.5).max() < 1e-12
    assert np.abs(run.u[:, 6] - 20.0).max() < 1e-12
    assert np.abs(run.contact_force[1:, [0, 1, 3, 4]]).max() < 1e-9


# -- safe stops ----------------------------------------------------------------------------

def test_nan_force_stops_safely_and_leaves_the_state(build_dir):
    sim = sim_(build_dir, params={"g": 9.81})
    s = at_rest_on_plane(sim)
    sim.settle(s)
    before = (s.array("pos"), s.array("u"), s.t)
    with pytest.raises(dh.HybridError, match="not finite"):
        sim.step(s, (np.nan, 0.0, 0.0), (0.0, 0.0, 0.0), H)
    np.testing.assert_array_equal(s.array("pos"), before[0])
    np.testing.assert_array_equal(s.array("u"), before[1])
    assert s.t == before[2]


def test_nan_state_and_bad_step_are_refused(build_dir):
    sim = sim_(build_dir)
    s = at_rest_on_plane(sim, lift=0.1)
    with pytest.raises(dh.HybridError, match="not > 0"):
        sim.step(s, (0, 0, 0), (0, 0, 0), 0.0)
    s.u[2] = np.inf
    with pytest.raises(dh.HybridError, match="state is not finite"):
        sim.step(s, (0, 0, 0), (0, 0, 0), H)


def test_bad_configuration_names_the_field(build_dir):
    with pytest.raises(dh.HybridError, match="surface"):
        sim_(build_dir, wheels="rigid", surface="rolling")
    with pytest.raises(dh.HybridError, match="gap_tol"):
        sim_(build_dir, gap_tol=0.0)
    with pytest.raises(KeyError, match="m_wheel"):
        sim_(build_dir, params={"m_wheel": 1.0})


def test_model_errors_surface_with_their_message(build_dir):
    sim = sim_(build_dir, params={"m_D": -1.0}, surface="none")
    s = at_rest_on_plane(sim, lift=0.1)
    with pytest.raises(dh.HybridError, match="parameter m_D"):
        sim.step(s, (0, 0, 0), (0, 0, 0), H)


def test_small_masses_integrate_without_nan(build_dir):
    """7.1: small virtual masses give large accelerations; the model stays finite and
    conserves energy in free flight at the display rate (the instability the thesis saw
    is the sampled closed loop's, not the model's)."""
    sim = sim_(build_dir, params={"g": 0.0, "m_D": 1e-3, "m_w1": 1e-4, "m_w2": 1e-4,
                                  "r": 1e-3}, surface="none")
    s = sim.state(pos=[0, 0, 1], rot=di.random_rotation(np.random.default_rng(1)),
                  u=[1, 2, 3, 0.1, 0.2, 0.3, 50, -40])
    run = sim.run(s, H, 500)
    assert np.isfinite(run.u).all()
    assert np.abs(run.energy - run.energy[0]).max() < 1e-6 * run.energy[0]


@pytest.mark.parametrize("integrator, order", [("euler", 1), ("semi_implicit_euler", 1),
                                               ("midpoint", 2), ("rk4", 4)])
def test_integrators_converge_at_their_order(build_dir, integrator, order):
    """Free flight under a constant force and moment, tumbling with spinning wheels: the
    state error after 0.4 s against RK4 at 1e-5 s falls by 2^order when the step halves
    (the observed order within 0.3 of the method's)."""
    def final(h, integ):
        sim = sim_(build_dir, params={"g": 0.0}, surface="none", integrator=integ)
        s = sim.state(pos=[0, 0, 0.5], rot=di.rz(0.3) @ di.rx(0.4),
                      u=[1.0, -2.0, 0.7, 0.1, 0.2, -0.1, 5.0, -3.0])
        for _ in range(round(0.4 / h)):
            sim.step(s, (1.0, -0.5, 2.0), (0.02, 0.01, -0.03), h)
        return np.concatenate([s.array("pos"), s.array("quat"), s.array("u")])

    ref = final(1e-5, "rk4")
    hs = (4e-3, 2e-3) if order < 4 else (2e-2, 1e-2)
    e1, e2 = (np.abs(final(h, integrator) - ref).max() for h in hs)
    assert abs(np.log2(e1 / e2) - order) < 0.3, (e1, e2)


def test_unknown_integrator_is_refused_by_name(build_dir):
    with pytest.raises(ValueError, match="integrator must be one of"):
        sim_(build_dir, integrator="leapfrog")
