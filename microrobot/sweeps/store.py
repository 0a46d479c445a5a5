"""The sweep's results store: one SQLite file, results.sqlite, in the sweep's output directory.

SQLite because it is in Python's standard library (no new dependency), writes each case in its own
transaction the moment the case finishes (a killed sweep loses nothing it finished), and every data
tool reads it directly (pandas.read_sql, DuckDB's sqlite scanner, the sqlite3 shell). Only the parent
process writes, so there is never a second writer.

Tables (SI units, as metrics.json):

  sweep    key, value          the sweep file's text and name, its status, and `stop` (a stop rule's
                               last decision, JSON: stopping.Decision) where it has one
  cases    case_id, idx, variant, sample, status ('ok' or 'failed'), message, passed (1/0, NULL
           without criteria), wall_s, finished (unix time)
  params   case_id, name, value   every value the case set (JSON text for non-numbers)
  metrics  case_id, name, value   every metric it reported (NULL where the run has none)

`sweep.csv` (one row per case, LF) is written from it at the end of every sweep. Its `variant`
column names a variant as report.md does (variant_labels: a shipped name, or a file's stem), its
`scenario` column by what the sweep file gave (a shipped name or the file's path).
"""
from __future__ import annotations

import csv
import json
import sqlite3
import time
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS sweep (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS cases (case_id TEXT PRIMARY KEY, idx INTEGER, variant TEXT, sample INTEGER,
    status TEXT, message TEXT, passed INTEGER, wall_s REAL, finished REAL);
CREATE TABLE IF NOT EXISTS params (case_id TEXT, name TEXT, value, PRIMARY KEY (case_id, name));
CREATE TABLE IF NOT EXISTS metrics (case_id TEXT, name TEXT, value REAL, PRIMARY KEY (case_id, name));
"""
FILE = "results.sqlite"


def variant_labels(variants) -> dict[str, str]:
    """Each variant (a shipped name or a scenario file's path) -> the name the report and sweep.csv
    call it by: the name, or the file's stem; the path itself where two files share a stem."""
    variants = list(dict.fromkeys(variants))
    stem = {v: Path(v).stem if v.endswith(".toml") else v for v in variants}
    taken = [stem[v] for v in variants]
    return {v: stem[v] if taken.count(stem[v]) == 1 else v for v in variants}


def _sql_value(v):
    """A parameter as SQLite keeps it: a number as a number (an integer beyond SQLite's 64 bits as a
    float), anything else as JSON text."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return json.dumps(v)
    return v if isinstance(v, float) or -2 ** 63 <= v < 2 ** 63 else float(v)


class Store:
    def __init__(self, out_dir: Path):
        self.path = out_dir / FILE
        self.db = sqlite3.connect(self.path)
        self.db.executescript(SCHEMA)

    def close(self) -> None:
        self.db.close()

    def set_info(self, **info: str) -> None:
        with self.db:
            self.db.executemany("INSERT OR REPLACE INTO sweep VALUES (?, ?)", list(info.items()))

    def drop_info(self, key: str) -> None:
        with self.db:
            self.db.execute("DELETE FROM sweep WHERE key = ?", (key,))

    def done(self) -> set[str]:
        """Ids of the cases finished (ok or failed): a resumed sweep skips them."""
        return {r[0] for r in self.db.execute("SELECT case_id FROM cases")}

    def add(self, case, result: dict, passed: bool | None) -> None:
        """One finished case, in one transaction."""
        with self.db:
            self.db.execute("INSERT OR REPLACE INTO cases VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                            (case.case_id, case.index, case.variant, case.sample, result["status"],
                             result["message"], None if passed is None else int(passed), result["wall_s"],
                             time.time()))
            self.db.executemany("INSERT OR REPLACE INTO params VALUES (?, ?, ?)",
                                [(case.case_id, k, _sql_value(v)) for k, v in case.values.items()])
            self.db.executemany("INSERT OR REPLACE INTO metrics VALUES (?, ?, ?)",
                                [(case.case_id, k, float(v) if isinstance(v, (int, float)) else None)
                                 for k, v in result["metrics"].items()])

    def results(self, per_variant: int) -> list[dict]:
        """One dict per stored case, for a stop rule: `variant` (as the sweep file gives it), `sample`,
        `status`, `pair` (its index within its variant: the same on every variant for the same grid
        values and draws; per_variant = cases per variant) and its metrics by name."""
        metrics = {}
        for cid, name, value in self.db.execute("SELECT case_id, name, value FROM metrics"):
            metrics.setdefault(cid, {})[name] = value
        out = []
        for cid, idx, variant, sample, status in self.db.execute(
                "SELECT case_id, idx, variant, sample, status FROM cases ORDER BY idx"):
            out.append({**metrics.get(cid, {}), "variant": variant, "sample": sample, "status": status,
                        "pair": idx % per_variant})
        return out

    def table(self) -> tuple[list[str], list[dict]]:
        """(columns, rows): one row per case, in case order, params then metrics."""
        cases = self.db.execute("SELECT case_id, idx, variant, sample, status, message, passed, wall_s FROM cases "
                                "ORDER BY idx").fetchall()
        params, metrics = {}, {}
        for cid, name, value in self.db.execute("SELECT case_id, name, value FROM params"):
            params.setdefault(cid, {})[name] = value
        for cid, name, value in self.db.execute("SELECT case_id, name, value FROM metrics"):
            metrics.setdefault(cid, {})[name] = value
        p_names = list(dict.fromkeys(n for d in params.values() for n in d))
        m_names = list(dict.fromkeys(n for d in metrics.values() for n in d))
        rows = []
        labels = variant_labels(c[2] for c in cases)
        for cid, idx, variant, sample, status, message, passed, wall in cases:
            row = {"case_id": cid, "index": idx, "variant": labels[variant], "scenario": variant, "sample": sample,
                   "status": status, "passed": passed, "wall_s": wall, "message": message}
            row.update({n: params.get(cid, {}).get(n) for n in p_names})
            row.update({n: metrics.get(cid, {}).get(n) for n in m_names})
            rows.append(row)
        columns = (["case_id", "index", "variant", "scenario", "sample", "status", "passed", "wall_s", "message"]
                   + p_names + m_names)
        return columns, rows

    def write_csv(self, path: Path) -> None:
        columns, rows = self.table()
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")
            w.writeheader()
            for row in rows:
                w.writerow({k: ("" if v is None else v) for k, v in row.items()})
