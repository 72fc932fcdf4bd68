"""The generated C's sin and cos of two angles at once (``hg_sincos2`` in
codegen/templates/model.c.j2) against mpmath at 40 digits: within 2 ulp for |x| < 1e5, where
it reduces by pi/2 itself, in both lanes, and within libm's 1 ulp beyond, where it calls libm
for both (also when only one lane is large); NaN and Inf give NaN; the sign of -0.0 survives;
under -ffast-math it is libm's.  The points stress the reduction: near every multiple of pi/2 up to 1e5, on both
sides of the +-pi/4 boundaries between quadrants, tiny and subnormal angles."""
import ctypes
import subprocess
import sys

import mpmath
import numpy as np
import pytest

from hapgen.codegen.paths import GENERATED

WRAPPER = """
#include "{source}"
void trig_eval(int n, const double *x, double *s, double *c)
{{
    /* as a generated function does: the pair, then libm's where an angle is not < 1e5 */
    for (int i = 0; i + 1 < n; i += 2) {{
        hg_sincos2(x[i], x[i + 1], &s[i], &c[i], &s[i + 1], &c[i + 1]);
        if (!(fabs(x[i]) < 1e5 && fabs(x[i + 1]) < 1e5)) {{
            s[i] = sin(x[i]); c[i] = cos(x[i]); s[i + 1] = sin(x[i + 1]); c[i + 1] = cos(x[i + 1]);
        }}
    }}
    if (n % 2) {{
        double s1, c1;
        hg_sincos2(x[n - 1], 0.5, &s[n - 1], &c[n - 1], &s1, &c1);
        if (!(fabs(x[n - 1]) < 1e5)) {{ s[n - 1] = sin(x[n - 1]); c[n - 1] = cos(x[n - 1]); }}
    }}
}}
"""


def _compile(tmp_path_factory, *flags):
    """hg_sincos2 of the torus model's C (the smallest; every model has the same helper),
    compiled with the CMake Release flags (and ``flags``)."""
    tmp = tmp_path_factory.mktemp("trig")
    src = tmp / "trig.c"
    src.write_text(WRAPPER.format(source=GENERATED / "torus" / "torus.c"))
    obj, lib = tmp / "trig.o", tmp / "libtrig.so"
    subprocess.run(["cc", "-O3", "-DNDEBUG", "-std=gnu99", *flags, "-c", "-fPIC",
                    f"-I{GENERATED / 'torus'}", "-o", str(obj), str(src)], check=True)
    # linked without the flags: GCC links a -ffast-math shared library with crtfastmath.o,
    # whose constructor turns on flush-to-zero for the whole process that loads it (and
    # every later test in it would see no subnormals)
    subprocess.run(["cc", "-shared", "-o", str(lib), str(obj), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    assert sys.float_info.min / 2 > 0, f"loading {lib} turned on flush-to-zero"
    dll.trig_eval.argtypes = [ctypes.c_int] + [np.ctypeslib.ndpointer(np.float64)] * 3

    def evaluate(x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        s, c = np.empty_like(x), np.empty_like(x)
        dll.trig_eval(x.size, x, s, c)
        return s, c
    return evaluate


@pytest.fixture(scope="module")
def trig(tmp_path_factory):
    return _compile(tmp_path_factory)


def _points():
    rng = np.random.default_rng(2026)
    k = np.arange(-63659, 63660, 97, dtype=float)           # multiples of pi/2 up to 1e5
    near = np.concatenate([k * (np.pi / 2) + d for d in (0.0, 1e-13, -1e-9, 3e-5)])
    edges = np.concatenate([k[::7] * (np.pi / 2) + e for e in
                            (np.pi / 4, -np.pi / 4, np.nextafter(np.pi / 4, 1), np.pi / 4 * (1 - 1e-16))])
    return np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, 20000),
                           rng.uniform(-1e5, 1e5, 5000),
                           10.0 ** rng.uniform(-310, 0, 2000) * rng.choice([-1, 1], 2000),
                           near, edges, [0.0, 5e-324, np.pi, -np.pi, 99999.9]])


def _ulps(value, exact):
    """|value - exact| in units in the last place of the exact value (as a double)."""
    exact_d = np.array([float(e) for e in exact])
    err = np.array([abs(mpmath.mpf(float(v)) - e) for v, e in zip(value, exact)], dtype=float)
    return err / np.spacing(np.abs(exact_d))


def test_within_two_ulp_where_reduced(trig):
    mpmath.mp.dps = 40
    x = _points()
    assert np.all(np.abs(x) < 1e5)
    s, c = trig(x)
    exact_s = [mpmath.sin(mpmath.mpf(float(v))) for v in x]
    exact_c = [mpmath.cos(mpmath.mpf(float(v))) for v in x]
    # a zero result (only sin(+-0)) has no ulp; it must be exact
    nz = x != 0.0
    assert _ulps(s[nz], [e for e, n in zip(exact_s, nz) if n]).max() <= 2.0
    assert _ulps(c, exact_c).max() <= 2.0
    assert s[x == 0.0].tolist() == [0.0]


@pytest.mark.parametrize("flags", [(), ("-ffast-math",)], ids=["release", "fast-math"])
def test_libm_beyond_the_reduction_and_for_non_finite(tmp_path_factory, flags):
    mpmath.mp.dps = 40
    trig = _compile(tmp_path_factory, *flags)
    x = np.array([1e5, -1e5, 1.5e5, 0.7, 1e22, -3e300, -2.5, 1e6, 0.1, 0.2])
    s, c = trig(x)
    for v, sv, cv in zip(x, s, c):
        for got, exact in ((sv, mpmath.sin(mpmath.mpf(float(v)))), (cv, mpmath.cos(mpmath.mpf(float(v))))):
            assert abs(mpmath.mpf(float(got)) - exact) <= np.spacing(abs(float(exact)))
    s, c = trig(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(s).all() and np.isnan(c).all()


def test_sign_of_zero(trig):
    s, c = trig(np.array([-0.0, 0.0]))
    assert np.signbit(s[0]) and not np.signbit(s[1])
    assert c.tolist() == [1.0, 1.0]


def test_a_generated_function_takes_libm_for_large_angles(build_dir):
    """The PUMA's 0_6T (our C) at joint angles of 1e5 rad and more, alone and beside small
    ones in one pair, against the numpy backend (libm): to round-off."""
    from hapgen.codegen import handle
    numpy_ev, c = handle.evaluators("puma560", build_dir, rebuild=False)[:2]
    for q in ([1e5, 0.3, -2.0, 1.5e5, 0.1, 4e6], [0.2, -1e5, 3e7, 0.4, -0.5, 2.0],
              [123456.7, 98765.4, 1e5, 1e5 + 1, -1e5 - 1, 7.0]):
        got, exp = c.call("fkine", np.array(q))[0], numpy_ev.call("fkine", np.array(q))[0]
        assert np.abs(got - exp).max() <= 1e-12, (q, np.abs(got - exp).max())
