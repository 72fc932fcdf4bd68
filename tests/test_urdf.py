"""URDF robots (derivations/urdf_robot.py, urdf_model.py): the generated UR5 and Panda
against Pinocchio loading the very same URDF, their derivatives against Pinocchio's
analytical derivatives and central differences, the PUMA 560 written as a URDF against its
DH model, a chain with prismatic joints and odd axes against Pinocchio, and the errors on
bad URDF.

Error: normwise, max|y - y_ref| / max(max|y_ref|, 1e-300), the worst over the states.
"""
import re
from pathlib import Path

import numpy as np
import pytest

from hapgen.codegen import cli, handle
from hapgen.codegen.bench import urdf_peers
from hapgen.codegen.evaluate import SympyEvaluator
from hapgen.codegen.paths import GENERATED
from hapgen.derivations import puma560, urdf_model, urdf_robot

import urdf_text

pin = pytest.importorskip("pinocchio")

N_STATES = 1000
BOUND = 1e-12          # relative, normwise: round-off of a few thousand operations
FD_BOUND = 1e-6        # against central differences (step 1e-6: truncation ~1e-10, noise)
MODELS = [m for m in ("ur5", "ur5_folded", "panda", "panda_folded")
          if (GENERATED / m / f"{m}.spec.json").exists()]
FUNCTIONS = ["fkine", "jacobian", "jacobian_base", "inertia", "gravity", "coriolis_vector",
             "inverse_dynamics", "forward_dynamics", "inverse_dynamics_derivatives",
             "forward_dynamics_derivatives"]


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def states(n, seed, dof):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield {"q": rng.uniform(-np.pi, np.pi, dof), "qd": rng.uniform(-2, 2, dof),
               "qdd": rng.uniform(-5, 5, dof), "tau": rng.uniform(-20, 20, dof),
               "F_r": rng.uniform(-20, 20, 6)}


def chain_of(model):
    entry = urdf_model.registry()[model.removesuffix("_folded")]
    return entry["urdf"], urdf_robot.load(entry["urdf"], entry["tip"])


def worst(ours, ref, functions, n_states, seed, dof):
    out = {}
    for x in states(n_states, seed, dof):
        for f in functions:
            args = [x[a.name] for a in ours.spec.function(f).inputs]
            for k, (a, b) in enumerate(zip(ours.call(f, *args), ref.call(f, *args))):
                out[f, k] = max(out.get((f, k), 0.0), rel_err(a, b))
    return out


@pytest.fixture(scope="module")
def built():
    targets = [t for m in MODELS for t in (f"hapgen_{m}", f"hapgen_{m}_casadi")]
    return handle.build(targets=targets) if targets else None


@pytest.mark.parametrize("model", MODELS)
def test_generated_code_matches_pinocchio(model, built):
    """Our C at 1000 states against Pinocchio from the same URDF (placement rotations
    snapped as the derivation snaps them, see test_snapping_is_recorded_and_bounded):
    kinematics, dynamics and the derivatives, with friction and the flange wrench."""
    urdf, uc = chain_of(model)
    ours = handle.load(model, built, rebuild=False)
    w = worst(ours, urdf_peers.PinocchioURDF(urdf, uc), FUNCTIONS, N_STATES, 16, uc.n)
    bad = {k: v for k, v in w.items() if not v <= BOUND}
    assert not bad, f"{model}: worst relative errors above {BOUND}: {bad}"


@pytest.mark.parametrize("model", MODELS)
def test_casadi_backend_matches_pinocchio(model, built):
    """The CasADi Functions emitted from the same spec, at 100 states."""
    urdf, uc = chain_of(model)
    casadi = [ev for ev in handle.evaluators(model, built, rebuild=False)
              if ev.name.startswith("CasADi")][0]
    w = worst(casadi, urdf_peers.PinocchioURDF(urdf, uc), FUNCTIONS, 100, 17, uc.n)
    assert max(w.values()) <= BOUND, w


