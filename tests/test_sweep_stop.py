"""A sweep's stop rule (microrobot/sweeps/stopping.py, `[stop]`): it keeps its error rate over every look,
it stops at the first look that answers the question, and --all-cases runs the rest."""
import dataclasses
import json
import sqlite3

import numpy as np
import pytest
from scipy.stats import t as student_t

from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.sweeps import driver, spec as spec_mod, stopping


def _rule(**kw):
    raw = {"compare": ["m"], "alpha": 0.05, "min_samples": 8, "round": 8} | kw
    return stopping.parse(raw, "sweep.toml", 24, 2)


def _rows(a, b, metric="m"):
    """Paired rows of two variants: variant 'ref' with values a, 'v' with values b (pair k, sample k)."""
    return ([{"variant": "ref", "pair": k, "sample": k, "status": "ok", metric: x} for k, x in enumerate(a)]
            + [{"variant": "v", "pair": k, "sample": k, "status": "ok", metric: x} for k, x in enumerate(b)])


def test_eight_pairs_all_one_way_decide_at_the_first_look_and_mixed_ones_do_not():
    rule = _rule()
    assert rule.looks() == [8, 16, 24]
    rng = np.random.default_rng(1)
    a = 1.0 + rng.uniform(size=8)
    d = stopping.decide(rule, ["ref", "v"], _rows(a, a - 0.5), 8, 1)
    # Bonferroni over 3 looks x 1 comparison; the exact two-sided signed-rank p of 8 same-sign pairs: 2/2^8.
    assert d.threshold == pytest.approx(0.05 / 3)
    assert d.results[0]["p"] == pytest.approx(2 / 2 ** 8)
    assert d.decided and d.results[0]["verdict"] == "v lower than ref"
    assert "decided after 8 samples (16 cases, look 1 of 3)" in d.summary()
    signs = np.array([1, -1, 1, -1, 1, 1, -1, 1])
    d = stopping.decide(rule, ["ref", "v"], _rows(a, a + 0.5 * signs), 8, 1)
    assert not d.decided and d.results[0]["verdict"] == "v and ref not told apart"


def test_the_t_test_decides_from_four_consistent_pairs_and_matches_scipy():
    from scipy.stats import ttest_rel

    rule = _rule(test="t", min_samples=4, round=4)
    assert rule.looks() == [4, 8, 12, 16, 20, 24]
    a = np.array([0.9, 0.95, 0.86, 1.0])
    b = np.array([0.2, 0.25, 0.1, 0.22])
    d = stopping.decide(rule, ["ref", "v"], _rows(a, b), 4, 1)
    assert d.threshold == pytest.approx(0.05 / 6)
    assert d.results[0]["p"] == pytest.approx(ttest_rel(a, b).pvalue) and d.results[0]["p"] < d.threshold
    assert d.decided and d.results[0]["verdict"] == "v lower than ref"
    same = stopping.decide(rule, ["ref", "v"], _rows(a, a - 0.1), 4, 1)  # no spread: nothing to test against
    assert same.results[0]["p"] is None and not same.decided


def test_failed_cases_and_their_partners_do_not_count():
    rows = _rows(np.ones(8) * 2.0, np.ones(8))
    rows[3]["status"] = "failed"  # ref's pair 3
    d = stopping.decide(_rule(), ["ref", "v"], rows, 8, 1)
    assert d.results[0]["pairs"] == 7 and d.results[0]["p"] == pytest.approx(2 / 2 ** 7)


@pytest.mark.parametrize("test, first, step", [("wilcoxon", 8, 8), ("t", 4, 4)])
def test_the_sequence_of_looks_declares_a_difference_that_is_not_there_less_often_than_alpha(test, first, step):
    # 400 sweeps under the null hypothesis (normal paired differences about 0), each looked at after
    # every round up to 24 samples on two metrics: the rule's family-wise error must stay below alpha.
    # Tested at every look with the one-look threshold, the same data find one more often (the check can fail).
    rule = _rule(compare=["m", "n"], alpha=0.2, test=test, min_samples=first, round=step)
    naive = dataclasses.replace(rule, samples=first)  # one look: its threshold is alpha / 2, at every look
    rng = np.random.default_rng(2026)
    false = naive_false = 0
    for _ in range(400):
        a, b = rng.normal(size=(2, 24, 2))
        rows = [{"variant": "ref", "pair": k, "sample": k, "status": "ok", "m": a[k, 0], "n": a[k, 1]}
                for k in range(24)] + [{"variant": "v", "pair": k, "sample": k, "status": "ok", "m": b[k, 0],
                                        "n": b[k, 1]} for k in range(24)]
        for look, samples in enumerate(rule.looks(), 1):
            d = stopping.decide(rule, ["ref", "v"], [r for r in rows if r["sample"] < samples], samples, look)
            if any(r["p"] is not None and r["p"] < d.threshold for r in d.results):
                false += 1
                break
        for look, samples in enumerate(rule.looks(), 1):
            d = stopping.decide(naive, ["ref", "v"], [r for r in rows if r["sample"] < samples], samples, 1)
            if any(r["p"] is not None and r["p"] < d.threshold for r in d.results):
                naive_false += 1
                break
    assert false / 400 < 0.2 < naive_false / 400


