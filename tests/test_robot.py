"""The DH-robot models (PUMA 560, parameters in the struct and folded in, and a second
robot) against an independent numeric recursive Newton-Euler (tests/reference_robot.py),
finite differences of the forward kinematics, and energy conservation."""
import subprocess

import numpy as np
import pytest

import reference_robot as ref
from hapgen.codegen import c_backend, handle
from hapgen.codegen.evaluate import CEvaluator, SympyEvaluator
from hapgen.derivations import dh_robot, puma560, puma560_params, robot_identities, identities


def puma_reference() -> ref.Robot:
    p = puma560_params.load()
    dh, links = p["dh_standard"], p["links"]
    inertia = np.array([puma560_params.inertia_matrix(i, p) for i in range(6)])
    return ref.Robot(convention="standard", a=np.array(dh["a"]), d=np.array(dh["d"]),
                     alpha=np.array(dh["alpha"]), offset=np.zeros(6), mass=np.array(links["mass"]),
                     com=np.array(links["r"]), inertia=inertia,
                     armature=np.array(links["Jm"]) * np.array(links["G"]) ** 2,
                     gravity=np.array([0.0, 0.0, -p["gravity"]["g"]]))


@pytest.fixture(scope="module", params=["puma560", "puma560_folded"])
def puma(request, build_dir):
    return handle.load(request.param, build_dir, rebuild=False)


def _states(n, seed=5):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6),
               rng.uniform(-20, 20, 6))


def test_inverse_dynamics_matches_newton_euler(puma):
    robot = puma_reference()
    f = puma.call("friction", np.zeros(6))[0]
    assert np.all(f == 0)
    worst = 0.0
    for q, qd, qdd, F in _states(300):
        tau = puma.call("inverse_dynamics", q, qd, qdd, F)[0]
        fric = puma.call("friction", qd)[0]
        # reference_robot's f_ext is the wrench the environment exerts on the flange = -F_r
        expected = ref.rnea(robot, q, qd, qdd, f_ext=-F) + fric
        worst = max(worst, np.abs(tau - expected).max() / np.abs(expected).max())
    assert worst <= 1e-10, f"{worst:.2e}"


def test_mass_matrix_gravity_and_kinematics_match_the_reference(puma):
    robot = puma_reference()
    for q, qd, _, _ in _states(100, seed=6):
        h = puma.call("inertia", q)[0]
        assert np.abs(h - ref.mass_matrix(robot, q)).max() <= 1e-12 * np.abs(h).max()
        g = puma.call("gravity", q)[0]
        assert np.abs(g - ref.gravity_torque(robot, q)).max() <= 1e-10 * np.abs(g).max()
        assert np.abs(puma.call("fkine", q)[0] - ref.fkine(robot, q)).max() <= 1e-13
        assert np.abs(puma.call("jacobian", q)[0] - ref.jacobian_tool(robot, q)).max() <= 1e-13
        assert np.abs(puma.call("jacobian_base", q)[0] - ref.jacobian_base(robot, q)).max() <= 1e-13
        ke = 0.5 * qd @ h @ qd
        assert abs(ke - ref.kinetic_energy(robot, q, qd)) <= 1e-12 * ke


def test_jacobian_matches_differences_of_fkine(puma):
    """J_r against five-point central differences of the compiled forward kinematics."""
    worst = 0.0
    for q, _, _, _ in _states(100, seed=7):
        t = puma.call("fkine", q)[0]
        jr = puma.call("jacobian", q)[0]
        h = 1e-3
        for i in range(6):
            e = np.zeros(6)
            e[i] = h

            def fk(x):
                return puma.call("fkine", x)[0]
            dt = (-fk(q + 2 * e) + 8 * fk(q + e) - 8 * fk(q - e) + fk(q - 2 * e)) / (12 * h)
            v = t[:3, :3].T @ dt[:3, 3]
            w_skew = t[:3, :3].T @ dt[:3, :3]
            w = np.array([w_skew[2, 1], w_skew[0, 2], w_skew[1, 0]])
            worst = max(worst, np.abs(np.concatenate([v, w]) - jr[:, i]).max())
    assert worst <= 1e-10, f"{worst:.2e}"


