#!/usr/bin/env python3
"""Rerun the commands behind README.md's numbers and check each number against what comes back.

Every number README.md quotes from a run is a claim in scripts/readme_numbers.toml: the text as it
stands on the page, where it comes from (a shipped scenario with --set overrides, or a shipped
sweep), the key in metrics.json (or the sweep metric and statistic over its cases), and the value
with the spread it is quoted to (`value` +- `tolerance`, or a bound `max` / `min`, or `is_null`).

    .venv/bin/python scripts/readme_numbers.py            # every claim (the sweeps take minutes)
    .venv/bin/python scripts/readme_numbers.py --fast     # only the claims marked fast (seconds)
    .venv/bin/python scripts/readme_numbers.py --out DIR  # keep the runs in DIR
    .venv/bin/python scripts/readme_numbers.py --sweeps-in DIR  # sweeps already run: DIR/sweep_NAME
    .venv/bin/python scripts/readme_numbers.py --only insertion_gantry  # only the claims on these scenarios

Prints one line per claim (ok / FAIL, the quoted text, what the run gave) and exits 1 if any claim
is not reproduced. tests/test_readme_numbers.py checks the fast ones and that every claim's text
is on the page.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLAIMS = REPO / "scripts" / "readme_numbers.toml"
STATS = ("mean", "std", "min", "max", "p2.5", "p97.5", "passed", "cases", "stop_p", "wilcoxon_p")


@dataclasses.dataclass(frozen=True)
class Claim:
    text: str  # as it stands in README.md
    metric: str  # metrics.json: "metrics.<name>", "summary.<name>", "contacts.<monitor>.<name>", "parts.<k>.<name>"
    # (k: the part's number in the printed table, from 1); a sweep: a metric
    scenario: str = ""  # a shipped scenario (or a sweep file's variant, with `sweep`)
    set: tuple[tuple[str, object], ...] = ()  # --set overrides of the run
    sweep: str = ""  # a shipped sweep name (scenarios/sweeps/NAME.toml)
    stat: str = ""  # with a sweep: a statistic over the variant's cases (STATS)
    where: tuple[tuple[str, object], ...] = ()  # with a sweep: only the cases with these parameter values
    stopped: bool = False  # with a sweep: as its [stop] rule ends it (otherwise every case: --all-cases);
    # stat "stop_p": the largest p of the rule's comparisons of this variant; "wilcoxon_p": the report's
    # paired test of this variant against the sweep's other one (exactly two variants) on the metric
    value: float | None = None  # quoted value, SI, within +- tolerance
    tolerance: float = 0.0
    max: float | None = None  # or a bound
    min: float | None = None
    is_null: bool = False  # or: the metric is null (e.g. never settled)
    fast: bool = False  # checked by the test suite
    status: str = "ok"  # a run's claim holds only if the run ended so (metrics.json status): a crashed or
    # stopped run's numbers reproduce nothing (a sweep's cases: their `passed`/statistics say it)

    def judge_run(self, status: str, got) -> bool:
        """A run's claim: the run ended with the claimed status and the metric is as quoted."""
        return status == self.status and self.judge(got)

    def judge(self, got) -> bool:
        if self.is_null:
            return got is None
        if got is None or (isinstance(got, float) and math.isnan(got)):
            return False
        ok = True
        if self.value is not None:
            ok &= abs(got - self.value) <= self.tolerance
        if self.max is not None:
            ok &= got <= self.max
        if self.min is not None:
            ok &= got >= self.min
        return bool(ok)

    def quoted(self) -> str:
        if self.is_null:
            return "null"
        parts = []
        if self.value is not None:
            parts.append(f"{self.value:.6g} +- {self.tolerance:.3g}")
        if self.max is not None:
            parts.append(f"<= {self.max:.6g}")
        if self.min is not None:
            parts.append(f">= {self.min:.6g}")
        return ", ".join(parts)


