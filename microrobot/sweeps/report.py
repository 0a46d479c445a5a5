"""`microrobot compare DIR...`: a sweep report a designer decides from (report.md with PNG plots).

Reads each sweep directory's results.sqlite (store.py) and writes, into the first directory (or
--out):

- per variant (a base scenario: a layout on a task; named as in sweep.csv, store.variant_labels),
  the number of cases, failures, the pass rate with its 95 % Wilson confidence interval, and every
  pass/fail metric's mean, spread and range;
- against the swept values: for every grid key, a table and a plot (vs_<key>.png) of each pass/fail
  metric against the key's values, per variant: mean and [min, max] over the samples (and every
  other grid value), how many cases meet the metric's bound and how many pass;
- the variants compared, paired case by case (the same draws): the ratio of their means and a
  Wilcoxon signed-rank test of the paired differences;
- distributions: one plot per pass/fail metric, the variants side by side (dist_<metric>.png):
  counts as bars at integer positions for a metric of whole numbers, histograms on common bins
  otherwise, and a note where a variant's values do not spread;
- a pass/fail map over the first two grid parameters (passmap_<variant>.png);
- which parameters matter for each pass/fail metric, over every varied parameter: Spearman's rank
  correlation with a permutation p-value, corrected for testing every parameter (Holm), and a
  verdict: the parameters that can be told from chance, or that none can; Borgonovo's
  moment-independent delta (SALib's `delta`, which takes the sweep's own random or grid samples,
  where Sobol and Morris need sampling designs of their own) where there are enough cases for it.

Seeds (a key whose last part is `seed`, such as `sensors.seed`) are realizations, not a quantity:
they are neither ranked nor tabulated against their values.

Needs matplotlib, scipy and SALib (`pip install -e '.[report]'`, in `dev`). Values in SI; tables
and plots show um, uN, ms and mrad where the metric's unit says m, N, s or rad.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import sqlite3
from pathlib import Path

import numpy as np

from microrobot.sweeps.statistics import PERMUTATIONS, holm, paired_wilcoxon, spearman_permutation, wilson
from microrobot.sweeps.store import FILE, variant_labels

MIN_SENSITIVITY_CASES = 8  # fewer successful cases than this: no sensitivity ranking (too few to say)
MIN_DELTA_CASES = 30  # SALib's delta bins the samples (>= 10 per bin, 3 bins): fewer and it cannot estimate
ALPHA = 0.05  # family-wise error rate of the "told from chance" verdicts (Holm over a table's parameters)
CHANCE = "cannot be told from chance"


class ReportError(Exception):
    """A directory cannot be reported on (one line, exit 2)."""


def _read(d: Path) -> dict:
    path = d / FILE
    if not path.is_file():
        raise ReportError(f"{d}: expected a sweep directory with {FILE} (microrobot sweep SWEEP_FILE --out {d})")
    db = sqlite3.connect(path)
    try:
        info = dict(db.execute("SELECT key, value FROM sweep"))
        cases = db.execute("SELECT case_id, variant, sample, status, message, passed, idx FROM cases "
                           "ORDER BY idx").fetchall()
        params, metrics = {}, {}
        for cid, name, value in db.execute("SELECT case_id, name, value FROM params"):
            params.setdefault(cid, {})[name] = value
        for cid, name, value in db.execute("SELECT case_id, name, value FROM metrics"):
            metrics.setdefault(cid, {})[name] = value
    except sqlite3.DatabaseError as exc:
        raise ReportError(f"{path}: not a sweep results store ({exc})") from None
    finally:
        db.close()
    import tomllib

    try:
        spec = tomllib.loads(info.get("text", ""))
    except tomllib.TOMLDecodeError as exc:
        raise ReportError(f"{path}: the stored sweep file is not TOML ({exc})") from None
    return {"dir": d, "info": info, "spec": spec, "cases": cases, "params": params, "metrics": metrics}


def _cases_per_variant(spec: dict) -> int:
    """Grid combinations x samples: how many cases each variant has (case idx = variant * this + j)."""
    n = 1
    for v in spec.get("grid", {}).values():
        n *= len(v) if isinstance(v, list) else len(v["scale"]) if "scale" in v else int(v.get("count", 1))
    return n * max(1, int(spec.get("sample", {}).get("count", 0) or 0))


def _display(metric: str) -> tuple[float, str]:
    if metric.endswith("_m"):
        return 1e6, "um"
    if metric.endswith("_n"):
        return 1e6, "uN"
    if metric.endswith("_s"):
        return 1e3, "ms"
    if metric.endswith("_rad"):
        return 1e3, "mrad"
    return 1.0, ""


def _criteria(spec: dict) -> list[tuple[str, float | None, float | None]]:
    return [(m, b.get("min"), b.get("max")) for m, b in spec.get("pass", {}).items()]


def is_seed(key: str) -> bool:
    """A seed (a realization of noise or draws): no order, so neither ranked nor tabulated."""
    return key.rsplit(".", 1)[-1] == "seed"


def _within(value, lo, hi) -> bool:
    return (isinstance(value, (int, float)) and math.isfinite(value) and (lo is None or value >= lo)
            and (hi is None or value <= hi))


def _values(rows, m: str) -> np.ndarray:
    """Metric m of the rows that have a finite value of it, in SI."""
    vals = np.array([r["metrics"][m] for r in rows if isinstance(r["metrics"].get(m), (int, float))], float)
    return vals[np.isfinite(vals)]


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _mark(k: int, n: int) -> str:
    return f"{k}/{n}" + (" all pass" if n and k == n else " all fail" if n and k == 0 else "")


def write_report(dirs: list[Path], out: Path | None = None) -> Path:
    """Write report.md and its PNGs; returns the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = [_read(Path(d)) for d in dirs]
    out = Path(out) if out else Path(dirs[0])
    out.mkdir(parents=True, exist_ok=True)
    criteria = list(dict.fromkeys(c for s in sweeps for c in _criteria(s["spec"])))
    metrics_shown = list(dict.fromkeys(c[0] for c in criteria))
    if not metrics_shown:  # no criteria: the first few metrics the cases have
        names = list(dict.fromkeys(n for s in sweeps for d in s["metrics"].values() for n in d))
        metrics_shown = names[:6]
    bounds = {m: (lo, hi) for m, lo, hi in criteria}
    # Rows: one per case, with its variant label as sweep.csv names it (and the sweep's name when
    # several are compared) and its pairing key (the same grid values and draws on every variant).
    rows = []
    for si, s in enumerate(sweeps):
        labels = variant_labels(c[1] for c in s["cases"])
        per = _cases_per_variant(s["spec"])
        for cid, variant, sample, status, message, passed, idx in s["cases"]:
            label = labels[variant] if len(sweeps) == 1 else f"{s['info'].get('name', s['dir'].name)}: {labels[variant]}"
            rows.append({"variant": label, "status": status, "message": message, "passed": passed,
                         "params": s["params"].get(cid, {}), "metrics": s["metrics"].get(cid, {}),
                         "grid": list(s["spec"].get("grid", {})), "sample": sample,
                         "pair": (si, int(idx) % per if per else int(idx))})
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    lines = [f"# Sweep report: {', '.join(s['info'].get('name', s['dir'].name) for s in sweeps)}", ""]
    for s in sweeps:
        i = s["info"]
        lines.append(f"- `{s['dir']}`: {len(s['cases'])} cases from `{i.get('file', '?')}`"
                     + (f"; last run: {i['last_cases_run']} cases with {i['last_jobs']} job(s) in "
                        f"{float(i['last_wall_s']):.1f} s" if "last_wall_s" in i else ""))
    if criteria:
        lines += ["", "Pass/fail: " + "; ".join(
            f"`{m}`" + (f" >= {lo:g}" if lo is not None else "") + (f" <= {hi:g}" if hi is not None else "")
            for m, lo, hi in criteria) + " (and the run ends ok)."]
    lines += ["", "Values are shown in um, uN, ms and mrad where a metric's name ends in _m, _n, _s or _rad "
              "(the stores and sweep.csv keep SI)."]

    lines += stop_lines(sweeps)

    # --- per variant ---------------------------------------------------------------------------
    lines += ["", "## Per variant", "", "| variant | cases | failed runs | passed | pass rate (95 % CI) |"
              + "".join(f" {m} mean ± std [min, max] |" for m in metrics_shown),
              "|---|---|---|---|---|" + "---|" * len(metrics_shown)]
    for v in variants:
        vr = [r for r in rows if r["variant"] == v]
        n, failed = len(vr), sum(r["status"] != "ok" for r in vr)
        k = sum(r["passed"] == 1 for r in vr)
        lo, hi = wilson(k, n)
        cells = []
        for m in metrics_shown:
            scale, unit = _display(m)
            vals = _values(vr, m) * scale
            std = vals.std(ddof=1) if len(vals) > 1 else 0.0  # the sample standard deviation
            missing = _missing(vr, m)
            cells.append((f"{_fmt(vals.mean())} ± {std:.2g} [{_fmt(vals.min())}, {_fmt(vals.max())}] {unit}"
                          + (f" ({missing})" if missing else "")) if len(vals) else f"– ({missing})")
        rate = f"{k / n:.0%} ({lo:.0%}–{hi:.0%})" if criteria else "–"
        lines.append(f"| {v} | {n} | {failed} | {k if criteria else '–'} | {rate} |" + "".join(f" {c} |" for c in cells))
    fails = [r for r in rows if r["status"] != "ok"]
    if fails:
        lines += ["", "Failed runs (first 10):", ""] + [f"- {r['variant']}: {r['message']}" for r in fails[:10]]

    # --- against the swept values --------------------------------------------------------------
    grid = list(dict.fromkeys(g for r in rows for g in r["grid"]))
    if grid:
        lines += ["", "## Against the swept values"]
        for g in grid:
            lines += grid_key_lines(rows, variants, g, metrics_shown, bounds, sweeps, out, plt)

    # --- the variants compared -----------------------------------------------------------------
    if len(variants) >= 2:
        lines += ["", "## The variants compared, case by case", ""] + paired_lines(rows, variants, metrics_shown)

    # --- distributions -------------------------------------------------------------------------
    lines += ["", "## Distributions", ""]
    for m in metrics_shown:
        name, notes = _distribution_plot(rows, variants, m, bounds.get(m), out, plt)
        lines.append(f"![{m}]({name})")
        lines += [""] + notes if notes else []
        lines.append("")

    # --- pass/fail map -------------------------------------------------------------------------
    mapped = [g for g in grid if not is_seed(g)]
    if criteria and len(mapped) >= 2:
        gx, gy = mapped[0], mapped[1]
        facet = mapped[2] if len(mapped) >= 3 else None
        predicted = any("analysis_stable" in r["metrics"] for r in rows)
        lines += ["", f"## Pass/fail map over `{gx}` × `{gy}`" + (f", one per `{facet}`" if facet else ""), "",
                  "Each cell: the fraction of its cases that pass (over every other swept value and sample)."
                  + (" Cells the linearized analysis (`microrobot analyze`) calls unstable are hatched: where "
                     "they pass, or fail without it, the simulation differs from the linear prediction "
                     "(encoder quantization, saturation, the nonlinear friction)." if predicted else "")]
        for v in variants:
            vr = [r for r in rows if r["variant"] == v]
            facets = _levels(vr, facet) if facet else [None]
            name = f"passmap_{_safe(v)}.png"
            fig, axes = plt.subplots(1, len(facets), figsize=(4.2 * len(facets) + 1, 3.8), squeeze=False)
            for ax, fv in zip(axes[0], facets):
                fr = [r for r in vr if fv is None or _key_value(r["params"].get(facet))[1] == fv]
                _pass_map(ax, fr, gx, gy, predicted)
                ax.set_title(f"{v}" + (f"\n{facet} = {fv}" if facet else ""), fontsize=9)
            fig.tight_layout()
            fig.savefig(out / name, dpi=100)
            plt.close(fig)
            lines.append(f"![pass map {v}]({name})")
            if facet:
                lines += ["", f"| {v}: {facet} | pass rate | analysis stable |", "|---|---|---|"]
                for fv in facets:
                    fr = [r for r in vr if _key_value(r["params"].get(facet))[1] == fv]
                    k = sum(r["passed"] == 1 for r in fr)
                    st = [r["metrics"].get("analysis_stable") for r in fr if r["metrics"].get("analysis_stable")
                          is not None]
                    lines.append(f"| {fv} | {k}/{len(fr)} | " + (f"{int(sum(st))}/{len(st)}" if st else "–") + " |")

    # --- sensitivity ---------------------------------------------------------------------------
    lines += ["", "## Which parameters matter", ""]
    lines += sensitivity_lines(rows, variants, metrics_shown)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _key_value(v, scale: float = 1.0):
    """A parameter's stored value -> (a sortable number or NaN, its label), the number times scale (the
    key's display unit: _key_display)."""
    x = _num(v) * scale
    if np.isfinite(x):
        return x, f"{x:g}"
    return x, str(v)


