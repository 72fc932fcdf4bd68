"""The generated robot dynamics against independent peers (codegen/bench/peers.py): Pinocchio,
and CasADi SX implementations of RNEA / CRBA / ABA; the Pinocchio model builder itself
against the sympy derivation of small standard- and modified-DH robots; and identities
between the generated functions (H from inverse dynamics, forward after inverse dynamics).

Error: normwise, max|y - y_ref| / max(max|y_ref|, 1e-300), the worst over the states.
"""
import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.codegen.bench import peers, peers_bench
from hapgen.derivations import dh_robot, puma560

pin = pytest.importorskip("pinocchio")

N_STATES = 1000
BOUND = 1e-12          # relative, normwise: round-off of a few hundred operations
MODELS = ["puma560", "puma560_folded"]


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def states(n, seed, dof=6):
    """q in [-pi, pi] rad, qd in [-2, 2] rad/s, qdd in [-5, 5] rad/s^2, tau in [-20, 20]
    N m, F_r in [-20, 20] (N, N m), as tests/test_robot.py and the bench report."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield {"q": rng.uniform(-np.pi, np.pi, dof), "qd": rng.uniform(-2, 2, dof),
               "qdd": rng.uniform(-5, 5, dof), "tau": rng.uniform(-20, 20, dof),
               "F_r": rng.uniform(-20, 20, 6)}


INPUTS = {**peers.FUNCTIONS, "jacobian": ("q",), "fkine": ("q",)}


@pytest.fixture(scope="module")
def pinocchio_puma():
    return peers.PinocchioPeer(puma560.robot())


@pytest.fixture(scope="module", params=MODELS)
def generated(request, build_dir):
    return handle.load(request.param, build_dir, rebuild=False)


def worst_against(peer_call, ref_call, functions, n, seed, dof=6):
    worst = dict.fromkeys(functions, 0.0)
    for x in states(n, seed, dof):
        for f in functions:
            args = [x[k] for k in INPUTS[f]]
            worst[f] = max(worst[f], rel_err(peer_call(f, *args)[0], ref_call(f, *args)[0]))
    return worst


def test_generated_code_matches_pinocchio(generated, pinocchio_puma):
    """Our C (whatever form it is generated in) against Pinocchio plus the project's
    friction and J_r^T F_r, at 1000 seeded states, for every function Pinocchio computes."""
    worst = worst_against(generated.call, pinocchio_puma.call, list(INPUTS), N_STATES, 11)
    bad = {f: f"{w:.1e}" for f, w in worst.items() if not w <= BOUND}
    assert not bad, f"{generated.spec.name}: relative error above {BOUND:g}: {bad}"


@pytest.mark.parametrize("model", MODELS)
def test_casadi_sx_peers_match_pinocchio(model, pinocchio_puma):
    """The SX RNEA / CRBA / ABA with the parameters of the model's struct symbolic (for
    puma560_folded only g0 and v_s; the rest folded in) against Pinocchio."""
    sx = peers.CasadiPeer(puma560.robot(), model, peers_bench.struct_names(model))
    worst = worst_against(sx.call, pinocchio_puma.call, list(peers.FUNCTIONS), N_STATES, 12)
    bad = {f: f"{w:.1e}" for f, w in worst.items() if not w <= BOUND}
    assert not bad, f"SX peer of {model}: {bad}"


def test_all_symbolic_peer_matches_pinocchio(pinocchio_puma):
    """Every parameter of dh_robot.params symbolic (nothing folded, not even zeros)."""
    sx = peers.CasadiPeer(puma560.robot(), "puma560")
    worst = worst_against(sx.call, pinocchio_puma.call, list(peers.FUNCTIONS), 200, 15)
    assert max(worst.values()) <= BOUND, worst


def test_symbolic_peer_follows_its_parameter_vector(pinocchio_puma):
    """The symbolic peer really reads p (in dh_robot.params order): a changed mass of
    link 3, armature of joint 2 and g0 against a Pinocchio model built with them."""
    import dataclasses
    robot = puma560.robot()
    changed = dataclasses.replace(robot, mass=robot.mass[:2] + (7.5,) + robot.mass[3:],
                                  armature=robot.armature[:1] + (2.0,) + robot.armature[2:],
                                  gravity=3.7)
    sx = peers.CasadiPeer(robot, "puma560")
    names = [p.name for p in dh_robot.params(robot)]
    sx.p[names.index("m_3")], sx.p[names.index("Ja_2")], sx.p[names.index("g0")] = 7.5, 2.0, 3.7
    ref = peers.PinocchioPeer(changed)
    worst = worst_against(sx.call, ref.call, list(peers.FUNCTIONS), 50, 13)
    assert max(worst.values()) <= BOUND, worst
    # and the change is visible: the unchanged Pinocchio model disagrees
    moved = worst_against(sx.call, pinocchio_puma.call, ["inertia", "gravity"], 5, 13)
    assert min(moved.values()) > 1e-3, moved


def test_emitted_c_of_the_peers_matches_casadi(tmp_path):
    """CasADi's C of the folded peer, compiled with the bench flags, equals the SX
    Functions (the VM) it was generated from."""
    robot = puma560.robot()
    fns = peers.casadi_functions(robot, "puma560_folded", peers.FOLDED)
    lib, _ = peers_bench.build_sx_peer("puma560_folded", tmp_path)
    vm = peers.CasadiPeer(robot, "puma560_folded", peers.FOLDED)
    c = peers.CasadiPeer(robot, "puma560_folded", peers.FOLDED, library=lib)
    worst = worst_against(c.call, vm.call, list(fns), 50, 14)
    assert max(worst.values()) <= 1e-15, worst
    assert all(peers.arithmetic_ops(f) > 50 for f in fns.values())


# -- the Pinocchio builder against the sympy derivation of small robots -----------------

def random_robot(convention: str, n: int, seed: int) -> dh_robot.DHRobot:
    """A revolute robot with random lengths, twists (multiples of pi/2 and others),
    joint offsets, masses (kg), COMs (m), positive definite inertias (kg m^2) and
    friction."""
    rng = np.random.default_rng(seed)
    alphas = rng.choice([0.0, np.pi / 2, -np.pi / 2, np.pi, 0.7, -1.3], n)
    inertia = []
    for _ in range(n):
        a = rng.uniform(-0.1, 0.1, (3, 3))
        m = a @ a.T + 0.01 * np.eye(3)
        inertia.append((m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[1, 2], m[0, 2]))
    return dh_robot.DHRobot(
        name=f"random_{convention}", convention=convention, alpha=tuple(alphas),
        a=tuple(rng.uniform(-0.4, 0.4, n)), d=tuple(rng.uniform(-0.3, 0.3, n)),
        offset=tuple(rng.uniform(-1, 1, n)), mass=tuple(rng.uniform(0.5, 4, n)),
        com=tuple(tuple(rng.uniform(-0.15, 0.15, 3)) for _ in range(n)),
        inertia=tuple(inertia), armature=tuple(rng.uniform(0, 0.5, n)),
        viscous_pos=tuple(rng.uniform(0, 2, n)), viscous_neg=tuple(rng.uniform(0, 2, n)),
        coulomb_pos=tuple(rng.uniform(0, 1, n)), coulomb_neg=tuple(-rng.uniform(0, 1, n)),
        gravity=9.81)


def sympy_functions(robot):
    """H, g, 0_nT and J_r of ``robot`` from derivations/dh_robot.py, lambdified with the
    parameter values substituted."""
    import sympy as sp
    q = sp.symbols(f"q1:{robot.n + 1}", real=True)
    values = {p.symbol: p.default for p in dh_robot.params(robot)}
    kin = dh_robot.kinematics(robot, q)
    t = kin.R.row_join(kin.p).col_join(sp.Matrix([[0, 0, 0, 1]]))
    exprs = {"inertia": dh_robot.mass_matrix(robot, q),
             "gravity": dh_robot.gravity_vector(robot, q), "fkine": t, "jacobian": kin.Jr}
    fns = {k: sp.lambdify([q], e.xreplace(values), "numpy") for k, e in exprs.items()}

    def call(f, q_value):
        out = np.array(fns[f](q_value), float)
        return [out.reshape(-1) if f == "gravity" else out]
    return call


@pytest.mark.parametrize("convention,n,seed", [("modified", 4, 21), ("standard", 3, 22),
                                               ("modified", 3, 23)])
def test_pinocchio_builder_matches_the_derivation(convention, n, seed):
    """pinocchio_model of a random robot (joint offsets, arbitrary twists) against a direct
    evaluation of dh_robot's sympy H, g, 0_nT and J_r; and the SX peer on the same robot."""
    robot = random_robot(convention, n, seed)
    derived = sympy_functions(robot)
    model = peers.PinocchioPeer(robot)
    worst = worst_against(model.call, derived, ["inertia", "gravity", "fkine", "jacobian"],
                          200, seed, n)
    assert max(worst.values()) <= BOUND, f"{convention} DH, {n} joints: {worst}"
    sx = peers.CasadiPeer(robot, robot.name)
    worst = worst_against(sx.call, model.call, list(peers.FUNCTIONS), 200, seed + 1, n)
    assert max(worst.values()) <= BOUND, f"SX peer, {convention} DH, {n} joints: {worst}"


