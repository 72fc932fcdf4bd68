"""Property-based: mutated scene files (issue 13, part 5, the scene half).

The committed scenes are mutated (a key set to a bad type, an out-of-range or non-finite
number, a key or table removed or added, a path's times reversed) and the invariant is
asserted rather than examples: every case ends in

- a :class:`hapgen.runtime.scene.SceneError` whose message names a mutated field, raised before
  any simulation, or
- a valid scene whose flat config has only finite numbers, and which, run for 0.2 s on
  the executable, ends in ok with a finite log, a safety stop with a reason (exit 3), or a
  refusal at start naming the problem (exit 2) - never a crash, a hang or NaN with ok.

Budget: validation-only examples are cheap (~1 ms); the simulated ones are a handful.
Profiles: ``scene-ci`` (the default, derandomized: the same examples on every machine),
``scene-local`` (random) and ``scene-thorough`` (many more examples), picked with
HAPGEN_HYPOTHESIS_PROFILE.
"""
import copy
import math
import os
import subprocess
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hapgen.runtime import scene
from hapgen.codegen.paths import BUILD, ROOT

settings.register_profile("scene-ci", derandomize=True, max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("scene-local", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("scene-thorough", max_examples=5000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
# derandomized by default, so that a first run on a new machine is not red by chance;
# scene-local / scene-thorough explore new examples
PROFILE = settings.get_profile(os.environ.get("HAPGEN_HYPOTHESIS_PROFILE") or "scene-ci")
SIMULATED = 4 if PROFILE.max_examples <= 300 else 40      # examples that run the executable

SCENE_FILES = sorted((ROOT / "runtime" / "scenes").glob("*.toml"))
DOCS = {p.stem: tomllib.loads(p.read_text()) for p in SCENE_FILES}
FIELDS = [(t, k) for t, keys in scene.TABLES.items() for k in keys]

# -- values ---------------------------------------------------------------------------------

NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
EXTREME = st.sampled_from([0, 0.0, -1, -1.0, 1e-300, -1e-300, 1e-9, 1e9, 1e12, 1e300, -1e300,
                           10**11, 10**18, -(10**18), 2**63 - 1, 5e-324])
WRONG_TYPE = st.one_of(st.text(max_size=5), st.booleans(), st.just([]),
                       st.just({"a": 1}), st.lists(st.text(max_size=2), max_size=3))
NUMBER = st.one_of(NON_FINITE, EXTREME, st.floats(allow_nan=True, allow_infinity=True),
                   st.integers(min_value=-(10**20), max_value=10**20))
BAD_VALUE = st.one_of(NUMBER, WRONG_TYPE, st.lists(NUMBER, min_size=0, max_size=8),
                      st.lists(st.lists(NUMBER, min_size=0, max_size=5), max_size=4))


@st.composite
def mutated(draw):
    """(the mutated document, the names a refusal must mention: any one of them)."""
    d = copy.deepcopy(DOCS[draw(st.sampled_from(sorted(DOCS)))])
    names = set()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["set", "set", "set", "drop", "drop_table", "extra_key",
                                     "extra_table", "reverse_path", "scale"]))
        if kind in ("set", "scale"):
            table, key = draw(st.sampled_from(FIELDS))
            old = d.get(table, {}).get(key)
            if kind == "scale" and isinstance(old, (int, float)) and not isinstance(old, bool):
                value = old * draw(st.sampled_from([-1, 0, 1e-6, 1e6, 1e300]))
                if isinstance(old, int):
                    value = int(value) if math.isfinite(value) else value
            else:
                value = draw(BAD_VALUE)
            d.setdefault(table, {})[key] = value
            names |= {key, f"[{table}]"}        # e.g. "[admittance] is only used with ..."
        elif kind == "drop":
            present = [(t, k) for t, tab in d.items() if isinstance(tab, dict) for k in tab]
            if present:
                table, key = draw(st.sampled_from(present))
                del d[table][key]
                names |= {key, table}
        elif kind == "drop_table":
            table = draw(st.sampled_from(sorted(d)))
            del d[table]
            names.add(table)
        elif kind == "extra_key":
            table = draw(st.sampled_from(sorted(scene.TABLES)))
            key = draw(st.sampled_from(["kpp", "Duration", "q_0", "x"]))
            d.setdefault(table, {})[key] = 1.0
            names |= {key, f"[{table}]"}
        elif kind == "extra_table":
            table = draw(st.sampled_from(["gainz", "Robot", "x"]))
            d[table] = draw(st.sampled_from([{"a": 1}, 3, "x"]))
            names.add(table)
        else:  # reverse_path: times decreasing
            rows = [(t, k) for t, tab in d.items() if isinstance(tab, dict)
                    for k, v in tab.items() if scene.TABLES.get(t, {}).get(k) is not None
                    and scene.TABLES[t][k].form == "rows" and isinstance(v, list) and len(v) > 1]
            if rows:
                table, key = draw(st.sampled_from(rows))
                d[table][key] = list(reversed(d[table][key]))
                names.add(key)
    return d, names


def flat_numbers(cfg):
    for v in cfg.values():
        if isinstance(v, list):
            yield from v
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            yield v


def validate(d, names):
    """The invariant at validation: a SceneError naming a mutated field, or a scene whose
    flat config is finite.  Returns the scene or None."""
    try:
        s = scene.scene_from_dict(d, "scene mutated.toml")
    except scene.SceneError as err:
        msg = str(err)
        assert msg.startswith("scene mutated.toml: ")
        assert any(n in msg for n in names) or not names, (names, msg)
        return None
    assert all(math.isfinite(x) for x in flat_numbers(s.config)), s.config
    scene.config_text(s.config)
    return s


@settings(PROFILE)
@given(mutated())
def test_mutated_scene_is_refused_naming_the_field_or_valid_and_finite(case):
    d, names = case
    validate(d, names)


def test_the_mutations_really_reach_both_outcomes():
    """The strategy is not vacuous: among a fixed set of draws some are refused and some
    still validate (a draw that could never validate would test nothing of the runner)."""
    outcomes = set()

    @settings(derandomize=True, max_examples=200, deadline=None, database=None)
    @given(mutated())
    def collect(case):
        outcomes.add(validate(*case) is not None)
    collect()
    assert outcomes == {True, False}


# -- a handful simulated ---------------------------------------------------------------------

LEGAL_EXTREMES = st.sampled_from([1e-9, 1e-3, 0.5, 3.0, 1e3, 1e6, 1e12])


@st.composite
def legal_mutation(draw):
    """A committed scene with 1-2 numeric fields set to legal but extreme values, 0.2 s."""
    name = draw(st.sampled_from(sorted(DOCS)))
    d = copy.deepcopy(DOCS[name])
    d["scene"]["duration"] = 0.2
    numeric = [(t, k) for t, k in FIELDS if scene.TABLES[t][k].form == "number"
               and scene.TABLES[t][k].flat and t not in ("scene", "fault", "accuracy")]
    for _ in range(draw(st.integers(1, 2))):
        table, key = draw(st.sampled_from(numeric))
        d.setdefault(table, {})[key] = draw(LEGAL_EXTREMES)
    d.pop("accuracy", None)
    d.setdefault("outputs", {})["plots"] = False
    return d


@pytest.fixture(scope="module")
def executables(build_dir):
    return {"servo": BUILD / scene.SERVO_TARGET, "admittance": BUILD / scene.ADMITTANCE_TARGET}


@settings(PROFILE, max_examples=SIMULATED)
@given(d=legal_mutation())
def test_legal_extremes_run_ok_or_stop_safely(executables, tmp_path_factory, d):
    s = validate(d, set())
    assume(s is not None)
    out = tmp_path_factory.mktemp("mut")
    exe = executables["admittance" if s.config["display"] == "dumbbell" else "servo"]
    cfg = scene.write_config(s, out)
    p = subprocess.run([str(exe), str(cfg)], cwd=out, capture_output=True, text=True,
                       timeout=120)                          # a hang fails here
    assert p.returncode in (0, 2, 3), (p.returncode, p.stderr[-500:])
    if p.returncode == 2:                                    # refused at start, with a message
        assert p.stderr.strip() and not p.stdout.strip(), p.stderr
        return
    import json
    result = json.loads(p.stdout.strip().splitlines()[-1])
    log = np.genfromtxt(out / scene.LOG_NAME, delimiter=",", skip_header=1)
    if p.returncode == 3:
        assert result["status"] == "stopped" and result["reason"], result
    else:
        assert result["status"] == "ok", result
        assert np.isfinite(log).all(), "NaN in the log of an ok run"
