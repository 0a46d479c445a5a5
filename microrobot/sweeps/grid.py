"""`microrobot sweep`: run one scenario over a grid of values and tabulate the outcome.

Each --vary KEY=v1,v2,... adds an axis of the grid (values are TOML literals);
every combination is validated like a --set and run without a recording. For
force-control scenarios each row also carries the linearized verdict of
`microrobot analyze`, so prediction and simulation sit side by side.
Output: sweep.csv in the output directory (one row per run: the varied values,
status, analysis verdict, metrics) and the same table on stdout.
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


def sweep(name_or_path: str, vary: list[tuple[str, list]], base: dict, out_dir: Path) -> list[dict]:
    """Run every combination; returns one dict per run (also written to out_dir/sweep.csv)."""
    keys = [k for k, _ in vary]
    combos = list(itertools.product(*[v for _, v in vary]))
    # Validate everything before running anything.
    labels = {k: "--vary" for k in keys}
    scenarios = [scenario_mod.load(name_or_path, {**base, **dict(zip(keys, combo))}, labels) for combo in combos]
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    bar = tqdm(total=len(combos), desc="sweep", unit="run", disable=None, dynamic_ncols=True)
    for i, (combo, s) in enumerate(zip(combos, scenarios)):
        row = dict(zip(keys, combo))
        if s.control.mode == "force":
            from microrobot.control.analysis import analyze

            a = analyze(s)
            row["analysis"] = "stable" if a.stable else "unstable"
            row["spectral_radius"] = a.spectral_radius
        result = run(s, out_dir / f"run{i:03d}", record=False, progress=False)
        row["status"] = result.status
        row.update(result.metrics)
        rows.append(row)
        tqdm.write(", ".join(f"{k}={_fmt(v)}" for k, v in row.items()))
        bar.update(1)
    bar.close()
    columns = list(dict.fromkeys(k for row in rows for k in row))
    with open(out_dir / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")  # LF, as every other output
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return rows


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
