"""Identification against plants it does not model (issue 29 item 6): what `microrobot identify` returns
when the stage that made the data differs from the LuGre + ripple model it fits.

The data come from a plant written here, not from the simulator: one axis (the single_stage bench's
moving mass, K_f, LuGre and ripple parameters, read from its layout), integrated at 1 us, under a PID
servo at 10 kHz that follows the position references the three shipped experiments give
(identify_stribeck, identify_ripple, identify_presliding: their x.pos_des / x.vel_des / x.acc_des,
taken from one ideal-sensor run each). It logs what a real stage's logger would (time, the encoder
rounded to 20 nm, the commanded current with 1 mA of noise) and `microrobot identify` fits the three
files. Cases, each one departure from the fitted model (the rest as the matched case):

  matched        the fitted model itself (LuGre with exponent 2, the ripple, nothing else)
  exponent_1     Stribeck exponent 1: g(v) = F_c + (F_s - F_c) exp(-|v / v_s|) instead of exp(-(v/v_s)^2)
  exponent_4     Stribeck exponent 4
  cable_spring   a cable chain pulling the carriage back to home: -k x, k = 20 N/m (0.9 N at 45 mm)
  friction_x     a position-dependent friction: F_c and F_s times (1 + 0.1 sin(2 pi x / 30 mm))
  interpolation  the encoder's interpolation error: + 50 nm sin(2 pi x / 20 um) on every reading
  delay_1ms      the current logged 1 ms before it acts (a 10-sample delay in the amplifier)

For each case: each parameter's bias (identified / true - 1), whether its 95 % interval covers the
true value, and the residual diagnostics identify prints (each stage's relative rms and the lag-1
autocorrelation of its residuals, `residuals` in its JSON).

usage: PYTHONPATH=$PWD .venv/bin/python scripts/identify_mismatch.py [--cases NAME ...] [--json FILE]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

EXPERIMENTS = ("identify_stribeck", "identify_ripple", "identify_presliding")
PARAMS = ("F_c", "F_s", "v_s", "sigma_2", "sigma_0", "sigma_1", "A_r1", "A_r2", "omega")
DT = 1e-6  # s: the plant's step (the bristles' stiffest mode, sqrt(sigma_0 / m) ~ 230 rad/s, is far slower)
SAMPLE = 1e-4  # s: the servo and the logger (10 kHz)
ENCODER_M = 20e-9
CURRENT_NOISE_A = 1e-3

CASES = {
    "matched": {},
    "exponent_1": {"exponent": 1.0},
    "exponent_4": {"exponent": 4.0},
    "cable_spring": {"spring_n_per_m": 20.0},
    "friction_x": {"friction_x": 0.1},
    "interpolation": {"interpolation_m": 50e-9},
    "delay_1ms": {"delay_samples": 10},
}


@numba.njit(cache=True)
def _simulate(ref_x, ref_v, ref_a, m, K_f, Fc, Fs, vs, s0, s1, s2, Ar1, Ar2, om, exponent, spring, friction_x,
              delay, gains):
    """The plant under its PID servo: one row per servo sample (true x, the current commanded then)."""
    n = ref_x.size
    sub = int(round(SAMPLE / DT))
    kp, kd, ki = gains
    x, v, z, integ = ref_x[0], 0.0, 0.0, 0.0
    xs = np.empty(n)
    cmd = np.zeros(n)
    for k in range(n):
        xs[k] = x
        e = ref_x[k] - x
        integ += e * SAMPLE
        cmd[k] = (m * ref_a[k] + kp * e + kd * (ref_v[k] - v) + ki * integ) / K_f
        i_applied = cmd[k - delay] if k >= delay else 0.0
        for _ in range(sub):
            scale = 1.0 + friction_x * math.sin(2.0 * math.pi * x / 0.03)
            r = abs(v / vs)
            g = scale * (Fc + (Fs - Fc) * math.exp(-r ** exponent)) / s0
            # LuGre bristles, exact over the step for v held (as the simulator does, but written anew here)
            a = abs(v) / g
            zss = g if v > 0 else (-g if v < 0 else 0.0)
            z_new = zss + (z - zss) * math.exp(-a * DT) if a > 0 else z
            zdot = (z_new - z) / DT
            z = z_new
            f_fric = s0 * z + s1 * zdot + s2 * v
            f = K_f * i_applied - f_fric - spring * x - (Ar1 * math.sin(om * x) + Ar2 * math.cos(om * x))
            v += f / m * DT
            x += v * DT
    return xs, cmd


def _references(tmp: Path):
    """Each experiment's time and position / velocity / acceleration references, from an ideal-sensor run of
    the shipped scenario (the servo's references are what a real stage is commanded)."""
    from microrobot.results.output import read_timeseries
    from microrobot.results.runner import run
    from microrobot.schema import scenario

    refs = {}
    for name in EXPERIMENTS:
        s = scenario.load(name, {"sensors.ideal": True})
        r = run(s, tmp / name, record=False, progress=False)
        cols, rows = read_timeseries(r.out_dir)
        refs[name] = tuple(rows[:, cols.index(c)].copy() for c in ("t", "x.pos_des", "x.vel_des", "x.acc_des"))
    return refs


def _truth():
    from microrobot.identification.identify import axis_model

    _, stage, mass, _, _ = axis_model("x", "single_stage", [])
    f, rp = stage.friction, stage.ripple
    values = {"F_c": f.F_c, "F_s": f.F_s, "v_s": f.v_s, "sigma_2": f.sigma_2, "sigma_0": f.sigma_0,
              "sigma_1": f.sigma_1, "A_r1": rp.A_r1, "A_r2": rp.A_r2, "omega": rp.omega}
    return values, mass, stage.motor.K_f


def run_case(name: str, refs, truth, mass, K_f, tmp: Path) -> dict:
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    from microrobot.interface.cli import main

    c = CASES[name]
    rng = np.random.default_rng(7)
    wn = 2 * math.pi * 60.0  # the servo: a 60 Hz PID on the moving mass
    gains = np.array([mass * wn * wn, 2 * 0.8 * mass * wn, mass * wn ** 3 / 5])
    files = []
    for exp, (t, xr, vr, ar) in refs.items():
        x, cmd = _simulate(xr, vr, ar, mass, K_f, truth["F_c"], truth["F_s"], truth["v_s"], truth["sigma_0"],
                           truth["sigma_1"], truth["sigma_2"], truth["A_r1"], truth["A_r2"], truth["omega"],
                           c.get("exponent", 2.0), c.get("spring_n_per_m", 0.0), c.get("friction_x", 0.0),
                           int(c.get("delay_samples", 0)), gains)
        read = x + c.get("interpolation_m", 0.0) * np.sin(2 * np.pi * x / 20e-6)
        path = tmp / f"{name}_{exp}.csv"
        pa_csv.write_csv(pa.table({"time_s": t, "encoder_m": ENCODER_M * np.floor(read / ENCODER_M + 0.5),
                                   "iq_a": cmd + CURRENT_NOISE_A * rng.standard_normal(t.size)}), str(path))
        files.append(str(path))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["identify", *files, "--axis", "x", "--layout", "single_stage", "--columns",
                   "t=time_s,pos=encoder_m,current=iq_a", "--figure", str(tmp / f"{name}.png")])
    if rc != 0:
        return {"case": name, "error": err.getvalue().strip()}
    got = json.loads(out.getvalue())
    row = {"case": name, "bias": {}, "covered": {}, "residuals": got["residuals"]}
    for p in PARAMS:
        row["bias"][p] = got[p] / truth[p] - 1.0
        ci = got[f"{p}_ci95"]
        row["covered"][p] = None if ci is None else bool(ci[0] <= truth[p] <= ci[1])
    return row