def test_modified_convention_is_not_the_standard_one():
    """The builder really distinguishes the two conventions (same table, other H)."""
    import dataclasses
    robot = random_robot("modified", 3, 31)
    other = peers.PinocchioPeer(dataclasses.replace(robot, convention="standard"))
    same = peers.PinocchioPeer(robot)
    q = np.array([0.3, -0.7, 1.1])
    assert rel_err(other.call("inertia", q)[0], same.call("inertia", q)[0]) > 1e-3


# -- identities on the generated code ------------------------------------------------------

def test_columns_of_h_are_differences_of_inverse_dynamics(generated):
    """H e_j = ID(q, qd, e_j, F_r) - ID(q, qd, 0, F_r): friction, gravity, C qd and
    J_r^T F_r cancel, since they do not depend on qdd."""
    worst = 0.0
    for x in states(200, 41):
        q, qd, f_r = x["q"], x["qd"], x["F_r"]
        base = generated.call("inverse_dynamics", q, qd, np.zeros(6), f_r)[0]
        cols = [generated.call("inverse_dynamics", q, qd, e, f_r)[0] - base for e in np.eye(6)]
        worst = max(worst, rel_err(np.array(cols).T, generated.call("inertia", q)[0]))
    assert worst <= BOUND, f"{worst:.1e}"


