"""Peg-in-hole insertion: pins from the tray into holes in a plate on the process wafer (params.py: the keys)."""
