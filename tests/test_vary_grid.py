"""`microrobot sweep SCENARIO --vary KEY=...`, the quick grid (sweeps/grid.py): one row per combination in
the grid's order, the force scenarios' analysis verdict beside the metrics, and the same table whether
the combinations run in this process or in --jobs worker processes."""
import csv

from conftest import cli_in_process

# 0.2 s of the Fig. 2 drive (open loop): four combinations of two keys, a second or so each.
GRID = ["openloop_presliding", "--set", "duration_s=0.2",
        "--vary", "drive.amplitude_n=1.0,2.0", "--vary", "drive.frequency_hz=1.0,2.0"]


def _table(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_grid_in_two_processes_is_the_grid_in_one(tmp_path):
    one = cli_in_process("sweep", *GRID, "--out", str(tmp_path / "one"), cwd=tmp_path)
    assert one.returncode == 0, one.stderr
    two = cli_in_process("sweep", *GRID, "--jobs", "2", "--out", str(tmp_path / "two"), cwd=tmp_path)
    assert two.returncode == 0, two.stderr
    rows = _table(tmp_path / "one" / "sweep.csv")
    assert [(r["drive.amplitude_n"], r["drive.frequency_hz"]) for r in rows] == [("1.0", "1.0"), ("1.0", "2.0"),
                                                                   ("2.0", "1.0"), ("2.0", "2.0")]
    assert all(r["status"] == "ok" for r in rows)
    # A larger drive moves the stage further: the metrics are the runs', not copies of one another.
    assert float(rows[2]["x.peak_abs_pos_m"]) > float(rows[0]["x.peak_abs_pos_m"])
    assert (tmp_path / "two" / "sweep.csv").read_bytes() == (tmp_path / "one" / "sweep.csv").read_bytes()


def test_a_grid_refuses_a_cluster_and_a_bad_job_count_in_one_line(tmp_path):
    for extra, words in ((["--executor", "dask"], ["--executor", "sweep file"]),
                         (["--jobs", "0"], ["--jobs", "[1, 256]"])):
        r = cli_in_process("sweep", *GRID, *extra, "--out", str(tmp_path / "o"), cwd=tmp_path)
        assert r.returncode == 2 and "\n" not in r.stderr.strip(), r.stderr
        assert all(w in r.stderr for w in words), r.stderr
        assert not (tmp_path / "o").exists()
