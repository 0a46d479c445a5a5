"""Print the adhesion tables of the README (issue 18): each law measured through MuJoCo's dynamics against its
formula. The small models are tests/test_adhesion.py's (a tip on a linear spring, a cube on a plane); the robot
rows run the shipped scenarios.

usage: PYTHONPATH=. python scripts/adhesion_tables.py [--robot]
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np  # noqa: E402

from microrobot.physics import adhesion as ad  # noqa: E402
from test_adhesion import R_TIP, _axis_quat, approach_and_retract, part_force, slow_approach, spring_tip  # noqa: E402


def main() -> None:
    print("snap-in (tip R = 50 um on a spring k, its support closing at 2 nm/s: quasi-static; measured from the "
          "motion, physics/adhesion.py):")
    print("| A [J] | k [N/m] | snap_in_gap_m measured | (A*R/(3k))^(1/3) | ratio |")
    print("|---|---|---|---|---|")
    for A, k in ((1e-19, 50.0), (4e-19, 20.0), (1e-19, 200.0)):
        z0 = 16e-9 if k < 50.0 else 12e-9
        rec, _ = spring_tip(slow_approach(2e-9, 1e-5, z0=z0), k, dt=1e-5, z0=z0, hamaker_j=A)
        f = (A * R_TIP / (3 * k)) ** (1 / 3)  # SPEC sec. 8, written here
        print(f"| {A:g} | {k:g} | {rec['snap_in_gap_m']:.4g} | {f:.4g} | {rec['snap_in_gap_m'] / f:.4f} |")
    print("\npull-off (k = 1000 N/m, pressed 5 nm, retracted at 0.5 um/s):")
    print("| law | pull_off_force_n | largest spring tension | formula | ratio |")
    print("|---|---|---|---|---|")
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=100e-9), 1000.0, hamaker_j=1e-19)
    f = 1e-19 * R_TIP / (6 * 0.4e-9 ** 2)
    print(f"| vdW A = 1e-19 J, D0 = 0.4 nm | {rec['pull_off_force_n']:.4g} | {out[:, 1].max():.4g} | A*R/(6*D0^2) = "
          f"{f:.4g} | {rec['pull_off_force_n'] / f:.4f} |")
    rec, out = spring_tip(approach_and_retract(speed=5e-7, retract_m=250e-9), 1000.0, rh=0.6, hamaker_j=1e-19,
                          surface_tension_n_per_m=0.073, contact_angle_rad=0.3)
    f = 1e-19 * R_TIP / (6 * 0.4e-9 ** 2) + 4 * math.pi * 0.073 * R_TIP * math.cos(0.3)
    print(f"| vdW + capillary RH 0.6, gamma 0.073 N/m, theta 0.3 | {rec['pull_off_force_n']:.4g} | "
          f"{out[:, 1].max():.4g} | A*R/(6*D0^2) + 4*pi*gamma*R*cos(theta) = {f:.4g} | "
          f"{rec['pull_off_force_n'] / f:.4f} |")
    print(f"  (meniscus: condenses below {rec['condensation_m']:.3g} m, ruptures at {rec['rupture_m']:.3g} m)")
    print("\nelectrostatic (U = 10 V, held by a 1e5 N/m spring):")
    print("| gap [m] | spring tension [N] | pi*eps0*R*U^2/d [N] | ratio |")
    print("|---|---|---|---|")
    for gap in (10e-9, 100e-9, 500e-9):
        rec, out = spring_tip(np.zeros(1500), 1e5, z0=gap, zeta=1.0, potential_v=10.0)
        f = math.pi * ad.EPS0 * R_TIP * 100.0 / out[-1, 0]
        print(f"| {out[-1, 0]:.4g} | {out[-1, 1]:.4g} | {f:.4g} | {out[-1, 1] / f:.4f} |")
    print("\na 300 um cube's pull-off on the wafer (vdW A = 1e-19 J, asperities r = 1 um, 1e9 /m^2):")
    print("| contact | asperities touching | force [N] | touching x A*r/(6*D0^2) |")
    print("|---|---|---|---|")
    f0 = 1e-19 * 1e-6 / (6 * 0.4e-9 ** 2)
    for pose, q, count in (("face", [1.0, 0, 0, 0], None), ("edge (0.05 rad)", _axis_quat([1, 0, 0], 0.05), 1),
                           ("corner (0.05 rad)", _axis_quat([1, 1, 0], 0.05), 0)):
        rec, *_, n = part_force(q)
        touching = {None: n * n, 1: n, 0: 1}[count]
        print(f"| {pose} | {touching} | {rec['f_vdw_n']:.4g} | {touching * f0:.4g} |")
    if "--robot" in sys.argv:
        from microrobot.results.runner import run
        from microrobot.schema import scenario
        print("\nrobot (compliant gantry, force-controlled touch-down at 50 uN):")
        print("| scenario | snap_in_gap_m | formula | pull_off_force_n | steady contact force [N] |")
        print("|---|---|---|---|---|")
        for name in ("adhesion_snapin_vdw_compliant", "adhesion_snapin_capillary_compliant"):
            with tempfile.TemporaryDirectory() as out:
                r = run(scenario.load(name), Path(out), record=False, progress=False)
                m = json.loads((Path(out) / "metrics.json").read_text())
            c = m["contacts"]["tip_wafer"]
            print(f"| {name} | {c['snap_in_gap_m']:.4g} | {ad.vdw_snap_in_gap(1e-19, R_TIP, 50.0):.4g} | "
                  f"{c['pull_off_force_n']} | {m['metrics'].get('steady_force_mean_n')} |")


if __name__ == "__main__":
    main()
