"""Print the README's adhesion-cycle table (issue 18): the shipped adhesion_cycle_* scenarios (approach,
hold 50 uN, ramp into a pull) against the laws' formulas, and how the force loop rides the snap-in and
the snap-off.

usage: PYTHONPATH=. python scripts/adhesion_cycle_table.py      (two 2.5 s runs, about a minute)
"""
from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np

from microrobot.physics import adhesion as ad
from microrobot.results.output import read_timeseries
from microrobot.results.runner import run
from microrobot.schema import scenario

NAMES = ("adhesion_cycle_vdw_compliant", "adhesion_cycle_capillary_compliant")


def main() -> None:
    print("| scenario | snap_in_gap_m | (A*R/(3k))^(1/3) | pull_off_force_n | formula | ratio | released at t [s], "
          "f_d [uN] | Z current at the hold's end, largest from the ramp on [A] (limit) | Z retraction at the end [um/s] "
          "(K_i*|f_d|/(phi*lambda)) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in NAMES:
        s = scenario.load(name)
        p, a = s.layout.adhesion.tip_wafer, s.layout.adhesion
        R = p.radius_m or s.layout.tool.tip_radius_m
        vdw = p.hamaker_j * R / (6 * p.cutoff_m ** 2)
        cap = 4 * math.pi * p.surface_tension_n_per_m * R * math.cos(p.contact_angle_rad) \
            if p.surface_tension_n_per_m > 0 and a.relative_humidity >= a.capillary_min_relative_humidity else 0.0
        formula = vdw + cap
        words = "A*R/(6*D0^2)" + (" + 4*pi*gamma*R*cos(theta)" if cap else "")
        with tempfile.TemporaryDirectory() as tmp:
            r = run(s, Path(tmp), record=False, progress=False)
            m = json.loads((Path(tmp) / "metrics.json").read_text())
            cols, rows = read_timeseries(Path(tmp))
        col = {c: rows[:, i] for i, c in enumerate(cols)}
        tw = m["contacts"]["tip_wafer"]
        t = col["t"]
        last = np.nonzero(col["f_contact"] > 0)[0][-1]
        after = t > s.force.profile.start_s
        hold = np.nonzero(t <= s.force.profile.start_s)[0][-1]
        cur = col[s.force_axis + ".current"]
        g = s.control.gains
        rate = g.K_i * abs(s.force.profile.to_n) / (g.phi * g.lambda_)
        lim = s.layout.axes[s.force_axis].motor.current_limit_a
        print(f"| {name} | {tw['snap_in_gap_m'] * 1e9:.3f} nm | {ad.vdw_snap_in_gap(p.hamaker_j, R, 50.0) * 1e9:.3f} nm "
              f"| {tw['pull_off_force_n'] * 1e6:.3f} uN | {words} = {formula * 1e6:.3f} uN "
              f"| {tw['pull_off_force_n'] / formula:.5f} | {t[last]:.4f}, {col['f_desired'][last] * 1e6:.2f} "
              f"| {abs(cur[hold]):.3f}, {np.abs(cur[after]).max():.3f} ({lim:g}) "
              f"| {col[s.force_axis + '.vel'][-1] * 1e6:.2f} ({rate * 1e6:.2f}) |")
        assert r.status == "ok", r.message


if __name__ == "__main__":
    main()
