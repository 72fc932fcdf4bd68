"""derivations/ERRATA.md states what the printed formulas get wrong; recompute it.

A residual is checked against ERRATA.md to the precision ERRATA.md prints it with (half a
unit of its last digit), never by its digits as text; a residual that is round-off is
checked against the bound ERRATA.md records instead ("**<= 1e-15**").
"""
import math
import re

import pytest

from hapgen.codegen.paths import ROOT
from hapgen.derivations import dumbbell_errata, lame, lyapunov, puma560_errata, text_errata, torus_printed

ERRATA = (ROOT / "derivations" / "ERRATA.md").read_text()
ROWS = (torus_printed.compare() + puma560_errata.compare() + dumbbell_errata.compare()
        + lame.compare() + lyapunov.compare() + text_errata.compare())
NUMBER = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
BOLD_NUMBERS = re.findall(rf"\*\*({NUMBER})\*\*", ERRATA)
ALL_NUMBERS = re.findall(rf"(?<![\w.])({NUMBER})(?![\w.])", ERRATA)


def _half_unit_of_last_digit(text: str) -> float:
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def recorded(value: float, numbers=BOLD_NUMBERS) -> bool:
    """Some number in ERRATA.md is `value` to the precision it is printed with."""
    return any(abs(float(t) - value) <= _half_unit_of_last_digit(t) * (1 + 1e-9)
               for t in numbers)


def test_recorded_is_not_vacuous():
    assert BOLD_NUMBERS and recorded(float(BOLD_NUMBERS[0]))
    assert not recorded(1.2345678e-99) and not recorded(-7.654321e33)


@pytest.mark.parametrize("row", ROWS, ids=[f"{r.equation} {r.what[:40]}" for r in ROWS])
def test_printed_formula_agrees_or_disagrees_as_recorded(row):
    small = math.isfinite(row.residual) and abs(row.residual) < 1e-12
    shows_agreement = (not small) if row.inverted else small
    assert shows_agreement == row.agrees, f"{row.equation}: residual {row.residual:.3g}"


@pytest.mark.parametrize("row", [r for r in ROWS if not r.agrees],
                         ids=[f"{r.equation} {r.what[:40]}" for r in ROWS if not r.agrees])
def test_every_disagreement_is_in_errata_with_its_residual(row):
    assert row.equation.split(",")[0].replace("-", "–") in ERRATA or row.equation in ERRATA
    if row.bound is not None:          # round-off: ERRATA records the bound, not digits
        assert row.within_bound(), (row.equation, row.residual, row.bound)
        assert f"**{row.bound.replace('<=', '≤').replace('>=', '≥')}**" in ERRATA, row.bound
    else:                              # written in bold, rounded to 2 or 3 significant digits
        assert recorded(row.residual), (row.equation, row.residual)


def test_explicit_model_violates_what_errata_says_it_violates():
    checks = {name: (worst, median) for name, worst, median in puma560_errata.explicit_model_checks()}
    assert checks["H symmetric"][0] == 0
    assert checks["H positive definite (min eigenvalue, kg m^2)"][0] > 0
    for name, (worst, median) in checks.items():
        if name.startswith(("(1/2)", "V =", "g =")):
            assert median > 1e-3, name              # far above finite-difference error (~1e-8)
            assert recorded(worst, ALL_NUMBERS), (name, worst)


def test_explicit_model_error_against_the_full_model_is_as_recorded():
    rows = {name: (worst, median) for name, worst, median, _, _ in puma560_errata.explicit_vs_full()}
    assert set(rows) == {"H (kg m^2)", "C qd (N m)", "g (N m)"}
    for name, (worst, median) in rows.items():
        assert recorded(worst), (name, worst)
        assert median > 0.01                       # a real model difference, not rounding


@pytest.mark.parametrize("name, expr", lame.checks(), ids=[n for n, _ in lame.checks()])
def test_lame_push_back_is_the_point_of_the_wall_with_the_same_slope(name, expr):
    assert expr == 0, name


@pytest.mark.parametrize("row", [r for r in ROWS if r.bound is not None],
                         ids=[f"{r.equation} {r.what[:40]}" for r in ROWS if r.bound is not None])
def test_every_round_off_residual_is_within_its_recorded_bound(row):
    """Agreements too: a round-off residual is asserted as the bound ERRATA.md prints."""
    assert row.within_bound(), (row.equation, row.residual, row.bound)
    assert f"**{row.bound.replace('<=', '≤').replace('>=', '≥')}**" in ERRATA, row.bound


def _table_rows():
    """(section, cells) of every row of every 'equation | printed | correct' table."""
    rows, header = [], False
    for line in ERRATA.splitlines():
        if line.startswith("| equation | printed | correct |"):
            header = True
            continue
        if header and line.startswith("|---"):
            continue
        if header and line.startswith("| "):
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
        else:
            header = False
    return rows


def test_every_entry_says_how_it_was_verified():
    """Issue 14, item 4: the last column names the method (symbolic, numeric, by reading)."""
    rows = _table_rows()
    assert len(rows) > 40
    for cells in rows:
        assert len(cells) == 5, cells[0]
        assert cells[4].startswith(("symbolic", "numeric", "by reading")), cells[0]