def load_claims(path: Path = CLAIMS) -> list[Claim]:
    raw = tomllib.loads(path.read_text())
    fields = {f.name for f in dataclasses.fields(Claim)}
    claims = []
    for i, entry in enumerate(raw.get("claim", [])):
        unknown = set(entry) - fields
        if unknown:
            raise SystemExit(f"error: {path}: claim {i + 1}: unknown keys {sorted(unknown)}")
        entry = dict(entry)
        entry["set"] = tuple(sorted(entry.get("set", {}).items()))
        entry["where"] = tuple(sorted(entry.get("where", {}).items()))
        c = Claim(**entry)
        if not c.scenario:
            raise SystemExit(f"error: {path}: claim {i + 1} ({c.text!r}): needs `scenario` (with `sweep`: the variant)")
        if c.sweep and c.stat not in STATS:
            raise SystemExit(f"error: {path}: claim {i + 1} ({c.text!r}): `stat` must be one of {STATS}")
        if c.value is None and c.max is None and c.min is None and not c.is_null:
            raise SystemExit(f"error: {path}: claim {i + 1} ({c.text!r}): needs value, max, min or is_null")
        claims.append(c)
    return claims


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):  # an inline table, as in --set 'task.parts=[{slot = "0_0", site = "a"}]'
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _lookup(record: dict, dotted: str):
    """metrics.json value at "section.rest": the rest is one key (metric names contain dots) or, under
    contacts, "monitor.key"; under parts, "k.key" (k from 1)."""
    section, _, rest = dotted.partition(".")
    table = record.get(section) or {}
    if section == "parts":
        k, _, key = rest.partition(".")
        return table[int(k) - 1].get(key) if 0 < int(k) <= len(table) else None
    if section == "contacts":
        monitor, _, key = rest.partition(".")
        return (table.get(monitor) or {}).get(key)
    return table.get(rest)


def run_scenario(name: str, overrides, out: Path) -> dict:
    import json

    args = [sys.executable, "-m", "microrobot", "run", name, "--no-record", "--out", str(out)]
    for k, v in overrides:
        args += ["--set", f"{k}={_toml_value(v)}"]
    subprocess.run(args, cwd=REPO, check=False, capture_output=True, text=True)
    return json.loads((out / "metrics.json").read_text())


def sweep_stat(db_path: Path, variant: str, metric: str, stat: str, where=()):
    db = sqlite3.connect(db_path)
    if stat == "wilcoxon_p":  # as `compare`'s report pairs them: the same index within each variant
        from microrobot.sweeps.statistics import paired_wilcoxon

        rows = db.execute("SELECT c.idx, c.variant, m.value FROM cases c JOIN metrics m ON m.case_id = c.case_id "
                          "WHERE m.name = ? AND c.status = 'ok'", (metric,)).fetchall()
        variants = sorted({v for _, v, _ in rows}, key=lambda v: v != variant)
        per = int(db.execute("SELECT COUNT(*) FROM cases").fetchone()[0]) // len(variants)
        by = {(v, idx % per): x for idx, v, x in rows if x is not None}
        keys = sorted(k for v, k in by if v == variants[0] and (variants[1], k) in by)
        return paired_wilcoxon([by[(variants[0], k)] for k in keys], [by[(variants[1], k)] for k in keys])
    if stat == "stop_p":
        stop = json.loads(dict(db.execute("SELECT key, value FROM sweep")).get("stop") or "null")
        ps = [r["p"] for r in (stop or {}).get("results", []) if variant in (r["variant"], r["reference"])
              and (metric in ("", r["metric"]))]
        return max(ps) if ps and None not in ps else None
    cases = db.execute("SELECT case_id, variant, passed FROM cases").fetchall()
    mine = [(cid, passed) for cid, v, passed in cases if Path(str(v)).stem == variant or v == variant]
    for name, value in where:
        keep = {cid for cid, v in db.execute("SELECT case_id, value FROM params WHERE name = ?", (name,))
                if v == value}
        mine = [(cid, passed) for cid, passed in mine if cid in keep]
    if stat == "cases":
        return float(len(mine))
    if stat == "passed":
        return float(sum(1 for _, p in mine if p))
    values = []
    for cid, _ in mine:
        row = db.execute("SELECT value FROM metrics WHERE case_id = ? AND name = ?", (cid, metric)).fetchone()
        if row is not None and row[0] is not None:
            values.append(abs(row[0]))  # worst errors are magnitudes; every swept metric quoted is >= 0
    if not values:
        return None
    if stat in ("p2.5", "p97.5"):  # the 95 % interval's ends: percentiles of the cases (linear interpolation)
        return float(np.percentile(values, float(stat[1:])))
    return {"mean": statistics.fmean(values), "std": statistics.stdev(values) if len(values) > 1 else 0.0,
            "min": min(values), "max": max(values)}[stat]


