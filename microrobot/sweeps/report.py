"""`microrobot compare DIR...`: a sweep report a designer decides from (report.md with PNG plots).

Reads each sweep directory's results.sqlite (store.py) and writes, into the first directory (or
--out):

- per variant (a base scenario: a layout on a task), the number of cases, failures, the pass rate
  with its 95 % Wilson confidence interval, and every pass/fail metric's mean, spread and range;
- distributions: one histogram per pass/fail metric, the variants overlaid (dist_<metric>.png);
- a pass/fail map over the first two grid parameters (passmap_<variant>.png);
- which parameters matter most for each pass/fail metric, over every varied parameter: Spearman's
  rank correlation (scipy) with its p-value, and Borgonovo's moment-independent delta (SALib's
  `delta`, which takes the sweep's own random or grid samples, where Sobol and Morris need sampling
  designs of their own) where there are enough cases for it.

Needs matplotlib and SALib (`pip install -e '.[report]'`, in `dev`). Values in SI; plots show um,
uN and ms where the metric's unit says m, N or s.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import sqlite3
from pathlib import Path

import numpy as np

from microrobot.sweeps.store import FILE

MIN_SENSITIVITY_CASES = 8  # fewer successful cases than this: no sensitivity ranking (too few to say)
MIN_DELTA_CASES = 30  # SALib's delta bins the samples (>= 10 per bin, 3 bins): fewer and it cannot estimate
Z95 = 1.959963984540054


class ReportError(Exception):
    """A directory cannot be reported on (one line, exit 2)."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a pass rate k/n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _read(d: Path) -> dict:
    path = d / FILE
    if not path.is_file():
        raise ReportError(f"{d}: expected a sweep directory with {FILE} (microrobot sweep SWEEP_FILE --out {d})")
    db = sqlite3.connect(path)
    try:
        info = dict(db.execute("SELECT key, value FROM sweep"))
        cases = db.execute("SELECT case_id, variant, sample, status, message, passed FROM cases ORDER BY idx").fetchall()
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

    spec = tomllib.loads(info.get("text", ""))
    return {"dir": d, "info": info, "spec": spec, "cases": cases, "params": params, "metrics": metrics}


def _label(variant: str) -> str:
    return Path(variant).stem if variant.endswith(".toml") else variant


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