def test_forward_dynamics_inverts_inverse_dynamics(generated):
    worst = 0.0
    for x in states(N_STATES, 42):
        tau = generated.call("inverse_dynamics", x["q"], x["qd"], x["qdd"], x["F_r"])[0]
        qdd = generated.call("forward_dynamics", x["q"], x["qd"], tau, x["F_r"])[0]
        worst = max(worst, rel_err(qdd, x["qdd"]))
    assert worst <= BOUND, f"{worst:.1e}"


# -- robustness of the bench integration ---------------------------------------------------

def test_missing_pinocchio_cpp_is_a_reason_not_a_crash(monkeypatch, tmp_path):
    monkeypatch.setattr(peers_bench, "cmeel_prefix", lambda: None)
    exe, reason = peers_bench.build_pinocchio(tmp_path)
    assert exe is None and "pin wheel" in reason
    monkeypatch.setattr(peers_bench, "cmeel_prefix", lambda: tmp_path)
    exe, reason = peers_bench.build_pinocchio(tmp_path)
    assert exe is None and "headers" in reason


def test_model_file_holds_the_pinocchio_model():
    """The numbers pinocchio_bench.cpp reads are those of pinocchio_model (placements,
    inertias in joint frames, armature, gravity)."""
    robot = puma560.robot()
    model = peers.pinocchio_model(robot)
    nums = np.array(peers_bench.model_file_text(robot).split(), float)
    assert int(nums[0]) == robot.n
    per = 9 + 3 + 1 + 3 + 6 + 1 + 4
    for i in range(robot.n):
        row = nums[1 + i * per: 1 + (i + 1) * per]
        placement, inertia = model.jointPlacements[i + 1], model.inertias[i + 1]
        assert np.allclose(row[:9].reshape(3, 3), placement.rotation, atol=0, rtol=0)
        assert np.allclose(row[9:12], placement.translation, atol=1e-15)
        assert row[12] == inertia.mass and row[22] == model.armature[i]
        assert np.allclose(row[13:16], inertia.lever, atol=1e-15)
    assert nums[-2] == -model.gravity.linear[2] and nums[-1] == robot.friction_velocity


def test_unknown_function_names_the_expected_ones(pinocchio_puma):
    with pytest.raises(KeyError, match="inverse_dynamics"):
        pinocchio_puma.call("inverse_dynamic", np.zeros(6))
    with pytest.raises(KeyError, match="puma560"):
        peers_bench.robot_of("torus")


def test_report_rows_without_pinocchio_cpp(monkeypatch, build_dir, pinocchio_puma):
    """The report's peer rows when the C++ build is impossible: the SX peer is timed and
    checked, Pinocchio C++ is a row that says why, and the peers table shows it."""
    monkeypatch.setattr(peers_bench, "build_pinocchio", lambda out: (None, "no compiler"))
    pe = peers_bench.Peers("puma560", build_dir, log=lambda *a: None)
    spec = handle.spec("puma560")
    pts = [[x["q"]] for x in states(3, 51)]
    refs = [pinocchio_puma.call("gravity", *x) for x in pts]
    sx, pin_row = pe.rows(spec.function("gravity"), pts, refs, 0, reps=10)
    assert sx["backend"] == peers_bench.SX_BACKEND and sx["worst_rel_err"] <= BOUND
    assert 0 < sx["ns_median"] < 1e6 and 0 < sx["ours_ns_same_run"] < 1e6 and sx["ops"] > 50
    assert pin_row["note"] == "not built: no compiler" and np.isnan(pin_row["ns_median"])
    table = peers_bench.peers_table([sx, pin_row], "puma560")
    assert "| gravity |" in table and "not built: no compiler" in table
