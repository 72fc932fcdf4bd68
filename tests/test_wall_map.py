"""hapgen.runtime.studies.wall_map against independent references: the plant discretisation against
RK4, the bisection-by-simulation K_max of a bilateral wall against the stability
boundary of the discrete linear loop (roots of its characteristic polynomial, built
here from the pulse transfer function), the unilateral wall against the Colgate-Schenkel
passivity bound b > K T / 2 + |B|; trends of the map; local processes vs serial."""
import csv
import json
import math

import numpy as np
import pytest

from hapgen.runtime.studies import wall_map as wm

M, B_PHYS = 2.0, 2.0      # kg, N s/m: the map's defaults, written out


# -- independent references --------------------------------------------------------

def rk4_plant(m, c, k_h, T, steps=2000):
    """(Phi, Gamma) of m x'' + c x' + k_h x = F over one period T, by RK4 on the three
    unit responses (x0 = 1; v0 = 1; F = 1)."""
    def f(s, F):
        return np.array([s[1], (F - c * s[1] - k_h * s[0]) / m])

    def flow(s, F):
        h = T / steps
        for _ in range(steps):
            k1 = f(s, F)
            k2 = f(s + h / 2 * k1, F)
            k3 = f(s + h / 2 * k2, F)
            k4 = f(s + h * k3, F)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return s

    phi = np.column_stack([flow(np.array([1.0, 0.0]), 0.0), flow(np.array([0.0, 1.0]), 0.0)])
    return phi, flow(np.array([0.0, 0.0]), 1.0)


def char_poly_radius(K, B, T, m, b):
    """Largest |root| of 1 + G(z) C(z) = 0: G the ZOH pulse transfer function of
    1 / (m s^2 + b s), C(z) = K + B (1 - 1/z) / T (the wall's PD, backward difference)."""
    a = b / m
    p = math.exp(-a * T)
    n1 = (T - (1 - p) / a) / b         # G(z) = (n1 z + n0) / ((z - 1)(z - p))
    n0 = ((1 - p) / a - p * T) / b
    kb = K + B / T                     # C(z) = (kb z - B/T) / z
    coeffs = [1.0, -(1 + p) + n1 * kb, p + n0 * kb - n1 * B / T, -n0 * B / T]
    return np.abs(np.roots(coeffs)).max()


def state_radius(K, B, T, phi, gamma):
    a = np.zeros((3, 3))
    a[:2, :2] = phi
    a[:2, :] += np.outer(gamma, [-K - B / T, 0.0, B / T])
    a[2, 0] = 1.0
    return np.abs(np.linalg.eigvals(a)).max()


def boundary(radius, lo=1.0, hi=1e9, rtol=1e-7):
    """K where radius(K) crosses 1, by bisection on log K."""
    assert radius(lo) < 1 < radius(hi)
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) < 1 else (lo, mid)
    return math.sqrt(lo * hi)


# -- plant -------------------------------------------------------------------------

@pytest.mark.parametrize("m, c, k_h, T", [(2.0, 2.0, 0.0, 1e-3), (2.0, 7.0, 200.0, 4e-3),
                                          (0.5, 30.0, 0.0, 2e-4), (2.0, 0.5, 5e3, 1e-3)])
def test_plant_exact_against_rk4(m, c, k_h, T):
    phi, gamma = wm.plant(m, c, T, k_h)
    phi_ref, gamma_ref = rk4_plant(m, c, k_h, T)
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(gamma, gamma_ref, rtol=1e-10, atol=1e-16)


def test_plant_without_damping_is_double_integrator():
    T, m = 1e-3, 2.0
    phi, gamma = wm.plant(m, 0.0, T)
    np.testing.assert_allclose(phi, [[1, T], [0, 1]], rtol=1e-15)
    np.testing.assert_allclose(gamma, [T * T / (2 * m), T / m], rtol=1e-15)


# -- bilateral wall: simulation against the eigenvalue boundary ---------------------

CASES = [(250, 0.0), (250, 20.0), (1000, 0.0), (1000, 5.0), (1000, 50.0), (5000, 10.0)]


@pytest.mark.parametrize("rate, B", CASES)
def test_bilateral_simulation_meets_eigenvalue_boundary(rate, B):
    T = 1.0 / rate
    k_ref = boundary(lambda K: char_poly_radius(K, B, T, M, B_PHYS))
    k_stable, k_unstable = wm.k_max(T, B, m=M, b=B_PHYS, wall="bilateral")
    assert k_stable < k_unstable
    assert abs(k_stable / k_ref - 1) < 0.01, (k_stable, k_ref)
    # the module's own eigenvalue boundary (state matrix) agrees with the polynomial's
    assert wm.bilateral_k(T, B, M, B_PHYS) == pytest.approx(k_ref, rel=1e-6)


def test_bilateral_with_hand_meets_eigenvalue_boundary():
    """A hand spring-damper (k_h = 200 N/m, b_h = 5 N s/m): the expm path of the plant."""
    T, B, k_h, b_h = 1e-3, 10.0, 200.0, 5.0
    phi, gamma = rk4_plant(M, B_PHYS + b_h, k_h, T)
    k_ref = boundary(lambda K: state_radius(K, B, T, phi, gamma))
    k_stable, _ = wm.k_max(T, B, m=M, b=B_PHYS, wall="bilateral", k_h=k_h, b_h=b_h)
    assert abs(k_stable / k_ref - 1) < 0.01, (k_stable, k_ref)


def test_energy_ratio_sign_brackets_boundary():
    """2 % either side of the boundary the verdict flips: the criterion is not vacuous."""
    T, B = 1e-3, 5.0
    k_ref = boundary(lambda K: char_poly_radius(K, B, T, M, B_PHYS))
    kw = dict(m=M, b=B_PHYS, wall="bilateral")
    assert wm.energy_ratio(0.98 * k_ref, B, T, **kw) < 1 < wm.energy_ratio(1.02 * k_ref, B, T, **kw)