def write_report(dirs: list[Path], out: Path | None = None) -> Path:
    """Write report.md and its PNGs; returns the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = [_read(Path(d)) for d in dirs]
    out = Path(out) if out else Path(dirs[0])
    out.mkdir(parents=True, exist_ok=True)
    criteria = list(dict.fromkeys(c for s in sweeps for c in _criteria(s["spec"])))
    metrics_shown = [c[0] for c in criteria]
    if not metrics_shown:  # no criteria: the first few metrics the cases have
        names = list(dict.fromkeys(n for s in sweeps for d in s["metrics"].values() for n in d))
        metrics_shown = names[:6]
    # Rows: one per case, with its variant label (and the sweep's name when several are compared).
    rows = []
    for s in sweeps:
        for cid, variant, sample, status, message, passed in s["cases"]:
            label = _label(variant) if len(sweeps) == 1 else f"{s['info'].get('name', s['dir'].name)}: {_label(variant)}"
            rows.append({"variant": label, "status": status, "message": message, "passed": passed,
                         "params": s["params"].get(cid, {}), "metrics": s["metrics"].get(cid, {}),
                         "grid": list(s["spec"].get("grid", {}))})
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
            vals = np.array([r["metrics"][m] for r in vr if isinstance(r["metrics"].get(m), (int, float))], float)
            vals = vals[np.isfinite(vals)] * scale
            cells.append(f"{vals.mean():.4g} ± {vals.std():.2g} [{vals.min():.4g}, {vals.max():.4g}] {unit}"
                         if len(vals) else "–")
        rate = f"{k / n:.0%} ({lo:.0%}–{hi:.0%})" if criteria else "–"
        lines.append(f"| {v} | {n} | {failed} | {k if criteria else '–'} | {rate} |" + "".join(f" {c} |" for c in cells))
    fails = [r for r in rows if r["status"] != "ok"]
    if fails:
        lines += ["", "Failed runs (first 10):", ""] + [f"- {r['variant']}: {r['message']}" for r in fails[:10]]

    # --- distributions -------------------------------------------------------------------------
    lines += ["", "## Distributions", ""]
    for m in metrics_shown:
        scale, unit = _display(m)
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for v in variants:
            vals = np.array([r["metrics"][m] for r in rows if r["variant"] == v
                             and isinstance(r["metrics"].get(m), (int, float))], float)
            vals = vals[np.isfinite(vals)] * scale
            if len(vals):
                ax.hist(vals, bins=min(20, max(5, len(vals) // 2)), alpha=0.55, label=f"{v} (n = {len(vals)})")
        for cm, lo, hi in criteria:
            if cm == m:
                for bound in (lo, hi):
                    if bound is not None:
                        ax.axvline(bound * scale, color="k", ls="--", lw=1, label="pass bound")
        ax.set(xlabel=f"{m} [{unit}]" if unit else m, ylabel="cases", title=m)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        name = f"dist_{_safe(m)}.png"
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        lines.append(f"![{m}]({name})")

    # --- pass/fail map -------------------------------------------------------------------------
    grid = list(dict.fromkeys(g for r in rows for g in r["grid"]))
    if criteria and len(grid) >= 2:
        gx, gy = grid[0], grid[1]
        facet = grid[2] if len(grid) >= 3 else None
        predicted = any("analysis_stable" in r["metrics"] for r in rows)
        lines += ["", f"## Pass/fail map over `{gx}` × `{gy}`" + (f", one per `{facet}`" if facet else ""), "",
                  "Each cell: the fraction of its cases that pass (over every other swept value and sample)."
                  + (" Cells the linearized analysis (`microrobot analyze`) calls unstable are hatched: where "
                     "they pass, or fail without it, the simulation differs from the linear prediction "
                     "(encoder quantization, saturation, the nonlinear friction)." if predicted else "")]
        for v in variants:
            vr = [r for r in rows if r["variant"] == v]
            facets = sorted({_num(r["params"].get(facet)) for r in vr}) if facet else [None]
            name = f"passmap_{_safe(v)}.png"
            fig, axes = plt.subplots(1, len(facets), figsize=(4.2 * len(facets) + 1, 3.8), squeeze=False)
            for ax, fv in zip(axes[0], facets):
                fr = [r for r in vr if fv is None or _num(r["params"].get(facet)) == fv]
                _pass_map(ax, fr, gx, gy, predicted)
                ax.set_title(f"{v}" + (f"\n{facet} = {fv:g}" if facet else ""), fontsize=9)
            fig.tight_layout()
            fig.savefig(out / name, dpi=100)
            plt.close(fig)
            lines.append(f"![pass map {v}]({name})")
            if facet:
                lines += ["", f"| {v}: {facet} | pass rate | analysis stable |", "|---|---|---|"]
                for fv in facets:
                    fr = [r for r in vr if _num(r["params"].get(facet)) == fv]
                    k = sum(r["passed"] == 1 for r in fr)
                    st = [r["metrics"].get("analysis_stable") for r in fr if r["metrics"].get("analysis_stable")
                          is not None]
                    lines.append(f"| {fv:g} | {k}/{len(fr)} | " + (f"{int(sum(st))}/{len(st)}" if st else "–") + " |")

    # --- sensitivity ---------------------------------------------------------------------------
    lines += ["", "## Which parameters matter", ""]
    lines += sensitivity_lines(rows, variants, metrics_shown)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def sensitivity_lines(rows, variants, metrics_shown) -> list[str]:
    """Per variant and metric, the varied parameters ranked by Spearman's rank correlation |rho| (scipy;
    monotone effects, meaningful from a few tens of cases), with its p-value, and Borgonovo's delta
    (SALib; any shape of effect) where there are enough cases for its density estimate."""
    from scipy.stats import spearmanr

    lines = [f"Parameters ranked by Spearman's rank correlation with the metric (|rho|: 0 none, 1 a monotone "
             f"function of the parameter), with its p-value (* below 0.05), and Borgonovo's moment-independent "
             f"delta with its 95 % bootstrap half-width (SALib; it needs >= {MIN_DELTA_CASES} cases, its density "
             "estimate bins the samples; – where it is not above its own confidence half-width) for effects of any "
             "shape. Parameters that take one value are left out. "
             "With 24 cases only |rho| above ~0.4 stands out from chance.", ""]
    for v in variants:
        vr = [r for r in rows if r["variant"] == v and r["status"] == "ok"]
        keys = sorted({k for r in vr for k, val in r["params"].items() if isinstance(val, (int, float))})
        keys = [k for k in keys if len({r["params"].get(k) for r in vr}) > 1]
        if len(vr) < MIN_SENSITIVITY_CASES or not keys:
            lines.append(f"- {v}: {len(vr)} finished cases, {len(keys)} varied parameters: no ranking")
            continue
        X = np.array([[float(r["params"][k]) for k in keys] for r in vr])
        for m in metrics_shown:
            y = np.array([r["metrics"].get(m) if isinstance(r["metrics"].get(m), (int, float)) else np.nan for r in vr],
                         float)
            ok = np.isfinite(y)
            if ok.sum() < MIN_SENSITIVITY_CASES or np.ptp(y[ok]) == 0:
                lines.append(f"- {v}, `{m}`: constant or too few values: no ranking")
                continue
            rho = [spearmanr(X[ok, i], y[ok]) for i in range(len(keys))]
            d = _delta(keys, X[ok], y[ok]) if ok.sum() >= MIN_DELTA_CASES else None
            order = sorted(range(len(keys)), key=lambda i: -abs(np.nan_to_num(rho[i][0])))
            lines += ["", f"**{v}, `{m}`** ({ok.sum()} cases)", "", "| parameter | Spearman rho (p) | delta ± |",
                      "|---|---|---|"]
            for i in order:
                r_, p_ = rho[i]
                resolved = d is not None and np.isfinite(d[0][i]) and d[0][i] > d[1][i]  # above its own noise
                dcell = f"{d[0][i]:.3f} ± {d[1][i]:.3f}" if resolved else "–"
                lines.append(f"| `{keys[i]}` | {r_:+.2f} ({p_:.3f}){' *' if p_ < 0.05 else ''} | {dcell} |")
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


def _pass_map(ax, rows, gx: str, gy: str, predicted: bool) -> None:
    xs = sorted({_num(r["params"].get(gx)) for r in rows})
    ys = sorted({_num(r["params"].get(gy)) for r in rows})
    frac = np.full((len(ys), len(xs)), np.nan)
    unstable = np.zeros((len(ys), len(xs)), dtype=bool)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            cell = [r for r in rows if _num(r["params"].get(gx)) == xv and _num(r["params"].get(gy)) == yv]
            if cell:
                frac[i, j] = sum(r["passed"] == 1 for r in cell) / len(cell)
                unstable[i, j] = predicted and any(r["metrics"].get("analysis_stable") == 0.0 for r in cell)
    ax.imshow(frac, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{x:.3g}" for x in xs], rotation=30, fontsize=8)
    ax.set_yticks(range(len(ys)), [f"{y:.3g}" for y in ys], fontsize=8)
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