def table(rows: list[dict]) -> str:
    head = "| case | " + " | ".join(PARAMS) + " | stribeck rms / F_c, rho | ripple rms / A_r, rho | presliding rms / amplitude, rho |"
    lines = [head, "|---|" + "---|" * (len(PARAMS) + 3)]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['case']} | refused: {r['error']} |")
            continue
        cells = []
        for p in PARAMS:
            mark = {True: "", False: " ✗", None: " (held)"}[r["covered"][p]]
            cells.append(f"{100 * r['bias'][p]:+.1f} %{mark}")
        res = r["residuals"]
        diag = [f"{res[s]['relative_rms']:.2g}, {res[s]['lag1_autocorrelation']:.2f}" for s in ("stribeck", "ripple",
                                                                                                   "presliding")]
        lines.append(f"| {r['case']} | " + " | ".join(cells) + " | " + " | ".join(diag) + " |")
    return "\n".join(lines)


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--json", help="also write the rows as JSON here")
    a = ap.parse_args(argv)
    truth, mass, K_f = _truth()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        refs = _references(tmp)
        rows = [run_case(name, refs, truth, mass, K_f, tmp) for name in a.cases]
    print("bias of each identified parameter (identified / true - 1); ✗: its 95 % interval misses the true value")
    print(table(rows))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main_())
