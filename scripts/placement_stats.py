"""README's placement-over-seeds tables from a pick-and-place sweep: per variant (scenario and the swept
keys other than sensors.seed) the parts placed and each run's worst |dx|, |dy|, |dtheta| as mean +- standard
deviation and the 95 % interval of the runs (2.5 and 97.5 percentiles, linear interpolation).

usage: .venv/bin/python scripts/placement_stats.py runs/sweep_NAME
"""
from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from readme_numbers import sweep_stat  # noqa: E402

METRICS = (("worst_placement_error_x_m", 1e6, "µm", 2), ("worst_placement_error_y_m", 1e6, "µm", 2),
           ("worst_placement_error_theta_rad", 1e6, "µrad", 1))


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    db_path = Path(argv[0]) / "results.sqlite"
    db = sqlite3.connect(db_path)
    variants = sorted({Path(str(v)).stem for (v,) in db.execute("SELECT variant FROM cases")})
    keys = sorted({n for (n,) in db.execute("SELECT DISTINCT name FROM params") if n != "sensors.seed"})
    combos = sorted({tuple(db.execute("SELECT value FROM params WHERE case_id = ? AND name = ?", (cid, k)).fetchone()[0]
                           for k in keys) for (cid,) in db.execute("SELECT case_id FROM cases")})
    print("| scenario | " + "".join(f"{k} | " for k in keys) + "runs | placed | worst \\|dx\\| of a run | worst \\|dy\\| | "
          "worst \\|dθ\\| |")
    print("|---" * (len(keys) + 6) + "|")
    for variant in variants:
        for combo in combos:
            where = tuple(zip(keys, combo))
            runs = sweep_stat(db_path, variant, "", "cases", where)
            if not runs:
                continue
            placed = sweep_stat(db_path, variant, "successes", "mean", where) * runs
            cells = []
            for metric, scale, unit, digits in METRICS:
                st = {k: sweep_stat(db_path, variant, metric, k, where) for k in ("mean", "std", "p2.5", "p97.5")}
                if st["mean"] is None:
                    cells.append("–")
                    continue
                f = f"{{:.{digits}f}}"
                cells.append(f"{f.format(st['mean'] * scale)} ± {f.format(st['std'] * scale)} {unit} "
                             f"[{f.format(st['p2.5'] * scale)}, {f.format(st['p97.5'] * scale)}]")
            print(f"| {variant} | " + "".join(f"{v} | " for v in combo) + f"{runs:.0f} | {placed:.0f} of "
                  f"{4 * runs:.0f} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
