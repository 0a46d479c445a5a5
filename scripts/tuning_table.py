"""README's automatic-tuning tables: the gains control.tuning = "auto" gives every shipped layout, with the
linear analysis's margins, and touch-downs with those gains against the shipped hand-tuned ones.

usage: .venv/bin/python scripts/tuning_table.py [--no-runs]

Every number comes from the model and the runs this script makes (about 2 minutes on 2 cores).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from microrobot.design import tuning
from microrobot.design.analysis import analyze, largest_stable_sample_period
from microrobot.plant.model import build
from microrobot.results.runner import run
from microrobot.schema import scenario as sm

# (layout, touch-down scenario, overrides): the fine-Z layout has no hand-tuned gains (the shipped ones
# run its tip into the wafer: README), so it runs auto only.
CASES = [
    ("gantry", "robot_touchdown_gantry", {}),
    ("gantry (compliant gripper)", "robot_touchdown_compliant_gantry", {}),
    ("wafer_stage", "robot_touchdown_wafer_stage", {}),
    ("single_stage", "force_servo_10khz", {}),
    ("gantry_fine_z", "robot_touchdown_gantry", {"layout.file": "gantry_fine_z", "force.axis": "zf"}),
]
LONG_S = 12.0  # long enough for the slower auto approach from the shipped clearances


def gain_margin(s, plant) -> float:
    """The largest factor on both force gains that keeps the linearized loop stable (bisection, <= 64)."""
    axis = s.force_axis
    g = s.control.gains_of(axis)
    lo, hi = 1.0, 64.0
    scaled = tuning._with_gains(s, {axis: {"K_p": g.K_p * hi, "K_i": g.K_i * hi}})
    if analyze(scaled, plant_axis=plant).stable:
        return hi
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        scaled = tuning._with_gains(s, {axis: {"K_p": g.K_p * mid, "K_i": g.K_i * mid}})
        lo, hi = (mid, hi) if analyze(scaled, plant_axis=plant).stable else (lo, mid)
    return lo


def poles(s, plant) -> tuple[float, float]:
    """(slowest decay rate [1/s], least damping ratio) of the counted poles."""
    a = analyze(s, plant_axis=plant)
    rates, damping = [], []
    for z in a.poles_z:
        if (a.memory_pole is not None and z == a.memory_pole) or abs(z) < 1e-12:
            continue
        sp = np.log(complex(z)) / a.sample_period_s
        rates.append(-sp.real)
        damping.append(-sp.real / abs(sp))
    return min(rates), min(damping)


def gains_tables() -> list[str]:
    """The force axis's gains and margins per layout and period (README), then every axis's gains."""
    compact = ["| layout | T [s] | force axis | eps [m/s] | k [1/s] | K_p | K_i [1/s] | w_f [rad/s] | gain margin | "
               "slowest pole [1/s] | least damping | largest stable T [s] |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    full = ["Every axis (phi = lambda = 2 pi 50 Hz on all):", "", "| layout | T [s] | axis | eps | k [1/s] |",
            "|---|---|---|---|---|"]
    for layout, name, sets in CASES:
        for period in (1e-4, 1e-3):
            s = sm.load_auto_tuned(name, {**sets, "control.sample_period_s": period})
            built = build(s.layout, s.dt_s)
            t, report = tuning.tuned(s, built)
            axis = t.force_axis
            plant = (built.axis(axis).moving_mass, 0.0 if tuning_flexure(t) else built.force_sensor_mass_kg)
            rate, zeta = poles(t, plant)
            largest = largest_stable_sample_period(t, 2e-3, plant)
            shown = f"{largest:.3g}" if largest is not None else "none"
            g = t.control.gains_of(axis)
            compact.append(f"| {layout} | {period:g} | {axis} | {g.eps:.3g} | {g.k:.3g} | {g.K_p:.3g} | {g.K_i:.4g} | "
                           f"{report.force_bandwidth_rad_s:.3g} | {gain_margin(t, plant):.2f} | {rate:.3g} | "
                           f"{zeta:.2f} | {shown} |")
            for a in t.layout.axes:
                ga = t.control.gains_of(a)
                full.append(f"| {layout} | {period:g} | {a} | {ga.eps:.3g} | {ga.k:.3g} |")
    return compact + [""] + full + [""]


def tuning_flexure(s) -> bool:

    return s.layout.force_path_is_flexure()


def touchdown_table() -> list[str]:
    out = ["| layout | gains | first contact after force on [s] | peak force [uN] | settled after contact [s] | "
           "contact losses | steady force [uN] |", "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for layout, name, sets in CASES:
            variants = [("auto", sm.load_auto_tuned(name, {**sets, "duration_s": LONG_S}))]
            if "layout.file" not in sets:
                variants.insert(0, ("shipped", sm.load(name, {**sets, "duration_s": LONG_S})))
            for label, s in variants:
                r = run(s, Path(tmp) / f"{name}_{label}", record=False, progress=False)
                m = r.metrics
                if r.status != "ok":
                    out.append(f"| {layout} | {label} | {r.status}: {r.message[:60]} | | | | |")
                    continue
                if m.get("first_contact_s") is None:
                    out.append(f"| {layout} | {label} | no contact within {LONG_S:g} s | | | | |")
                    continue
                start = s.force.start_s
                settle = m["settle_time_s"]
                out.append(f"| {layout} | {label} | {m['first_contact_s'] - start:.3f} | {m['peak_force_n'] * 1e6:.1f} | "
                           f"{(settle - m['first_contact_s']) if settle is not None else float('nan'):.3f} | "
                           f"{m['contact_losses']:.0f} | {m['steady_force_mean_n'] * 1e6:.3f} |")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-runs", action="store_true", help="the gains tables only")
    args = p.parse_args()
    print("\n".join(gains_tables()))
    if not args.no_runs:
        print(f"Touch-downs from each scenario's own clearance, {LONG_S:g} s, 10 kHz, ideal sensors:\n")
        print("\n".join(touchdown_table()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
