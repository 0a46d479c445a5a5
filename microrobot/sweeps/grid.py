"""`microrobot sweep`: run one scenario over a grid of values and tabulate the outcome.

Each --vary KEY=v1,v2,... adds an axis of the grid (values are TOML literals);
every combination is validated like a --set and run without a recording. For
force-control scenarios each row also carries the linearized verdict of
`microrobot analyze`, so prediction and simulation sit side by side.
Output: sweep.csv in the output directory (one row per run: the varied values,
status, analysis verdict, metrics) and the same table on stdout. jobs > 1 runs the
combinations in that many worker processes (forkserver, as a sweep file's local
executor); the rows keep the grid's order whatever order they finish in.
"""
from __future__ import annotations

import csv
import itertools
from pathlib import Path

from tqdm import tqdm

from microrobot.schema import scenario as scenario_mod
from microrobot.schema.params import ScenarioError
from microrobot.results.runner import run


def parse_vary(items: list[str]) -> list[tuple[str, list]]:
    """["k=a,b"] -> [("k", [a, b])], each value a TOML literal (else a string)."""
    axes = []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise ScenarioError("--vary", item, "KEY=V1,V2,... with a dotted key")
        values = [scenario_mod.parse_literal(v.strip(), "--vary", key.strip()) for v in text.split(",")]
        axes.append((key.strip(), values))
    return axes


def sweep(name_or_path: str, vary: list[tuple[str, list]], base: dict, out_dir: Path, jobs: int = 1) -> list[dict]:
    """Run every combination; returns one dict per run (also written to out_dir/sweep.csv)."""
    keys = [k for k, _ in vary]
    combos = list(itertools.product(*[v for _, v in vary]))
    # Validate everything before running anything.
    labels = {k: "--vary" for k in keys}
    for combo in combos:
        scenario_mod.load(name_or_path, {**base, **dict(zip(keys, combo))}, labels)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = [(name_or_path, {**base, **dict(zip(keys, combo))}, labels, dict(zip(keys, combo)), out_dir / f"run{i:03d}")
             for i, combo in enumerate(combos)]
    rows: list[dict | None] = [None] * len(cases)
    bar = tqdm(total=len(combos), desc="sweep", unit="run", disable=None, dynamic_ncols=True)

    def done(i: int, row: dict) -> None:
        rows[i] = row
        tqdm.write(", ".join(f"{k}={_fmt(v)}" for k, v in row.items()))
        bar.update(1)

    if jobs <= 1:
        for i, case in enumerate(cases):
            done(i, _run_case(*case))
    else:
        import concurrent.futures
        import multiprocessing

        ctx = multiprocessing.get_context("forkserver")
        with concurrent.futures.ProcessPoolExecutor(max_workers=min(jobs, len(cases)), mp_context=ctx) as pool:
            futures = {pool.submit(_run_case, *case): i for i, case in enumerate(cases)}
            for fut in concurrent.futures.as_completed(futures):
                done(futures[fut], fut.result())
    bar.close()
    columns = list(dict.fromkeys(k for row in rows for k in row))
    with open(out_dir / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")  # LF, as every other output
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return rows


def _run_case(name_or_path: str, overrides: dict, labels: dict, varied: dict, out: Path) -> dict:
    """One combination's row: the varied values, the analysis of a force scenario, the status, the metrics."""
    s = scenario_mod.load(name_or_path, overrides, labels)
    row = dict(varied)
    if s.control.mode == "force":
        from microrobot.design.analysis import analyze

        a = analyze(s)
        row["analysis"] = "stable" if a.stable else "unstable"
        row["spectral_radius"] = a.spectral_radius
    result = run(s, out, record=False, progress=False)
    row["status"] = result.status
    row.update(result.metrics)
    return row


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
