"""The regression gate at its exact boundaries: a drop equal to the tolerance passes, one ulp more
fails; mixed bundle versions are never compared."""

from __future__ import annotations

import numpy as np
import pytest

from leaderboards.regress import BaselineEntry, GateError, Tolerance, Tolerances, baseline_document, compare
from leaderboards.store import ResultRow

# Tolerances chosen so that baseline +- allowed is exact in binary floating point.
TOL = Tolerances(default=Tolerance(abs=0.25, rel=0.0), per_metric={"CP": Tolerance(abs=0.0, rel=0.125)})


def entry(metric: str, value: float, higher_is_better: bool, bundle: str = "h1") -> BaselineEntry:
    return BaselineEntry("m", "T", metric, value, "u", f"{metric}@v1", higher_is_better, bundle, (0,))


def row(metric: str, value: float, higher_is_better: bool, bundle: str = "h1", seed: int = 0) -> ResultRow:
    return ResultRow(1, "m", "T", seed, metric, value, "u", f"{metric}@v1", higher_is_better, bundle)


def status(metric: str, base: float, current: float, higher_is_better: bool) -> tuple[str, bool]:
    report = compare([entry(metric, base, higher_is_better)], [row(metric, current, higher_is_better)], TOL)
    (c,) = report.comparisons
    return c.status, c.failed


def test_allowed_is_the_larger_of_abs_and_rel():
    assert Tolerance(abs=0.1, rel=0.25).allowed(-2.0) == 0.5
    assert Tolerance(abs=0.1, rel=0.25).allowed(0.2) == 0.1
    assert TOL.of("CP").allowed(80.0) == 10.0 and TOL.of("FS").allowed(80.0) == 0.25


@pytest.mark.parametrize(
    "metric, base, hib, edge",
    [
        ("FS", 1.0, False, 1.25),  # lower is better: a rise of exactly abs = 0.25
        ("FS", 1.0, True, 0.75),  # higher is better: a drop of exactly 0.25
        ("CP", 80.0, True, 70.0),  # a drop of exactly rel * |baseline| = 10
        ("CP", 80.0, False, 90.0),
    ],
)
def test_a_change_equal_to_the_tolerance_passes_one_ulp_more_fails(metric, base, hib, edge):
    assert status(metric, base, edge, hib) == ("pass", False)
    beyond = np.nextafter(edge, np.inf if edge > base else -np.inf)
    assert status(metric, base, beyond, hib) == ("worse", True)
    mirror = 2 * base - edge  # the same amount the good way: still a pass, one ulp more is "better"
    assert status(metric, base, mirror, hib) == ("pass", False)
    assert status(metric, base, np.nextafter(mirror, np.inf if mirror > base else -np.inf), hib) == ("better", False)


def test_identical_values_pass_with_zero_tolerance():
    zero = Tolerances(default=Tolerance(abs=0.0, rel=0.0), per_metric={})
    report = compare([entry("FS", 1.0, False)], [row("FS", 1.0, False)], zero)
    assert report.ok and report.comparisons[0].status == "pass"
    worse = compare([entry("FS", 1.0, False)], [row("FS", np.nextafter(1.0, 2.0), False)], zero)
    assert not worse.ok and worse.comparisons[0].status == "worse"


def test_mixed_bundle_versions_are_refused():
    base = [entry("FS", 1.0, False, bundle="h1")]
    mixed = [row("FS", 1.0, False, bundle="h1", seed=0), row("FS", 1.0, False, bundle="h2", seed=1)]
    lax = compare(base, mixed, TOL)
    (c,) = lax.comparisons
    assert c.status == "changed-bundle" and not c.failed and lax.compared == 0 and not lax.ok
    strict = compare(base, mixed, TOL, strict=True)
    assert [x.status for x in strict.failed] == ["changed-bundle"] and not strict.ok
    # another metric of the same (method, task) on the new bundle taints the pair too
    other = [row("FS", 1.0, False, bundle="h1"), row("IV", 0.0, False, bundle="h2")]
    assert {x.metric: x.status for x in compare(base, other, TOL).comparisons}["FS"] == "changed-bundle"
    with pytest.raises(GateError, match="mix definitions or bundle versions"):
        baseline_document(mixed, "v", "c")


def test_mixed_definitions_are_refused():
    base = [entry("FS", 1.0, False)]
    mixed = [row("FS", 1.0, False), ResultRow(1, "m", "T", 1, "FS", 1.0, "u", "FS@v2", False, "h1")]
    (c,) = compare(base, mixed, TOL).comparisons
    assert c.status == "changed-definition" and not c.failed
    assert compare(base, mixed, TOL, strict=True).failed[0].status == "changed-definition"
    with pytest.raises(GateError, match="mix definitions"):
        baseline_document(mixed, "v", "c")


def test_file_errors_name_their_option(tmp_path):
    from leaderboards.regress import load_baseline, load_tolerances

    with pytest.raises(GateError, match="^--tolerance .*: no such file"):
        load_tolerances(tmp_path / "none.json")
    with pytest.raises(GateError, match="^--baseline .*: no such file"):
        load_baseline(tmp_path / "none.json")


def test_a_baseline_without_a_value_is_new_with_a_note():
    base = [BaselineEntry("m", "T", "FS", None, "u", "FS@v1", False, "h1", (0,))]
    (c,) = compare(base, [row("FS", 1.0, False)], TOL).comparisons
    assert (c.status, c.failed, c.current, c.note) == ("new", False, 1.0, "baseline had no value")