def _key_display(key: str, rows) -> tuple[float, str]:
    """A swept key's display unit: the metrics' (_display: uN, um, ms, mrad) where its values are that
    small (every |value| below 1e-2 SI units: 50e-6 N is shown as 50 uN beside forces in uN), else SI."""
    scale, unit = _display(key)
    xs = [abs(_num(r["params"].get(key))) for r in rows if key in r["params"]]
    xs = [x for x in xs if np.isfinite(x)]
    if not unit or not xs or max(xs) >= 1e-2:
        si = next((u for end, u in (("_m", "m"), ("_n", "N"), ("_s", "s"), ("_rad", "rad")) if key.endswith(end)), "")
        return 1.0, si
    return scale, unit


def _missing(rs, m: str) -> str:
    """Why a metric has no value in some of the cases rs: their status, or that the run ended without
    reaching it (a first contact that never came, a settle that never happened)."""
    none = [r for r in rs if not (isinstance(r["metrics"].get(m), (int, float)) and math.isfinite(r["metrics"][m]))]
    if not none:
        return ""
    ended = sorted({r["status"] for r in none})
    why = "not reached in the run" if ended == ["ok"] else "runs that ended " + "/".join(ended)
    return f"none in {len(none)}/{len(rs)}: {why}"


def grid_key_lines(rows, variants, g: str, metrics_shown, bounds, sweeps, out: Path, plt) -> list[str]:
    """One grid key: the table of every shown metric against its values, per variant, and its plot."""
    lines = ["", f"### `{g}`", ""]
    if is_seed(g):
        vals = {r["params"].get(g) for r in rows if g in r["params"]}
        return lines + [f"{len(vals)} seeds: realizations of the noise (or draws), not a quantity with an order; "
                        "their spread is in the per-variant table and the distributions."]
    scaled = [s["spec"]["grid"][g]["scale"] for s in sweeps if isinstance(s["spec"].get("grid", {}).get(g), dict)
              and "scale" in s["spec"]["grid"][g]]
    lines.append("Each row: the cases with that value, over every sample" + (" and every other grid value" if
                 len({k for r in rows for k in r["grid"]}) > 1 else "") + ": each metric's mean [min, max], and "
                 "how many of the cases meet its bound (`within`); `passed`: the cases that pass every "
                 "criterion and end ok." + (f" The values are factors {scaled[0]} on each variant's own value, "
                                             "shown as the values they give." if scaled else ""))
    key_scale, key_unit = _key_display(g, rows)
    head = f"| variant | `{g}`{f' [{key_unit}]' if key_unit else ''} | cases | passed |"
    for m in metrics_shown:
        unit = _display(m)[1]
        head += f" `{m}`{f' [{unit}]' if unit else ''} mean [min, max] |" + (" within |" if m in bounds else "")
    lines += ["", head, "|---|---|---|---|" + "".join("---|---|" if m in bounds else "---|" for m in metrics_shown)]
    series = {}  # variant -> [(x, label, rows)]
    for v in variants:
        vr = [r for r in rows if r["variant"] == v and g in r["params"]]
        groups = {}
        for r in vr:
            x, label = _key_value(r["params"][g], key_scale)
            groups.setdefault(label, (x, []))[1].append(r)
        order = sorted(groups.items(), key=lambda kv: (not np.isfinite(kv[1][0]), kv[1][0], kv[0]))
        series[v] = [(x, label, rs) for label, (x, rs) in order]
        for x, label, rs in series[v]:
            k = sum(r["passed"] == 1 for r in rs)
            cells = f"| {v} | {label} | {len(rs)} | {_mark(k, len(rs)) if bounds else '–'} |"
            for m in metrics_shown:
                scale, _ = _display(m)
                vals = _values(rs, m) * scale
                missing = _missing(rs, m)
                if len(vals):
                    cells += f" {_fmt(vals.mean())} [{_fmt(vals.min())}, {_fmt(vals.max())}]" + (
                        f" ({missing})" if missing else "") + " |"
                else:
                    cells += f" – ({missing}) |"
                if m in bounds:
                    kin = sum(_within(r["metrics"].get(m), *bounds[m]) for r in rs)
                    cells += f" {_mark(kin, len(rs))} |"
            lines.append(cells)
    name = f"vs_{_safe(g)}.png"
    _grid_key_plot(series, g, key_unit, metrics_shown, bounds, out / name, plt)
    lines += ["", f"![{g}]({name})"]
    return lines


