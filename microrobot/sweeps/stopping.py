"""A sweep's stop rule (`[stop]` in a sweep file): run the samples in rounds and stop when the sweep's
question is answered, instead of running every case.

    [stop]
    compare = ["worst_placement_error_x_m"]   # does each variant differ from the first on these?
    test = "wilcoxon"  # or "t": the paired test (compare only; default wilcoxon)
    # or: half_width = {"worst_placement_error_x_m" = 2e-8}   # how well is each variant's mean known?
    alpha = 0.05       # the error rate the whole sequence of looks keeps (default 0.05)
    min_samples = 8    # the first look, after this many samples (every variant, every grid value)
    round = 8          # then a look after every this many more, up to sample.count

Two questions:

- `compare`: each variant against the first, paired case by case (the same grid values and draws),
  on each named metric, by a two-sided test of the paired differences: `test = "wilcoxon"` (the
  default), the signed-rank test `compare`'s report uses, which assumes nothing of their
  distribution but cannot go below p = 2/2^n with n pairs (8 pairs all one way: 0.0078); or
  `test = "t"`, Student's paired t-test, which takes the differences as normal and so decides from
  3 or 4 pairs when they are large and consistent. Decided when every comparison's p is below alpha / (looks x
  comparisons): Bonferroni over every look the rule may take and every comparison, so that however
  many looks it takes, the chance of declaring a difference that is not there stays below alpha (a
  rule that tested every look at alpha would declare one more often than that). It is
  conservative: the looks are correlated, and a group-sequential boundary would stop sooner, but it
  needs no assumption on the metric's distribution.
- `half_width`: the two-sided (1 - alpha) Student-t interval of each variant's mean of each named
  metric narrower than the half-width given (SI units, as the metric). Decided when every one is.

Undecided at the last look (sample.count samples): the sweep ends having run every case, and the
decision says so with its p-values or widths. Only cases that ended ok count; a pair counts when
both its cases did.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from microrobot.schema.params import ScenarioError
from microrobot.sweeps.statistics import mean_half_width, paired_t, paired_wilcoxon

KEYS = ("compare", "test", "half_width", "alpha", "min_samples", "round")
TESTS = {"wilcoxon": paired_wilcoxon, "t": paired_t}  # test = name -> p of the paired differences (or None)


@dataclasses.dataclass(frozen=True)
class StopRule:
    compare: tuple[str, ...]  # metrics the variants are compared on (paired), or ()
    test: str  # the paired test (TESTS)
    half_width: dict  # metric -> the largest half-width of a variant's mean's interval (SI), or {}
    alpha: float
    min_samples: int
    round: int
    samples: int  # sample.count: the last look

    def looks(self) -> list[int]:
        """The sample counts after which the rule looks, the last one sample.count."""
        out = list(range(self.min_samples, self.samples, self.round))
        return out + [self.samples]

    def metrics(self) -> list[str]:
        return list(self.compare) or list(self.half_width)


def parse(raw, src: str, sample_count: int, n_variants: int) -> StopRule | None:
    """The `[stop]` table of a sweep file (None if absent); ScenarioError names the file and the key."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ScenarioError(src, "stop", "a table", raw)
    for key in raw:
        if key not in KEYS:
            raise ScenarioError(src, f"stop.{key}", f"one of {', '.join(KEYS)}", key)
    if ("compare" in raw) == ("half_width" in raw):
        raise ScenarioError(src, "stop", "exactly one of compare (metrics the variants are compared on) or "
                                         "half_width (metric -> the largest half-width of a mean's interval)",
                            sorted(raw))
    if not sample_count:
        raise ScenarioError(src, "stop", "a sweep with [sample] count > 0 (the rule looks after rounds of samples)",
                            sample_count)
    compare, half = (), {}
    if "compare" in raw:
        c = raw["compare"]
        if not isinstance(c, list) or not c or not all(isinstance(m, str) for m in c) or len(set(c)) != len(c):
            raise ScenarioError(src, "stop.compare", "a non-empty array of distinct metric names", c)
        if n_variants < 2:
            raise ScenarioError(src, "stop.compare", "a sweep of two or more scenarios (variants to compare)",
                                n_variants)
        compare = tuple(c)
    else:
        h = raw["half_width"]
        if not isinstance(h, dict) or not h or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                for v in h.values()):
            raise ScenarioError(src, "stop.half_width", "a table metric -> a finite half-width > 0 (SI)", h)
        half = {k: float(v) for k, v in h.items()}
    test = raw.get("test", "wilcoxon")
    if test not in TESTS or "half_width" in raw and "test" in raw:
        raise ScenarioError(src, "stop.test", f"one of {', '.join(TESTS)}, with compare", test)
    alpha = raw.get("alpha", 0.05)
    if not isinstance(alpha, (int, float)) or isinstance(alpha, bool) or not 0 < alpha < 1:
        raise ScenarioError(src, "stop.alpha", "a number in (0, 1)", alpha)
    first, step = raw.get("min_samples", 2), raw.get("round", 1)
    for key, v, lo in (("min_samples", first, 2), ("round", step, 1)):
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= sample_count:
            raise ScenarioError(src, f"stop.{key}", f"an integer in [{lo}, sample.count = {sample_count}]", v)
    return StopRule(compare, test, half, float(alpha), first, step, sample_count)