def test_a_half_width_rule_is_decided_when_every_interval_is_narrow_enough():
    rule = stopping.parse({"half_width": {"m": 0.1}, "min_samples": 4, "round": 4}, "sweep.toml", 12, 1)
    rng = np.random.default_rng(3)
    x = rng.normal(1.0, 0.2, size=12)
    rows = [{"variant": "ref", "pair": k, "sample": k, "status": "ok", "m": v} for k, v in enumerate(x)]
    for n in (4, 8, 12):
        d = stopping.decide(rule, ["ref"], rows[:n], n, n // 4)
        lo, hi = student_t.interval(0.95, n - 1, loc=x[:n].mean(), scale=x[:n].std(ddof=1) / np.sqrt(n))
        assert d.results[0]["half_width"] == pytest.approx((hi - lo) / 2)
        assert d.decided == ((hi - lo) / 2 <= 0.1)


@pytest.mark.parametrize("stop, key", [
    ({"compare": ["m"], "half_width": {"m": 1.0}}, "stop"),
    ({"metric": "m"}, "stop.metric"),
    ({"compare": "m"}, "stop.compare"),
    ({"compare": ["m"], "alpha": 1.5}, "stop.alpha"),
    ({"compare": ["m"], "min_samples": 1}, "stop.min_samples"),
    ({"compare": ["m"], "round": 30}, "stop.round"),
    ({"half_width": {"m": -1.0}}, "stop.half_width"),
    ({"compare": ["m"], "test": "ks"}, "stop.test"),
    ({"half_width": {"m": 1.0}, "test": "t"}, "stop.test"),
])
def test_a_bad_stop_table_names_its_key(stop, key):
    with pytest.raises(ScenarioError) as err:
        stopping.parse(stop, "sweep.toml", 24, 2)
    assert err.value.key == key and "sweep.toml" in str(err.value)


def test_compare_needs_two_variants_and_the_rule_needs_samples():
    with pytest.raises(ScenarioError, match="two or more scenarios"):
        stopping.parse({"compare": ["m"]}, "sweep.toml", 24, 1)
    with pytest.raises(ScenarioError, match=r"\[sample\] count > 0"):
        stopping.parse({"compare": ["m"]}, "sweep.toml", 0, 2)


STOPPING = """
name = "stopping"
scenarios = ["openloop_presliding", "{other}"]
[stop]  # the question first: does the harder drive move further?
compare = ["x.peak_abs_pos_m"]
min_samples = 8
round = 4
[sample]
count = 12
seed = 5
uniform."layout.axes.x.friction.F_c" = {{relative = 0.05}}
[set]
duration_s = 0.25
"""


def test_a_sweep_stops_at_the_look_that_answers_and_all_cases_runs_the_rest(tmp_path):
    # The second variant drives 1.2 N instead of 1 N: it moves further in every pair of draws.
    other = tmp_path / "harder.toml"
    other.write_text(scenario.resolve_path("openloop_presliding").read_text()
                     .replace("amplitude_n = 1.0", "amplitude_n = 1.2").replace('name = "openloop_presliding"',
                                                                                'name = "harder"'))
    path = tmp_path / "sweep.toml"
    path.write_text(STOPPING.format(other=other.name))
    with pytest.raises(ScenarioError) as err:  # a metric the runs do not report
        spec_mod.load(_bad(tmp_path, path, "x.peak_abs_pos_m", "x.peak_pos_m"))
    assert err.value.key == "stop.compare" and "x.peak_abs_pos_m" in str(err.value)
    spec = spec_mod.load(path)
    out = tmp_path / "out"
    result = driver.run_sweep(spec, out, jobs=1, progress=False)
    assert result.cases == 24 and result.ran == 16  # 8 samples x 2 variants: the first look answers
    d = result.stop
    assert d.decided and d.look == 1 and d.samples == 8 and d.cases == 16
    assert d.results[0]["verdict"] == "openloop_presliding lower than harder"  # 1 N moves less than 1.2 N
    db = sqlite3.connect(out / "results.sqlite")
    stored = json.loads(dict(db.execute("SELECT key, value FROM sweep"))["stop"])
    assert db.execute("SELECT COUNT(*) FROM cases").fetchone()[0] == 16 and stored["decided"]
    db.close()
    again = driver.run_sweep(spec, out, jobs=1, progress=False)  # resumed: decided from what is stored
    assert again.ran == 0 and again.stop.decided and again.stop.cases == 16
    every = driver.run_sweep(spec, out, jobs=1, progress=False, all_cases=True)
    assert every.ran == 8 and every.skipped == 16 and every.stop is None
    db = sqlite3.connect(out / "results.sqlite")
    assert "stop" not in dict(db.execute("SELECT key, value FROM sweep"))  # no verdict it did not make
    db.close()


def _bad(tmp_path, path, old, new):
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace(f'compare = ["{old}"]', f'compare = ["{new}"]'))
    return bad