def _grid_key_plot(series, g: str, key_unit: str, metrics_shown, bounds, path: Path, plt) -> None:
    """Each metric against the key's values: per variant the mean (line), the range over the samples
    (bar), every case (o: passes every criterion, x: fails), the bounds dashed."""
    numeric = all(np.isfinite(x) for pts in series.values() for x, _, _ in pts)
    xs_all = sorted({x for pts in series.values() for x, _, _ in pts}) if numeric else []
    logx = numeric and len(xs_all) >= 3 and xs_all[0] > 0 and xs_all[-1] / xs_all[0] >= 20
    labels = list(dict.fromkeys(label for pts in series.values() for _, label, _ in pts))
    fig, axes = plt.subplots(len(metrics_shown), 1, figsize=(7.5, 2.6 * len(metrics_shown) + 0.6), sharex=True,
                             squeeze=False)
    for ax, m in zip(axes[:, 0], metrics_shown):
        scale, unit = _display(m)
        kinds = set()
        for j, (v, pts) in enumerate(series.items()):
            colour = f"C{j % 10}"
            xs, means, lows, highs = [], [], [], []
            for x, label, rs in pts:
                pos = x if numeric else labels.index(label) + 0.08 * (j - (len(series) - 1) / 2)
                vals = _values(rs, m) * scale
                if not len(vals):
                    continue
                xs.append(pos)
                means.append(vals.mean())
                lows.append(vals.mean() - vals.min())
                highs.append(vals.max() - vals.mean())
                for r in rs:
                    val = r["metrics"].get(m)
                    if isinstance(val, (int, float)) and math.isfinite(val):
                        # above the mean's square (zorder), which would hide them; no criteria: a plain dot
                        kind = {1: "o", 0: "x"}.get(r["passed"], ".")
                        kinds.add(kind)
                        ax.plot(pos, val * scale, kind, ms=4, alpha=0.8, color="k" if kind == "x" else colour,
                                mfc="none", zorder=4)
            if xs:
                ax.errorbar(xs, means, yerr=[lows, highs], color=colour, marker="s", ms=5, mfc="none", capsize=4,
                            lw=1.2, zorder=3, label=f"{v}: mean, [min, max]")
            for x, label, rs in pts:  # a value whose cases have no number: said at the foot of the axis
                if not len(_values(rs, m)):
                    pos = x if numeric else labels.index(label)
                    ax.annotate("none: " + _missing(rs, m).split(": ", 1)[1], (pos, 0), xycoords=("data", "axes fraction"),
                                xytext=(0, 4), textcoords="offset points", ha="center", va="bottom", fontsize=7,
                                color=colour, rotation=90)
        if m in bounds:
            for b in bounds[m]:
                if b is not None:
                    ax.axhline(b * scale, color="k", ls="--", lw=0.9, label="pass bound")
        for kind, what in (("o", "a case that passes"), ("x", "a case that fails"), (".", "a case")):
            if kind in kinds:
                ax.plot([], [], kind, color="grey", ms=4, label=what)
        ax.margins(x=0.08)
        ax.set_ylabel(f"{m} [{unit}]" if unit else m, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    last = axes[-1, 0]
    if logx:
        last.set_xscale("log")
    if numeric:
        last.set_xticks(xs_all, [f"{x:.3g}" for x in xs_all], rotation=30 if len(xs_all) > 6 else 0)
        last.minorticks_off()
    else:
        last.set_xticks(range(len(labels)), labels, rotation=30 if len(labels) > 6 else 0)
    last.set_xlabel(f"{g} [{key_unit}]" if key_unit else g)
    axes[0, 0].set_title(f"against {g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def stop_lines(sweeps) -> list[str]:
    """Each sweep's stop rule ([stop], stopping.py): its question, its verdict and the cases it used."""
    from microrobot.sweeps.stopping import Decision

    lines = []
    for s in sweeps:
        if not s["info"].get("stop"):
            continue
        d = Decision(**json.loads(s["info"]["stop"]))
        rule = s["spec"].get("stop", {})
        test = {"t": "Student's paired t-test"}.get(rule.get("test"), "paired Wilcoxon signed-rank test")
        question = (f"do the variants differ on {', '.join(f'`{m}`' for m in rule['compare'])} ({test}, alpha "
                    f"{rule.get('alpha', 0.05):g} over every look and comparison)"
                    if "compare" in rule else
                    "is each variant's mean known to " + ", ".join(f"± {v:g} (`{m}`)" for m, v in
                                                                 rule.get("half_width", {}).items()))
        lines += ["", f"## Stop rule: {s['info'].get('name', s['dir'].name)}", "",
                  f"Question: {question}. {d.summary()[0].upper()}{d.summary()[1:]}."]
    return lines


def paired_lines(rows, variants, metrics_shown) -> list[str]:
    """Each variant against the first, case by case (the same grid values and draws): the ratio of
    the means and a Wilcoxon signed-rank test of the paired differences."""
    ref = variants[0]
    lines = [f"Each variant against `{ref}`, over the pairs of cases with the same grid values and draws "
             "(both ended ok): the mean of each, their ratio, and the two-sided Wilcoxon signed-rank test of "
             f"the paired differences (p < {ALPHA:g}: the difference can be told from chance).", "",
             f"| variant | metric | pairs | mean ({ref}) | mean (variant) | {ref} / variant | Wilcoxon p | verdict |",
             "|---|---|---|---|---|---|---|---|"]
    by = {(r["variant"], r["pair"]): r for r in rows if r["status"] == "ok"}
    for v in variants[1:]:
        for m in metrics_shown:
            scale, unit = _display(m)
            pairs = []
            for (var, key), r in by.items():
                other = by.get((ref, key)) if var == v else None
                if other is None:
                    continue
                a, b = other["metrics"].get(m), r["metrics"].get(m)
                if all(isinstance(x, (int, float)) and math.isfinite(x) for x in (a, b)):
                    pairs.append((a, b))
            if not pairs:
                lines.append(f"| {v} | `{m}` | 0 | – | – | – | – | no pairs |")
                continue
            a, b = (np.array(x) for x in zip(*pairs))
            ratio = f"{a.mean() / b.mean():.3g}" if b.mean() != 0 else "–"
            d = a - b
            p = paired_wilcoxon(a, b)
            if p is None:
                verdict = "equal in every pair" if np.all(d == 0) else "too few pairs"
            else:
                verdict = (f"{ref} higher" if np.median(d) > 0 else f"{v} higher") if p < ALPHA else CHANCE
            lines.append(f"| {v} | `{m}` | {len(pairs)} | {_fmt(a.mean() * scale)} {unit} | {_fmt(b.mean() * scale)} "
                         f"{unit} | {ratio} | {'–' if p is None else f'{p:.2g}'} | {verdict} |")
    return lines


def _distribution_plot(rows, variants, m: str, bound, out: Path, plt) -> tuple[str, list[str]]:
    """The variants' values of m side by side; returns the PNG's name and notes for the report."""
    scale, unit = _display(m)
    data = {v: _values([r for r in rows if r["variant"] == v], m) for v in variants}
    data = {v: vals for v, vals in data.items() if len(vals)}
    notes = []
    fig, ax = plt.subplots(figsize=(7, 3.2))
    allv = np.concatenate(list(data.values())) if data else np.array([])
    discrete = len(allv) > 0 and np.all(allv == np.round(allv)) and np.ptp(allv) <= 50
    width = 0.8 / max(1, len(data))
    if discrete:  # counts at integer positions, the variants side by side
        ints = np.arange(int(allv.min()), int(allv.max()) + 1)
        for j, (v, vals) in enumerate(data.items()):
            counts = [(vals == i).sum() for i in ints]
            ax.bar(ints + (j - (len(data) - 1) / 2) * width, counts, width=width, alpha=0.8, color=f"C{j % 10}",
                   label=f"{v} (n = {len(vals)})")
        ax.set_xticks(ints)
        ax.set_xlim(ints[0] - 0.6, ints[-1] + 0.6)
    elif len(allv):  # common bins, as fine as the narrowest spread of a variant needs
        widths = [np.ptp(vals) * scale / max(5, len(vals) // 3) for vals in data.values() if np.ptp(vals) > 0]
        lo_v, hi_v = allv.min() * scale, allv.max() * scale
        width = max(min(widths) if widths else 0.0, (hi_v - lo_v) / 80)
        edges = (np.arange(lo_v, hi_v + width, width) if width > 0 else
                 np.array([lo_v - 0.5 * max(abs(lo_v), 1e-12), hi_v + 0.5 * max(abs(hi_v), 1e-12)]))
        edges = edges if len(edges) >= 2 else np.array([lo_v, lo_v + width])
        for j, (v, vals) in enumerate(data.items()):
            ax.hist(vals * scale, bins=edges, alpha=0.5, color=f"C{j % 10}", edgecolor=f"C{j % 10}",
                    label=f"{v} (n = {len(vals)})")
    for j, (v, vals) in enumerate(data.items()):
        if np.ptp(vals) == 0:
            text = f"{v}: no spread, all {len(vals)} cases {_fmt(vals[0] * scale)}{f' {unit}' if unit else ''}"
            notes.append(f"- `{m}`: {text}")
            ax.text(0.01, 0.97 - 0.08 * j, text, transform=ax.transAxes, fontsize=7, va="top", color=f"C{j % 10}")
    if bound:
        lo, hi = bound
        for b, side in ((lo, -0.5), (hi, 0.5)):  # on a discrete axis between the integers
            if b is not None:
                ax.axvline(b * scale + (side if discrete else 0.0), color="k", ls="--", lw=1,
                           label=f"pass bound ({'>=' if side < 0 else '<='} {b * scale:g})")
    ax.set(xlabel=f"{m} [{unit}]" if unit else m, ylabel="cases", title=m)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    name = f"dist_{_safe(m)}.png"
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name, notes


def sensitivity_lines(rows, variants, metrics_shown) -> list[str]:
    """Per variant and metric, the varied parameters ranked by |Spearman's rho|, each with a permutation
    p-value and that p corrected over the table's parameters (Holm); the verdict names the parameters
    that can be told from chance at ALPHA, or says that none can. Borgonovo's delta (SALib; any shape
    of effect) where there are enough cases for its density estimate."""
    lines = ["Parameters ranked by Spearman's rank correlation with the metric (|rho|: 0 none, 1 a monotone "
             f"function of the parameter). Its p-value is a permutation test ({PERMUTATIONS} shuffles), and "
             "`Holm p` corrects it for testing every parameter of the table (Holm's step-down: the chance that "
             f"any of them looks this strong by luck alone). A parameter is named as mattering only where its "
             f"Holm p is below {ALPHA:g}; otherwise the table's ranking {CHANCE}, whatever its order. Borgonovo's "
             "moment-independent delta with its 95 % bootstrap half-width (SALib; it needs "
             f">= {MIN_DELTA_CASES} cases, its density estimate bins the samples; – where it is not above its "
             "own confidence half-width) catches effects of any shape. Parameters that take one value, and "
             "seeds, are left out.", ""]
    for v in variants:
        vr = [r for r in rows if r["variant"] == v and r["status"] == "ok"]
        keys = sorted({k for r in vr for k, val in r["params"].items() if isinstance(val, (int, float))
                       and not is_seed(k)})
        keys = [k for k in keys if len({r["params"].get(k) for r in vr}) > 1]
        if len(vr) < MIN_SENSITIVITY_CASES or not keys:
            lines += ["", f"- {v}: {len(vr)} finished cases, {len(keys)} varied parameters: no ranking"]
            continue
        X = np.array([[float(r["params"][k]) for k in keys] for r in vr])
        for m in metrics_shown:
            y = np.array([r["metrics"].get(m) if isinstance(r["metrics"].get(m), (int, float)) else np.nan for r in vr],
                         float)
            ok = np.isfinite(y)
            if ok.sum() < MIN_SENSITIVITY_CASES or np.ptp(y[ok]) == 0:
                lines += ["", f"- {v}, `{m}`: constant or too few values: no ranking"]
                continue
            rho, p = spearman_permutation(X[ok], y[ok])
            p_holm = holm(p)
            d = _delta(keys, X[ok], y[ok]) if ok.sum() >= MIN_DELTA_CASES else None
            order = sorted(range(len(keys)), key=lambda i: -abs(np.nan_to_num(rho[i])))
            named = [i for i in order if p_holm[i] < ALPHA]
            if named:
                verdict = (f"Told from chance (Holm p < {ALPHA:g}): " + ", ".join(
                    f"`{keys[i]}` (rho = {rho[i]:+.2f}, Holm p = {p_holm[i]:.2g})" for i in named)
                    + (f"; the other {len(keys) - len(named)} {CHANCE}." if len(keys) > len(named) else "."))
            else:
                top = order[0]
                verdict = (f"The ranking {CHANCE}: no parameter's Holm p is below {ALPHA:g} (the strongest, "
                           f"`{keys[top]}`, rho = {rho[top]:+.2f}, p = {p[top]:.2g}, Holm p = {p_holm[top]:.2g} "
                           f"over {len(keys)} parameters).")
            lines += ["", f"**{v}, `{m}`** ({ok.sum()} cases): {verdict}", "",
                      "| parameter | Spearman rho | permutation p | Holm p | delta ± |", "|---|---|---|---|---|"]
            for i in order:
                resolved = d is not None and np.isfinite(d[0][i]) and d[0][i] > d[1][i]  # above its own noise
                dcell = f"{d[0][i]:.3f} ± {d[1][i]:.3f}" if resolved else "–"
                lines.append(f"| `{keys[i]}` | {rho[i]:+.2f} | {p[i]:.2g} | {p_holm[i]:.2g}"
                             f"{' *' if p_holm[i] < ALPHA else ''} | {dcell} |")
    return lines


def _delta(keys, X, y):
    """SALib's bias-corrected delta and its confidence half-width (NaN where it cannot be estimated)."""
    from SALib.analyze import delta

    problem = {"num_vars": len(keys), "names": keys,
               "bounds": [[float(X[:, i].min()), float(X[:, i].max())] for i in range(len(keys))]}
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            res = delta.analyze(problem, X, y, num_resamples=50, seed=1, print_to_console=False, method="delta")
    except (ValueError, np.linalg.LinAlgError):  # a metric of a few values: no density to estimate
        return None
    key = "delta_balanced" if "delta_balanced" in res else "delta"  # SALib >= 1.5: the bias-corrected one
    return np.asarray(res[key], float), np.asarray(res[f"{key}_conf"], float)


def _levels(rows, key: str) -> list[str]:
    """A grid key's values in the rows, as labels, numbers in order first (then the others by name)."""
    values = {label: x for x, label in (_key_value(r["params"].get(key)) for r in rows if key in r["params"])}
    return sorted(values, key=lambda label: (not np.isfinite(values[label]), np.nan_to_num(values[label]), label))


def _pass_map(ax, rows, gx: str, gy: str, predicted: bool) -> None:
    xs, ys = _levels(rows, gx), _levels(rows, gy)
    frac = np.full((len(ys), len(xs)), np.nan)
    unstable = np.zeros((len(ys), len(xs)), dtype=bool)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            cell = [r for r in rows if _key_value(r["params"].get(gx))[1] == xv
                    and _key_value(r["params"].get(gy))[1] == yv]
            if cell:
                frac[i, j] = sum(r["passed"] == 1 for r in cell) / len(cell)
                unstable[i, j] = predicted and any(r["metrics"].get("analysis_stable") == 0.0 for r in cell)
    ax.imshow(frac, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(xs)), xs, rotation=30, fontsize=8)
    ax.set_yticks(range(len(ys)), ys, fontsize=8)
    for i in range(len(ys)):
        for j in range(len(xs)):
            if unstable[i, j]:
                ax.add_patch(matplotlib_patches().Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="//",
                                                            edgecolor="k", lw=0))
            if np.isfinite(frac[i, j]):
                ax.text(j, i, f"{frac[i, j]:.0%}", ha="center", va="center", fontsize=8)
    ax.set_xlabel(gx, fontsize=8)
    ax.set_ylabel(gy, fontsize=8)


def matplotlib_patches():
    import matplotlib.patches

    return matplotlib.patches


def _num(v) -> float:
    if isinstance(v, (int, float)):
        return float(v)
    try:
        return float(json.loads(v))
    except (TypeError, ValueError):
        return float("nan")


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