def test_identities_hold(puma):
    results = identities.check_model(puma.spec.name, puma.spec, evaluator=puma, n_points=300)
    failed = [f"{r.identity}: {r.residual:.2e}" for r in results if not r.passed]
    assert not failed


def test_smallest_eigenvalue_of_h_is_positive(puma):
    rng = np.random.default_rng(8)
    lam = min(np.linalg.eigvalsh(puma.call("inertia", rng.uniform(-np.pi, np.pi, 6))[0]).min()
              for _ in range(2000))
    assert lam > 0.1   # the wrist armature alone is ~0.19 kg m^2


def test_power_balance_along_a_simulated_trajectory(build_dir):
    """d/dt (1/2 qd^T H qd + P) = qd^T (tau - f - J_r^T F_r), integrated with RK4."""
    puma = handle.load("puma560", build_dir, rebuild=False)
    q, qd = np.array([0.1, -0.5, 0.3, 0.2, -0.4, 0.1]), np.array([0.5, -0.3, 0.8, -1.0, 0.6, 2.0])
    F = np.array([5.0, -3.0, 2.0, 0.1, -0.2, 0.05])

    def tau(t):
        return np.array([3.0, 20.0, 5.0, 0.5, 0.2, 0.1]) * np.sin([2 * t, 3 * t, t, 5 * t, 4 * t, 7 * t])

    def rhs(t, x):
        return np.concatenate([x[6:], puma.call("forward_dynamics", x[:6], x[6:], tau(t), F)[0]])

    def energy(x):
        h = puma.call("inertia", x[:6])[0]
        return 0.5 * x[6:] @ h @ x[6:] + puma.call("potential_energy", x[:6])[0][0]

    def power(t, x):
        jr = puma.call("jacobian", x[:6])[0]
        return x[6:] @ (tau(t) - puma.call("friction", x[6:])[0] - jr.T @ F)

    x, t, dt, work = np.concatenate([q, qd]), 0.0, 2e-4, 0.0
    e0 = energy(x)
    for _ in range(1500):
        k1 = rhs(t, x)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = rhs(t + dt, x + dt * k3)
        # Simpson's rule for the work, with the RK4 midpoint states
        work += dt / 6 * (power(t, x) + 2 * power(t + dt / 2, x + dt / 2 * k1)
                          + 2 * power(t + dt / 2, x + dt / 2 * k2) + power(t + dt, x + dt * k3))
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    assert abs(energy(x) - e0 - work) <= 1e-6 * max(1.0, abs(work))


def test_friction_is_continuous_and_matches_the_appendix_away_from_zero(puma):
    p = puma560_params.load()["friction_thesis"]
    assert np.all(puma.call("friction", np.zeros(6))[0] == 0)
    up = puma.call("friction", np.full(6, 0.1))[0]
    down = puma.call("friction", np.full(6, -0.1))[0]
    assert np.allclose(up, 0.1 * np.array(p["viscous_pos"]) + np.array(p["coulomb_pos"]), atol=1e-12)
    assert np.allclose(down, -0.1 * np.array(p["viscous_neg"]) + np.array(p["coulomb_neg"]), atol=1e-12)
    # no jump at zero: |f(delta)| <= (B + Tc / v_s) delta, so the plant's RHS is Lipschitz
    v_s = next(q.default for q in puma.spec.params if q.name == "v_s")
    bound = (np.array(p["viscous_pos"]) + np.array(p["coulomb_pos"]) / v_s) * 1e-9
    assert np.all(np.abs(puma.call("friction", np.full(6, 1e-9))[0]) <= bound * (1 + 1e-9))


# -- a second robot, derived by the same code ------------------------------------------