@pytest.mark.parametrize("base", ["ur5", "panda"])
def test_unsnapped_derivation_matches_unmodified_pinocchio(base):
    """Without snapping, the derivation is the URDF's floats exactly as Pinocchio reads
    them: then it matches the unmodified Pinocchio model to round-off."""
    urdf, _ = chain_of(base)
    uc = urdf_robot.load(urdf, urdf_model.registry()[base]["tip"], snap=0)
    assert uc.snapped == []
    ev = SympyEvaluator(urdf_model.spec(uc, base, "unsnapped", "test", derivatives=False))
    w = worst(ev, urdf_peers.PinocchioURDF(urdf, uc, snap=False), FUNCTIONS[:8], 200, 18, uc.n)
    assert max(w.values()) <= BOUND, w


def test_snapping_is_recorded_and_bounded(built):
    """The UR5's rpy 1.57079632679 are pi/2 - 4.9e-12: snapped, recorded in the spec, and
    the generated code differs from the unmodified Pinocchio by the snap's effect only."""
    urdf, uc = chain_of("ur5")
    assert any("shoulder_lift_joint" in s and "4.9e-12" in s for s in uc.snapped)
    assert "shoulder_lift_joint" in handle.spec("ur5").doc
    ours = handle.load("ur5", built, rebuild=False)
    w = worst(ours, urdf_peers.PinocchioURDF(urdf, uc, snap=False), FUNCTIONS, 100, 19, uc.n)
    assert 1e-12 < max(w.values()) <= 1e-9, w


def test_urdf_copies_are_those_of_example_robot_data():
    from hapgen.codegen.bench.peers_bench import cmeel_prefix
    share = cmeel_prefix()
    robots = None if share is None else share / "share" / "example-robot-data" / "robots"
    if robots is None or not robots.exists():
        pytest.skip("example-robot-data is not installed")
    for model, rel in (("ur5", "ur_description/urdf/ur5_robot.urdf"),
                       ("panda", "panda_description/urdf/panda.urdf")):
        assert chain_of(model)[0].read_bytes() == (robots / rel).read_bytes(), model


def _central(f, x, h=1e-6):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)


@pytest.mark.parametrize("model", MODELS)
def test_derivatives_against_central_differences(model, built):
    """The generated derivatives against central differences of the generated inverse
    and forward dynamics (20 states; qd kept away from 0, where friction has its kink)."""
    ours = handle.load(model, built, rebuild=False)
    n = ours.spec.function("inertia").inputs[0].size
    for x in states(20, 20, n):
        q, qd, qdd, tau, f_r = x["q"], x["qd"] + np.sign(x["qd"]) * 0.1, x["qdd"], x["tau"], x["F_r"]
        dq, dqd = ours.call("inverse_dynamics_derivatives", q, qd, qdd, f_r)
        ref_q = _central(lambda v: ours.call("inverse_dynamics", v, qd, qdd, f_r)[0], q)
        ref_qd = _central(lambda v: ours.call("inverse_dynamics", q, v, qdd, f_r)[0], qd)
        fq, fqd, finv = ours.call("forward_dynamics_derivatives", q, qd, tau, f_r)
        ref_fq = _central(lambda v: ours.call("forward_dynamics", v, qd, tau, f_r)[0], q)
        ref_fqd = _central(lambda v: ours.call("forward_dynamics", q, v, tau, f_r)[0], qd)
        ref_ft = _central(lambda v: ours.call("forward_dynamics", q, qd, v, f_r)[0], tau)
        for a, b in ((dq, ref_q), (dqd, ref_qd), (fq, ref_fq), (fqd, ref_fqd), (finv, ref_ft)):
            assert rel_err(a, b) <= FD_BOUND
        h = ours.call("inertia", q)[0]
        assert rel_err(finv @ h, np.eye(n)) <= BOUND