def _sweep_dir(c: Claim) -> str:
    """Where a sweep claim's sweep is (or is run): sweep_NAME, every case; sweep_NAME_stopped, as its
    stop rule ends it."""
    return f"sweep_{c.sweep}" + ("_stopped" if c.stopped else "")


def check(claims: list[Claim], out_dir: Path, log=print, sweeps_in: Path | None = None) -> list[tuple[Claim, object, bool]]:
    """Run what the claims need (each run or sweep once; a sweep found in sweeps_in is read, not rerun)
    and judge every claim."""
    runs: dict[tuple, dict] = {}
    sweeps: dict[str, Path] = {}
    if sweeps_in is not None:
        sweeps = {_sweep_dir(c): sweeps_in / _sweep_dir(c) / "results.sqlite" for c in claims
                  if c.sweep and (sweeps_in / _sweep_dir(c) / "results.sqlite").exists()}
    results = []
    for c in claims:
        if c.sweep:
            if _sweep_dir(c) not in sweeps:
                dest = out_dir / _sweep_dir(c)
                subprocess.run([sys.executable, "-m", "microrobot", "sweep",
                                str(REPO / "scenarios" / "sweeps" / f"{c.sweep}.toml"), "--out", str(dest)]
                               + ([] if c.stopped else ["--all-cases"]),
                               cwd=REPO, check=False, capture_output=True, text=True)
                sweeps[_sweep_dir(c)] = dest / "results.sqlite"
            got = sweep_stat(sweeps[_sweep_dir(c)], c.scenario, c.metric, c.stat, c.where)
        else:
            key = (c.scenario, repr(c.set))  # a set may hold arrays of tables (task.parts): not hashable
            if key not in runs:
                runs[key] = run_scenario(c.scenario, c.set, out_dir / f"run_{len(runs)}_{c.scenario}")
            got = _lookup(runs[key], c.metric)
        status = runs[(c.scenario, repr(c.set))].get("status") if not c.sweep else None
        ok = c.judge(got) if c.sweep else c.judge_run(status, got)
        results.append((c, got, ok))
        ended = "" if c.sweep or status == c.status else f" (the run ended {status!r}, claimed {c.status!r})"
        log(f"{'ok  ' if ok else 'FAIL'}  {c.text!r}: {c.sweep or c.scenario} {c.stat} {c.metric} = {got!r} "
            f"(quoted {c.quoted()}){ended}")
    return results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fast", action="store_true", help="only the claims marked fast")
    p.add_argument("--out", help="keep the runs here (default: a temporary directory)")
    p.add_argument("--sweeps-in", metavar="DIR", help="read the sweeps from DIR/sweep_NAME/ where they exist")
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="only the claims on these scenarios (or sweeps)")
    args = p.parse_args(argv)
    claims = [c for c in load_claims() if (c.fast or not args.fast)
              and (not args.only or c.scenario in args.only or c.sweep in args.only)]
    readme = (REPO / "README.md").read_text()
    missing = [c.text for c in claims if c.text not in readme]
    for text in missing:
        print(f"FAIL  {text!r} is not in README.md")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        results = check(claims, out, sweeps_in=Path(args.sweeps_in) if args.sweeps_in else None)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            results = check(claims, Path(tmp), sweeps_in=Path(args.sweeps_in) if args.sweeps_in else None)
    bad = sum(1 for _, _, ok in results if not ok) + len(missing)
    print(f"{len(results) - bad} of {len(results)} claims reproduced" if not bad else f"{bad} claims NOT reproduced")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
