"""The closest-point map against a brute-force nearest-point search, including the
hard cases, and its refusal where the nearest point is not unique."""
import numpy as np
import pytest

from hapgen.codegen.evaluate import DomainError

P = {"L1": 0.20, "L2": 0.08, "x_C": 0.1, "y_C": -0.2, "z_C": 0.3}


def torus_points(theta1, theta2, p):
    """E(theta) typed in from the geometry (ring of radius L1 about the y axis through C,
    tube of radius L2), independent of the generated code."""
    ring = p["L1"] + p["L2"] * np.cos(theta2)
    return np.stack([p["x_C"] + np.sin(theta1) * ring,
                     p["y_C"] - p["L2"] * np.sin(theta2) + 0 * theta1,
                     p["z_C"] + np.cos(theta1) * ring], axis=-1)


def brute_force_nearest(x, p, grid=360, rounds=14):
    """Distance from x to the torus by a dense grid search refined by zooming."""
    lo = np.array([-np.pi, -np.pi])
    width = np.array([2 * np.pi, 2 * np.pi])
    best = None
    for _ in range(rounds):
        t1 = lo[0] + width[0] * np.arange(grid) / grid
        t2 = lo[1] + width[1] * np.arange(grid) / grid
        T1, T2 = np.meshgrid(t1, t2, indexing="ij")
        d = np.linalg.norm(torus_points(T1, T2, p) - x, axis=-1)
        i, j = np.unravel_index(np.argmin(d), d.shape)
        best = (d[i, j], np.array([T1[i, j], T2[i, j]]))
        width = width * 8 / grid
        lo = best[1] - width / 2
        grid = 64
    return best


def distance_via_c(c_torus, x, p):
    theta = c_torus.call("closest_point", x, params=p)[0]
    return np.linalg.norm(torus_points(theta[0], theta[1], p) - x), theta


def hard_points(p):
    c = np.array([p["x_C"], p["y_C"], p["z_C"]])
    L1, L2 = p["L1"], p["L2"]
    pts = {
        "near the axis (1e-6 m)": c + [1e-6, 0.05, 0.0],
        "near the axis, below": c + [0.0, -0.3, -1e-6],
        "near the centre circle (1e-6 m)": c + [0.0, 1e-6, L1],
        "near the centre circle, behind": c + [-L1 - 1e-6, 0.0, 0.0],
        "inside the tube": c + [0.3 * L2, 0.5 * L2, L1],
        "inside the tube, behind the base": c + [0.0, -0.4 * L2, -L1 - 0.5 * L2],
        "in the hole": c + [0.2 * (L1 - L2), 0.01, 0.1 * (L1 - L2)],
        "behind the base": c + [0.05, 0.03, -0.25],
        "cos(theta1) = 0 exactly": c + [0.25, 0.03, 0.0],
        "cos(theta1) = 0, negative side": c + [-0.25, -0.03, 0.0],
        "on the torus": torus_points(2.5, -2.0, p),
        "far away (1 km)": c + [600.0, -500.0, 623.0],
        "far away on the side": c + [-1000.0, 3.0, -1e-3],
    }
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                pts[f"octant ({sx:+d},{sy:+d},{sz:+d})"] = c + np.array([sx, sy, sz]) * [0.13, 0.07, 0.21]
    return pts


@pytest.mark.parametrize("name", list(hard_points(P)))
def test_hard_cases_match_brute_force(c_torus, name):
    x = hard_points(P)[name]
    d_bf, _ = brute_force_nearest(x, P)
    d_c, theta = distance_via_c(c_torus, x, P)
    assert np.all(np.abs(theta) <= np.pi)
    # the returned point is at least as near as anything the search found
    # (the search only ever finds points of the torus, so d_bf bounds the true minimum)
    assert d_c <= d_bf + 1e-12 * max(1.0, d_bf), f"{name}: {d_c} vs brute force {d_bf}"


def test_random_points_match_brute_force(c_torus):
    rng = np.random.default_rng(3)
    for _ in range(60):
        x = np.array([P["x_C"], P["y_C"], P["z_C"]]) + rng.uniform(-0.5, 0.5, 3)
        d_bf, t_bf = brute_force_nearest(x, P, grid=180)
        d_c, theta = distance_via_c(c_torus, x, P)
        assert d_c <= d_bf + 1e-12
        # unique nearest point: the angles agree too (away from the degenerate sets)
        wrap = (theta - t_bf + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(wrap).max() < 1e-5


@pytest.mark.parametrize("backend", ["generated C", "CasADi Function.load",
                                     "CasADi generated C", "sympy->numpy"])
@pytest.mark.parametrize("function", ["closest_point", "closest_point_jacobian",
                                      "error_jacobian", "impedance_terms"])
def test_not_unique_is_reported(backends, backend, function):
    ev = backends[backend]
    c = np.array([P["x_C"], P["y_C"], P["z_C"]])
    on_axis = c + [0.0, 0.37, 0.0]
    on_circle = c + [P["L1"] * np.sin(0.7), 0.0, P["L1"] * np.cos(0.7)]
    with pytest.raises(DomainError, match="torus axis") as e:
        ev.call(function, on_axis, params=P)
    assert e.value.code == 1
    with pytest.raises(DomainError, match="centre circle") as e:
        ev.call(function, on_circle, params=P)
    assert e.value.code == 2


def test_on_axis_every_theta1_is_nearest():
    """Why the refusal is right: on the axis the distance does not depend on theta1."""
    x = np.array([P["x_C"], P["y_C"] + 0.37, P["z_C"]])
    t2 = np.arctan2(-0.37, -P["L1"])
    d = [np.linalg.norm(torus_points(t1, t2, P) - x) for t1 in np.linspace(-3, 3, 13)]
    assert np.ptp(d) < 1e-15


def test_nan_input_is_refused_not_propagated(c_torus):
    with pytest.raises(DomainError):
        c_torus.call("closest_point", [np.nan, 0.0, 0.3], params=P)


def test_eps_sets_how_close_counts_as_on_the_axis(c_torus):
    c = np.array([P["x_C"], P["y_C"], P["z_C"]])
    x = c + [1e-6, 0.1, 0.0]
    c_torus.call("closest_point", x, params=P)            # 1e-6 m > default eps 1e-9 m
    with pytest.raises(DomainError, match="torus axis"):
        c_torus.call("closest_point", x, params={**P, "eps": 1e-5})


@pytest.mark.parametrize("bad,match", [({"L2": 0.0}, "L2"), ({"L2": -0.1}, "L2"),
                                       ({"L2": 0.3}, "L2 < L1"), ({"L1": 0.08}, "L2 < L1")])
def test_parameters_outside_a_ring_torus_are_refused(backends, bad, match):
    for ev in backends.values():
        with pytest.raises(DomainError, match=match):
            ev.call("closest_point", [0.1, 0.2, 0.3], params={**P, **bad})