def test_puma_urdf_matches_the_dh_model(tmp_path):
    """The PUMA 560 written as a URDF from its DH table (rotor links, fixed DH joints) and
    read back equals the DH model (its committed spec) to round-off; the URDF has no
    armature and no friction, which are added from the DH parameters."""
    dh = puma560.robot()
    path = tmp_path / "puma560.urdf"
    path.write_text(urdf_text.dh_standard(dh))
    uc = urdf_robot.load(path)
    assert uc.tip == "link6" and len(uc.merged) == 6
    ours = SympyEvaluator(urdf_model.spec(uc, "puma_urdf", "test", "test", derivatives=False))
    ref = SympyEvaluator(handle.spec("puma560"))
    ja = np.array(dh.armature)
    from hapgen.codegen.bench.peers import friction
    worst_ = {}
    for x in states(200, 21, 6):
        q, qd, qdd, f_r = x["q"], x["qd"], x["qdd"], x["F_r"]
        pairs = {f: (ours.call(f, q)[0], ref.call(f, q)[0])
                 for f in ("fkine", "jacobian", "jacobian_base", "gravity", "potential_energy")}
        pairs["inertia"] = (ours.call("inertia", q)[0] + np.diag(ja), ref.call("inertia", q)[0])
        pairs["coriolis_vector"] = (ours.call("coriolis_vector", q, qd)[0],
                                    ref.call("coriolis_vector", q, qd)[0])
        pairs["jacobian_dot_qd"] = (ours.call("jacobian_dot_qd", q, qd)[0],
                                    ref.call("jacobian_dot_qd", q, qd)[0])
        pairs["inverse_dynamics"] = (ours.call("inverse_dynamics", q, qd, qdd, f_r)[0]
                                     + ja * qdd + friction(dh, qd),
                                     ref.call("inverse_dynamics", q, qd, qdd, f_r)[0])
        for f, (a, b) in pairs.items():
            worst_[f] = max(worst_.get(f, 0.0), rel_err(a, b))
    assert max(worst_.values()) <= BOUND, worst_


def test_mixed_chain_matches_pinocchio(tmp_path):
    """Revolute, prismatic and continuous joints, axes -x, y and (1, -1, 1)/sqrt 3,
    arbitrary rpy, a merged link, inertial rpy, a locked finger, friction from <dynamics>:
    the derivation (sympy) against Pinocchio from the same file, derivatives included."""
    path = tmp_path / "mixed.urdf"
    path.write_text(urdf_text.mixed_chain())
    uc = urdf_robot.load(path, "tool")
    assert uc.kinds == ["revolute", "prismatic", "revolute"] and uc.locked == ["slide"]
    assert any("l2b" in m for m in uc.merged)
    ev = SympyEvaluator(urdf_model.spec(uc, "mixed", "test", "test"))
    w = worst(ev, urdf_peers.PinocchioURDF(path, uc), FUNCTIONS, 200, 22, uc.n)
    assert max(w.values()) <= BOUND, w


# -- bad URDF: a clear error naming the element --------------------------------------

GOOD = [urdf_text.link(f"l{i}", urdf_text.inertial(1.0, (0.1, 0, 0))) for i in range(3)]


def _two(kind1="revolute", links=None, extra=()):
    links = GOOD if links is None else links
    return urdf_text.robot("bad", [*links, urdf_text.joint("j1", kind1, "l0", "l1"),
                                   urdf_text.joint("j2", "revolute", "l1", "l2"), *extra])


