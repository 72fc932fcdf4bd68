"""The workspace of a six-joint robot: a box of joint angles and bounds on the joint rates.

The region over which :mod:`hapgen.derivations.reduction` bounds the terms of a model and
claims its accuracy: made round a scene's start pose within its joint limits, as the hull
of a logged trajectory, or given.  Angles in rad, rates in rad/s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NJ = 6                        # joints
DEFAULT_HALF_WIDTH = 0.6      # rad, round the scene's q0
DEFAULT_QD_MAX = 1.0          # rad/s


@dataclass(frozen=True)
class Workspace:
    """A box of joint angles, lo_i <= q_i <= hi_i (rad), and joint-rate bounds
    |qd_i| <= qd_max_i (rad/s)."""
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    qd_max: tuple[float, ...]
    label: str = ""

    def __post_init__(self):
        for name in ("lo", "hi", "qd_max"):
            v = getattr(self, name)
            if len(v) != NJ:
                raise ValueError(f"workspace {name}: expected {NJ} values, got {len(v)}")
        for i in range(NJ):
            if not self.lo[i] <= self.hi[i]:
                raise ValueError(f"workspace: joint {i + 1} has lo {self.lo[i]} > hi "
                                 f"{self.hi[i]}")
            if not self.qd_max[i] >= 0:
                raise ValueError(f"workspace: qd_max[{i}] must be >= 0")

    @classmethod
    def around(cls, q0, half_width=DEFAULT_HALF_WIDTH, lower=None, upper=None,
               qd_max=DEFAULT_QD_MAX, label: str = "") -> "Workspace":
        """q0 +- half_width (a number or one per joint), clipped to [lower, upper]."""
        hw = np.broadcast_to(np.asarray(half_width, float), (NJ,))
        q0 = np.asarray(q0, float)
        lo, hi = q0 - hw, q0 + hw
        if lower is not None:
            lo = np.maximum(lo, np.asarray(lower, float))
        if upper is not None:
            hi = np.minimum(hi, np.asarray(upper, float))
        qd = np.broadcast_to(np.asarray(qd_max, float), (NJ,))
        return cls(tuple(map(float, lo)), tuple(map(float, hi)), tuple(map(float, qd)),
                   label)

    @classmethod
    def from_scene(cls, scene, half_width=DEFAULT_HALF_WIDTH,
                   qd_max=DEFAULT_QD_MAX) -> "Workspace":
        """The scene's robot.q0 +- half_width clipped to its joint limits.  ``scene``: a
        :class:`hapgen.runtime.scene.Scene` or its flat config (a dict with robot.q0,
        robot.joint_lower and robot.joint_upper); a scene file is read by
        :func:`hapgen.runtime.studies.pruning.scene_workspace`."""
        cfg = scene if isinstance(scene, dict) else getattr(scene, "config", None)
        if not isinstance(cfg, dict):
            raise TypeError("Workspace.from_scene: expected a Scene or a scene's flat config "
                            f"(dict), got {type(scene).__name__}; read a scene file with "
                            "hapgen.runtime.studies.pruning.scene_workspace")
        name = getattr(scene, "name", None) or cfg.get("name", "scene")
        return cls.around(cfg["robot.q0"], half_width, cfg["robot.joint_lower"],
                          cfg["robot.joint_upper"], qd_max,
                          f"{name}: q0 +- {format_number(half_width)} rad clipped to the joint "
                          f"limits, |qd| <= {format_number(qd_max)} rad/s")

    @classmethod
    def from_trajectory(cls, q_log, qd_log, margin: float = 0.05, qd_margin: float = 0.1,
                        label: str = "") -> "Workspace":
        """The smallest box holding a logged trajectory, widened by ``margin`` rad and the
        rate bounds by ``qd_margin`` rad/s (the box a scene's own runs need)."""
        q, qd = np.atleast_2d(q_log), np.atleast_2d(qd_log)
        return cls(tuple(map(float, q.min(0) - margin)), tuple(map(float, q.max(0) + margin)),
                   tuple(map(float, np.abs(qd).max(0) + qd_margin)),
                   label or f"trajectory hull + {margin:g} rad, |qd| + {qd_margin:g} rad/s")

    def sample(self, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
        """n uniform random points (q, qd) in the box, arrays (n, 6)."""
        q = rng.uniform(self.lo, self.hi, (n, NJ))
        qd = rng.uniform(-np.asarray(self.qd_max), self.qd_max, (n, NJ))
        return q, qd

    def corners(self, with_qd: bool) -> tuple[np.ndarray, np.ndarray]:
        """Every corner of the q box (64), times every corner of the qd box (64) if
        ``with_qd`` (else qd = 0)."""
        bits = (np.arange(2 ** NJ)[:, None] >> np.arange(NJ)) & 1
        qc = np.where(bits, self.hi, self.lo)
        if not with_qd:
            return qc, np.zeros_like(qc)
        qdc = np.where(bits, self.qd_max, -np.asarray(self.qd_max))
        return np.repeat(qc, len(qdc), 0), np.tile(qdc, (len(qc), 1))

    def contains(self, q, qd=None, slack: float = 0.0) -> np.ndarray:
        q = np.atleast_2d(q)
        ok = np.all((q >= np.asarray(self.lo) - slack) & (q <= np.asarray(self.hi) + slack), 1)
        if qd is not None:
            ok &= np.all(np.abs(np.atleast_2d(qd)) <= np.asarray(self.qd_max) + slack, 1)
        return ok

    def to_dict(self) -> dict:
        return {"lo": list(self.lo), "hi": list(self.hi), "qd_max": list(self.qd_max),
                "label": self.label}

    @classmethod
    def from_dict(cls, d: dict) -> "Workspace":
        return cls(tuple(d["lo"]), tuple(d["hi"]), tuple(d["qd_max"]), d.get("label", ""))


def format_number(v) -> str:
    a = np.asarray(v, float)
    return f"{float(a):g}" if a.ndim == 0 else "[" + ", ".join(f"{x:g}" for x in a) + "]"
