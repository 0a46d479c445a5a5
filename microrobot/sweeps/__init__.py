"""Sweeps of many runs: sweep files (spec.py), running them (execute.py, driver.py), the results store (store.py) and the report (report.py)."""