BAD = {
    "loop": (_two(extra=[urdf_text.joint("j3", "revolute", "l2", "l1")]), r"link 'l1'.*loop"),
    "floating base": (_two("floating"), r"joint 'j1'.*floating"),
    "planar": (_two("planar"), r"joint 'j1'.*planar"),
    "unsupported": (_two("screw"), r"joint 'j1'.*unsupported joint type 'screw'"),
    "missing inertia": (_two(links=[GOOD[0], urdf_text.link("l1"), GOOD[2]]),
                        r"joint 'j1' moves links \['l1'\].*<inertial>"),
    "not positive definite": (_two(links=[GOOD[0], urdf_text.link("l1", urdf_text.inertial(
        1.0, six=(0.01, 0.01, 0.03, 0.02, 0, 0))), GOOD[2]]),
        r"link 'l1' <inertial>.*not positive semi-definite"),
    "negative mass": (_two(links=[GOOD[0], urdf_text.link("l1", urdf_text.inertial(-1.0)),
                                  GOOD[2]]), r"link 'l1' <inertial>: mass -1.0"),
    "undefined link": (_two(extra=[urdf_text.joint("j3", "fixed", "l2", "nowhere")]),
                       r"joint 'j3': link 'nowhere' is not defined"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdf_is_a_clear_error(case, tmp_path):
    text, pattern = BAD[case]
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(urdf_robot.URDFError, match=pattern):
        urdf_robot.load(path)


def test_tip_errors(tmp_path):
    path = tmp_path / "fork.urdf"
    links = GOOD + [urdf_text.link("l3", urdf_text.inertial(1.0, (0.1, 0, 0)))]
    path.write_text(urdf_text.robot("fork", [*links, urdf_text.joint("j1", "revolute", "l0", "l1"),
                                             urdf_text.joint("j2", "revolute", "l1", "l2"),
                                             urdf_text.joint("j3", "revolute", "l1", "l3")]))
    with pytest.raises(urdf_robot.URDFError, match=r"several chains.*--tip"):
        urdf_robot.load(path)
    assert urdf_robot.load(path, "l3").joint_names == ["j1", "j3"]
    with pytest.raises(urdf_robot.URDFError, match=r"tip link 'l9' is not defined"):
        urdf_robot.load(path, "l9")


def test_add_model_command(tmp_path, monkeypatch, capsys):
    """`hapgen add-model` copies the URDF and enters it in the registry; a bad URDF is
    refused (exit 2) with the element named and nothing registered."""
    monkeypatch.setattr(urdf_model, "REGISTRY", tmp_path / "urdf_models.toml")
    monkeypatch.setattr(urdf_model, "URDF_DIR", tmp_path / "urdf")
    good = tmp_path / "arm.urdf"
    good.write_text(_two())
    assert cli.main(["add-model", "arm", "--urdf", str(good)]) == 0
    entry = urdf_model.registry()["arm"]
    assert entry["tip"] == "l2" and entry["folded"]
    assert (tmp_path / "urdf" / "arm.urdf").read_text() == good.read_text()
    bad = tmp_path / "bad.urdf"
    bad.write_text(_two("floating"))
    assert cli.main(["add-model", "bad", "--urdf", str(bad)]) == 2
    assert re.search(r"joint 'j1'.*floating", capsys.readouterr().err)
    assert "bad" not in urdf_model.registry()
    assert Path(urdf_model.REGISTRY).read_text().count("[arm]") == 1


def test_puma_derivatives_option_matches_pinocchio():
    """``robot_spec(..., derivatives=True)`` (off for the emitted PUMA: enabling it adds
    functions, so every generated PUMA file changes) against Pinocchio's analytical
    derivatives of the PUMA model of codegen/bench/peers.py, armature and friction included."""
    from hapgen.codegen.bench import peers
    from hapgen.derivations import dh_robot
    dh = puma560.robot()
    ev = SympyEvaluator(dh_robot.robot_spec(dh, "puma560_d", "test", "test", derivatives=True))
    model = peers.pinocchio_model(dh)
    data = model.createData()
    worst_ = 0.0
    for x in states(100, 23, 6):
        q, qd, qdd, tau = x["q"], x["qd"], x["qdd"], x["tau"]
        dq, dqd = ev.call("inverse_dynamics_derivatives", q, qd, qdd, np.zeros(6))
        pin.computeRNEADerivatives(model, data, q, qd, qdd)
        df = urdf_peers.friction_derivative(dh, qd)
        worst_ = max(worst_, rel_err(dq, data.dtau_dq), rel_err(dqd, data.dtau_dv + df))
        fq, fqd, finv = ev.call("forward_dynamics_derivatives", q, qd, tau, np.zeros(6))
        pin.computeABADerivatives(model, data, q, qd, tau - peers.friction(dh, qd))
        minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        worst_ = max(worst_, rel_err(fq, data.ddq_dq), rel_err(fqd, data.ddq_dv - minv @ df),
                     rel_err(finv, minv))
    assert worst_ <= BOUND
