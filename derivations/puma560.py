"""The PUMA 560, the haptic display of the thesis, as a DH robot.

Kinematics and inertial parameters: standard DH table and link parameters of Corke's
Robotics Toolbox ``mdl_puma560`` (Armstrong, Khatib & Burdick 1986 as collected by Corke &
Armstrong-Helouvry 1994), read from ``puma560_params.toml``; armature G^2 Jm; friction:
the thesis APPENDIX law (joint side).  Two models are emitted: ``puma560`` with every
parameter in the struct, and ``puma560_folded`` with the numbers folded in.
"""
from __future__ import annotations

from hapgen.derivations import dh_robot, puma560_params

SOURCE = ("Zafer (2000), (3.1)-(3.5) and APPENDIX; parameters: Corke & Armstrong-Helouvry "
          "(1994), Robotics Toolbox mdl_puma560")


def robot() -> dh_robot.DHRobot:
    p = puma560_params.load()
    dh, links, fr = p["dh_standard"], p["links"], p["friction_thesis"]
    return dh_robot.DHRobot(
        name="puma560", convention="standard",
        alpha=tuple(dh["alpha"]), a=tuple(dh["a"]), d=tuple(dh["d"]), offset=(0.0,) * 6,
        mass=tuple(links["mass"]), com=tuple(tuple(r) for r in links["r"]),
        inertia=tuple(tuple(i) for i in links["inertia"]),
        armature=tuple(jm * g * g for jm, g in zip(links["Jm"], links["G"])),
        viscous_pos=tuple(fr["viscous_pos"]), viscous_neg=tuple(fr["viscous_neg"]),
        coulomb_pos=tuple(fr["coulomb_pos"]), coulomb_neg=tuple(fr["coulomb_neg"]),
        gravity=p["gravity"]["g"], friction_velocity=1e-3)


# The forward dynamics emitted: "ldl" (LDL^T of the composite-rigid-body H with the Newton-Euler
# bias) or "aba" (articulated bodies); the one `hapgen bench` measures faster (README figures).
FORWARD = "ldl"


def derive():
    return dh_robot.robot_spec(robot(), "puma560", "PUMA 560 kinematics and recursive dynamics "
                               "(parameters in the struct).", SOURCE, forward=FORWARD)


def derive_folded():
    return dh_robot.robot_spec(robot(), "puma560_folded", "PUMA 560 kinematics and recursive "
                               "dynamics with the parameter values folded in (g0 and v_s stay "
                               "in the struct).", SOURCE, folded=True, forward=FORWARD)
