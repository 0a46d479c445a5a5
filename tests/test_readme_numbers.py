"""README's numbers stay true: every number it quotes from a run is a claim in
scripts/readme_numbers.toml (with the command and the spread it is quoted to); each claim's text is
on the page, and the fast claims are rerun here (the rest by `scripts/readme_numbers.py`)."""
import importlib.util
import sys

import pytest

from conftest import REPO

_spec = importlib.util.spec_from_file_location("readme_numbers", REPO / "scripts" / "readme_numbers.py")
readme_numbers = sys.modules["readme_numbers"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(readme_numbers)

CLAIMS = readme_numbers.load_claims()
README = (REPO / "README.md").read_text()


def test_every_claim_is_quoted_on_the_page():
    assert CLAIMS
    missing = [c.text for c in CLAIMS if c.text not in README]
    assert not missing, missing


def test_claims_say_what_they_check():
    for c in CLAIMS:
        assert c.metric and c.scenario, c.text
        assert c.value is not None or c.max is not None or c.min is not None or c.is_null, c.text
        if c.value is not None:  # a quoted spread, not an exact float from one machine
            assert c.tolerance > 0, c.text
            if c.value != 0:  # and one that the quoted number's opposite cannot meet
                assert c.tolerance < abs(c.value), c.text
        if c.metric == "analysis_stable":  # a mean of 0/1 verdicts: all stable is 1 exactly, none 0
            assert c.value in (0.0, 1.0) and c.tolerance <= 1e-9, c.text
        assert c.status in ("ok", "failed"), c.text


def test_a_claim_that_the_run_does_not_reproduce_fails():
    c = readme_numbers.Claim(text="x", metric="metrics.a", scenario="s", value=1.0, tolerance=0.1)
    assert c.judge(1.05) and not c.judge(1.2) and not c.judge(None)
    # A run that crashed or stopped reproduces nothing, whatever its metrics.json says.
    assert c.judge_run("ok", 1.05) and not c.judge_run("failed", 1.05) and not c.judge_run("crashed", 1.05)
    assert not readme_numbers.Claim(text="x", metric="m", scenario="s", is_null=True).judge_run("crashed", None)
    assert readme_numbers.Claim(text="x", metric="m", scenario="s", is_null=True).judge(None)
    assert not readme_numbers.Claim(text="x", metric="m", scenario="s", max=1.0).judge(1.5)


FAST = [c for c in CLAIMS if c.fast]


def _group(c):
    """A claim on an open-loop figure reuses that scenario's run in tests/test_openloop_scenarios.py, one on the
    snap-in tests/test_adhesion.py's (the same runs, on the same worker: xdist_group)."""
    if c.scenario.startswith("openloop_"):
        return [pytest.mark.xdist_group(c.scenario)]
    if c.scenario.startswith("adhesion_snapin"):
        return [pytest.mark.xdist_group("test_adhesion.py")]
    return []


@pytest.mark.parametrize("claim", [pytest.param(c, marks=_group(c)) for c in FAST], ids=[c.text for c in FAST])
def test_fast_claim_is_reproduced(run_scenario, claim):
    r = run_scenario(claim.scenario, **dict(claim.set))
    record = {"metrics": r.metrics, "summary": r.summary}
    if not claim.metric.startswith(("metrics.", "summary.")):  # contacts.*, thermal.*: metrics.json's other keys
        import json

        record = json.loads((r.out_dir / "metrics.json").read_text())
    got = readme_numbers._lookup(record, claim.metric)
    assert claim.judge_run(r.status, got), (f"{claim.text!r}: {claim.metric} = {got!r}, quoted {claim.quoted()}; "
                                            f"the run ended {r.status!r} ({r.message}), claimed {claim.status!r}")