# -- unilateral wall: passivity bound, homogeneity, trends -------------------------

@pytest.mark.parametrize("rate, B, b", [(250, 0.0, 2.0), (1000, 0.0, 2.0), (5000, 0.0, 2.0),
                                        (1000, 1.0, 2.0), (500, 0.0, 10.0),
                                        (500, 4.0, 10.0), (2000, 8.0, 10.0)])
def test_stable_at_least_up_to_passive_bound(rate, B, b):
    """Passivity (b > K T / 2 + |B|) is sufficient: the simulated K_max may not be lower."""
    T = 1.0 / rate
    k_passive = 2 * (b - abs(B)) / T
    assert wm.passive_k(T, B, b) == pytest.approx(k_passive)
    for wall in ("unilateral", "bilateral"):
        k_stable, _ = wm.k_max(T, B, m=M, b=b, wall=wall)
        assert k_stable >= k_passive * (1 - wm.RTOL), (wall, k_stable, k_passive)


def test_no_passive_bound_when_virtual_damping_exceeds_physical():
    assert math.isnan(wm.passive_k(1e-3, 5.0, 2.0))


def test_no_stable_wall_without_any_damping():
    """b = B = 0: the sampled spring with ZOH is active, no stiffness gives a dissipative
    bounce (Colgate & Schenkel)."""
    assert wm.k_max(1e-3, 0.0, m=M, b=0.0) == (0.0, wm.K_RANGE[0])


def test_verdict_independent_of_entry_speed_without_quantisation():
    T, K, B = 1e-3, 5e3, 5.0
    r = [wm.energy_ratio(K, B, T, v0=v0, phase=0.3) for v0 in (0.01, 0.1, 2.0)]
    assert r[0] == pytest.approx(r[1], rel=1e-9) and r[1] == pytest.approx(r[2], rel=1e-9)
    # A 10 um encoder count at an entry of one count per sample costs stiffness: the
    # rounding feeds energy into the bounce; at 2 m/s it hardly matters.
    k_exact = wm.k_max(T, 0.0)[0]
    assert wm.k_max(T, 0.0, quantum=1e-5, v0=0.01)[0] < 0.9 * k_exact
    assert wm.k_max(T, 0.0, quantum=1e-5, v0=2.0)[0] == pytest.approx(k_exact, rel=0.01)


@pytest.fixture(scope="module")
def default_map():
    return wm.compute_map(workers=0)


def test_k_max_grows_with_rate_and_damping(default_map):
    cell = {(r["rate_Hz"], r["B_Ns_per_m"]): r["K_max_N_per_m"] for r in default_map}
    for B in wm.DAMPINGS:
        k = [cell[float(r), B] for r in wm.RATES_HZ]
        assert all(b > a for a, b in zip(k, k[1:])), (B, k)
    for rate in wm.RATES_HZ:
        k = [cell[float(rate), B] for B in wm.DAMPINGS]
        assert all(b > a for a, b in zip(k, k[1:])), (rate, k)
    # roughly 2 (b + B) / T for a damped wall, i.e. proportional to the rate
    assert cell[5000.0, 20.0] / cell[250.0, 20.0] == pytest.approx(20, rel=0.15)


def test_virtual_damping_helps_only_up_to_a_point():
    """At 250 Hz (m/T = 500 N s/m) the backward-difference damper itself destabilises:
    K_max peaks and then falls to nothing."""
    T = 1 / 250
    k = {B: wm.k_max(T, B, m=M, b=B_PHYS)[0] for B in (50.0, 400.0, 1000.0, 2000.0)}
    assert k[400.0] > k[50.0]
    assert k[1000.0] < k[400.0] / 10
    assert k[2000.0] == 0.0
    assert math.isnan(wm.bilateral_k(T, 2000.0, M, B_PHYS))   # the linear loop agrees


# -- running the grid ---------------------------------------------------------------

def test_local_processes_match_serial():
    kw = dict(rates_hz=(500, 2000), dampings=(0.0, 10.0, 20.0))
    serial = wm.compute_map(workers=0, **kw)
    local = wm.compute_map(workers=2, **kw)
    assert json.dumps(local) == json.dumps(serial)      # NaN-safe, bit for bit
    assert [(r["B_Ns_per_m"], r["rate_Hz"]) for r in local] == \
        [(B, float(r)) for B in kw["dampings"] for r in kw["rates_hz"]]


def test_write_map_and_main(tmp_path):
    assert wm.main(["--out", str(tmp_path), "--rates", "500,1000", "--dampings", "0,10",
                    "--workers", "0"]) == 0
    for name in wm.FILES:
        assert (tmp_path / name).stat().st_size > 0
    with (tmp_path / "wall_map.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["rate_Hz"]) for r in rows] == [500, 1000, 500, 1000]
    assert tuple(rows[0]) == wm.CSV_COLUMNS
    k = float(rows[1]["K_max_N_per_m"])                  # 1000 Hz, B = 0
    assert k == pytest.approx(2 * B_PHYS * 1000, rel=0.02)
    text = (tmp_path / "wall_map.json").read_text()
    assert "NaN" not in text and "Infinity" not in text   # strict JSON
    doc = json.loads(text)
    assert doc["params"]["mass"] == M and len(doc["rows"]) == 4
    assert doc["rows"][2]["K_passive_N_per_m"] is None    # B = 10 > b: no passive K
    md = (tmp_path / "wall_map.md").read_text()
    assert "| B [N s/m] | 500 Hz | 1000 Hz |" in md
    assert (tmp_path / "wall_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