@dataclasses.dataclass
class Decision:
    decided: bool
    samples: int  # the samples run when it was decided (or the last look)
    cases: int  # the cases stored then
    look: int  # which look (1-based) of how many
    looks: int
    threshold: float  # a p below this decides (compare), or the half-widths wanted (half_width: nan)
    results: list  # per comparison or interval: dicts (see decide)

    def summary(self) -> str:
        """One line: the verdict, the cases used, and each comparison's or interval's numbers."""
        head = (f"{'decided' if self.decided else 'not decided'} after {self.samples} samples ({self.cases} cases, "
                f"look {self.look} of {self.looks})")
        parts = []
        for r in self.results:
            if "p" in r:
                p = "untestable" if r["p"] is None else f"p = {r['p']:.2g}"
                parts.append(f"{r['metric']}: {r['verdict']} ({r['pairs']} pairs, {p}, "
                             f"decides below {self.threshold:.2g})")
            else:
                parts.append(f"{r['metric']} of {r['variant']}: mean {r['mean']:.4g} ± {r['half_width']:.2g} "
                             f"(wanted ± {r['wanted']:.2g}, {r['n']} cases)")
        return head + ": " + "; ".join(parts)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def decide(rule: StopRule, variants: list[str], rows: list[dict], samples: int, look: int) -> Decision:
    """The rule's verdict on the stored cases. rows: one per case, with `variant` (as listed in the
    sweep file), `pair` (the same key on every variant for the same grid values and draws), `status`
    and the metrics by name; variants: the sweep's variants, the first the reference."""
    ok = [r for r in rows if r["status"] == "ok"]
    n_looks = len(rule.looks())
    results = []
    if rule.compare:
        threshold = rule.alpha / (n_looks * len(rule.compare) * (len(variants) - 1))
        by = {(r["variant"], r["pair"]): r for r in ok}
        ref = variants[0]
        for v in variants[1:]:
            for m in rule.compare:
                pairs = [(by[(ref, k)].get(m), r.get(m)) for (var, k), r in by.items() if var == v and (ref, k) in by]
                pairs = [(a, b) for a, b in pairs if _finite(a) and _finite(b)]
                a, b = (np.array([p[i] for p in pairs], float) for i in (0, 1))
                p = TESTS[rule.test](a, b)
                if p is not None and p < threshold:
                    verdict = f"{v} lower than {ref}" if np.median(a - b) > 0 else f"{ref} lower than {v}"
                else:
                    verdict = f"{v} and {ref} not told apart"
                results.append({"metric": m, "variant": v, "reference": ref, "pairs": len(pairs), "p": p,
                                "mean_reference": float(a.mean()) if len(a) else None,
                                "mean_variant": float(b.mean()) if len(b) else None, "verdict": verdict,
                                "decided": p is not None and p < threshold})
    else:
        threshold = math.nan
        for v in variants:
            for m, wanted in rule.half_width.items():
                x = np.array([r.get(m) for r in ok if r["variant"] == v and _finite(r.get(m))], float)
                hw = mean_half_width(x, rule.alpha)
                results.append({"metric": m, "variant": v, "n": len(x), "mean": float(x.mean()) if len(x) else math.nan,
                                "half_width": hw, "wanted": wanted, "decided": hw <= wanted})
    return Decision(all(r["decided"] for r in results), samples, len(rows), look, n_looks, threshold, results)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