ELBOW = dh_robot.DHRobot(
    name="elbow3", convention="modified", alpha=(0.0, -np.pi / 2, 0.0), a=(0.0, 0.05, 0.4),
    d=(0.3, 0.0, 0.02), offset=(0.0, -0.3, 0.0), mass=(3.0, 2.0, 1.5),
    com=((0.0, 0.0, -0.1), (0.2, 0.0, 0.01), (0.15, 0.02, 0.0)),
    inertia=((0.02, 0.02, 0.01, 0.001, 0.0, 0.0), (0.01, 0.03, 0.03, 0.0, 0.002, 0.0),
             (0.005, 0.02, 0.02, 0.0, 0.0, 0.001)),
    armature=(0.1, 0.1, 0.05), viscous_pos=(1.0, 1.0, 0.5), viscous_neg=(1.0, 1.2, 0.5),
    coulomb_pos=(2.0, 2.0, 1.0), coulomb_neg=(-2.0, -1.5, -1.0))


@pytest.fixture(scope="module")
def elbow(tmp_path_factory):
    """The second robot's spec rendered to C and compiled, like the PUMA's."""
    spec = dh_robot.robot_spec(ELBOW, "elbow3", "3-DOF elbow arm, modified DH", "test")
    tmp = tmp_path_factory.mktemp("elbow")
    for name, text in c_backend.render(spec, spec.hash(), "elbow3.spec.json").items():
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_text(text)
    lib = tmp / "libelbow3.so"
    subprocess.run(["cc", "-O1", "-shared", "-fPIC", "-o", str(lib), str(tmp / "elbow3.c"), "-lm"],
                   check=True)
    return CEvaluator(spec, lib)


def test_second_robot_matches_newton_euler(elbow):
    robot = ref.Robot(convention="modified", a=np.array(ELBOW.a), d=np.array(ELBOW.d),
                      alpha=np.array(ELBOW.alpha), offset=np.array(ELBOW.offset),
                      mass=np.array(ELBOW.mass), com=np.array(ELBOW.com),
                      inertia=np.array([[[i[0], i[3], i[5]], [i[3], i[1], i[4]], [i[5], i[4], i[2]]]
                                        for i in ELBOW.inertia]),
                      armature=np.array(ELBOW.armature), gravity=np.array([0, 0, -9.81]))
    rng = np.random.default_rng(9)
    for _ in range(200):
        q, qd, qdd, F = (rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3),
                         rng.uniform(-10, 10, 6))
        tau = elbow.call("inverse_dynamics", q, qd, qdd, F)[0]
        expected = ref.rnea(robot, q, qd, qdd, f_ext=-F) + elbow.call("friction", qd)[0]
        assert np.abs(tau - expected).max() <= 1e-10 * np.abs(expected).max()


def test_second_robot_identities(elbow):
    samples = robot_identities.samples(200, n=3)
    results = identities.run_numeric(robot_identities.IDENTITIES, elbow, samples)
    failed = [f"{r.identity}: {r.residual:.2e}" for r in results if not r.passed]
    assert not failed


@pytest.mark.parametrize("function", ["fkine", "jacobian", "inertia", "gravity", "coriolis_vector",
                                      "inverse_dynamics"])
def test_puma_c_agrees_with_50_digit_reference(build_dir, function):
    """The compiled C against the spec evaluated by mpmath at 50 digits."""
    from hapgen.codegen.evaluate import ReferenceEvaluator
    puma = handle.load("puma560", build_dir, rebuild=False)
    ref50 = ReferenceEvaluator(puma.spec, digits=50)
    n_in = len(puma.spec.function(function).inputs)
    for q, qd, qdd, F in list(_states(2, seed=10)):
        args = [q, qd, qdd, F][:n_in] if function != "coriolis_vector" else [q, qd]
        got = puma.call(function, *args)[0]
        expected = ref50.call(function, *args)[0]
        assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()


def test_symbolic_robot_proofs_pass_and_fail_for_a_wrong_christoffel():
    assert all(r.passed for r in robot_identities.symbolic())

    def wrong(dh, qd):            # C = Hdot: then Hdot - 2C = -Hdot, not skew
        return sum((d * w for d, w in zip(dh, qd)), 0 * dh[0])
    failed = {r.identity for r in robot_identities.symbolic(wrong) if not r.passed}
    assert "Hdot - 2C skew for any symmetric H(q) (3 joints)" in failed
    assert "planar 2R: H = textbook closed form" not in failed
