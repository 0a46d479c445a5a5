"""`microrobot identify`: the three stages in order, the result as JSON, the layout sections, the figure.

Stages, each on the records of its experiment (data.py says how a record's experiment is known):

  1. ripple      A_r1, A_r2, omega               (ripple.py)
  2. stribeck    F_c, F_s, v_s, sigma_2           (stribeck.py; the ripple of stage 1 taken off)
  3. presliding  sigma_0, sigma_1                 (presliding.py; stages 1 and 2 held fixed)

A stage without records keeps the layout's values (listed under `from_layout`, intervals null).
The layout (`--layout`, else the first run directory's scenario.json, else the bench
`single_stage`) gives the motor constant K_f (current -> force), and its compiled model the axis's
moving mass and static load.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from microrobot.identification.data import EXPERIMENTS, AxisData, DataError, load

# The fits (scipy, numba) and the layout's model (MuJoCo) are imported once the data have been read, so
# that bad data is reported at once.

FRICTION = ("sigma_0", "sigma_1", "sigma_2", "F_c", "F_s", "v_s")
RIPPLE = ("A_r1", "A_r2", "omega")
DEFAULT_LAYOUT = "single_stage"


@dataclasses.dataclass
class Result:
    """What identify found: the parameters, their intervals, the stage fits (for the figure)."""

    axis: str
    layout: str
    mass: float  # kg (kg*m^2)
    load: float  # N (N*m)
    K_f: float  # N/A (N*m/A)
    unit: str  # the axis's position unit, m or rad
    values: dict[str, float]
    ci95: dict[str, tuple[float, float] | None]
    from_layout: list[str]
    records: list[AxisData]
    ripple_fit: "ripple.RippleFit | None" = None
    stribeck_fit: "stribeck.StribeckFit | None" = None
    presliding_fit: "presliding.PreslidingFit | None" = None

    def as_json(self, figure: str | None = None) -> dict:
        force = "N" if self.unit == "m" else "N*m"
        out = {"axis": self.axis, "layout": self.layout, "moving_mass": self.mass, "static_load": self.load,
               "K_f": self.K_f, "units": {"position": self.unit, "force": force}}
        for name in FRICTION + RIPPLE:
            out[name] = self.values[name]
            out[f"{name}_ci95"] = list(self.ci95[name]) if self.ci95[name] is not None else None
        residuals = {}
        if self.ripple_fit:
            fit = self.ripple_fit
            residuals["ripple"] = {"rms": fit.rms, "unit": force, "bins": len(fit.x),
                                   **_diagnostics(fit.f - fit.force(fit.x), math.hypot(fit.A_r1, fit.A_r2))}
        if self.stribeck_fit:
            fit = self.stribeck_fit
            residuals["stribeck"] = {"rms": fit.rms, "unit": force, "plateaus": len(fit.v),
                                     **_diagnostics(fit.f - fit.force(fit.v), fit.F_c)}
        if self.presliding_fit:
            fit = self.presliding_fit
            residuals["presliding"] = {"rms": fit.rms, "unit": self.unit,
                                       "rows": int(sum(len(d.t) for d in self.records
                                                       if d.experiment == "presliding")),
                                       **_diagnostics(fit.x - fit.x_model, 0.5 * float(np.ptp(fit.x)))}
        out["residuals"] = residuals
        out["from_layout"] = self.from_layout
        out["data"] = [{"source": d.source, "experiment": d.experiment, "rows": len(d.t)} for d in self.records]
        out["figure"] = figure
        return out

    def toml(self) -> str:
        """The [axes.A.friction] and [axes.A.ripple] sections, for a layout file as they are."""
        sources = ", ".join(d.source for d in self.records)
        lines = [f"# microrobot identify --axis {self.axis}: from {sources}",
                 f"# (layout {self.layout}; moving mass {self.mass:.6g}, K_f {self.K_f:.6g})"]
        if self.from_layout:
            lines.append(f"# not identified, the layout's values: {', '.join(self.from_layout)}")
        lines.append(f"[axes.{self.axis}.friction]")
        lines += [f"{n} = {self.values[n]!r}" for n in FRICTION]
        lines += ["", f"[axes.{self.axis}.ripple]", "enabled = true"]
        lines += [f"{n} = {self.values[n]!r}" for n in RIPPLE]
        return "\n".join(lines) + "\n"


def _diagnostics(residual: np.ndarray, scale: float) -> dict:
    """What says a fit's model misses something (docs/identify.md, scripts/identify_mismatch.py): the rms of
    the residuals relative to the stage's own scale (F_c for the Stribeck plateaus, the ripple's amplitude,
    the presliding motion's half-stroke), and their lag-1 autocorrelation in the fit's order (plateau by
    speed, bin by position, sample by time): near 0 for a noise-like misfit, near 1 for a structured one."""
    r = np.asarray(residual, dtype=float)
    ss = float(r @ r)
    rho = float(np.dot(r[1:], r[:-1]) / ss) if r.size > 2 and ss > 0 else 0.0
    rms = math.sqrt(ss / r.size) if r.size else 0.0
    return {"relative_rms": rms / scale if scale > 0 else None, "lag1_autocorrelation": rho}


def axis_model(axis: str, layout_file: str | None, records_dirs: list[Path]):
    """(layout name, StageParams, moving mass, static load) of `axis`; raises DataError on a bad layout."""
    from microrobot.schema import scenario as scenario_mod
    from microrobot.plant.model import build
    from microrobot.schema.params import ScenarioError

    if layout_file is not None:
        table, source, name = {"file": layout_file}, "--layout", layout_file
    else:
        run = next((p for p in records_dirs if (p / "scenario.json").is_file()), None)
        if run is not None:
            table = json.loads((run / "scenario.json").read_text())["layout"]
            source, name = str(run / "scenario.json"), f"{run / 'scenario.json'} (layout {table.get('file')})"
        else:
            table, source, name = {"file": DEFAULT_LAYOUT}, "--layout", DEFAULT_LAYOUT
    try:  # (the drive on the axis: a plain scenario on this layout is then valid whatever its stages' names)
        s = scenario_mod.from_raw({"layout": table, "drive": {"axis": axis}}, source, base_dir=Path.cwd())
    except ScenarioError as exc:
        if exc.key == "drive.axis":
            raise DataError("--axis", f"expected {exc.expected} in {name}, got {axis!r}") from None
        raise DataError(source, f"expected a usable layout ({exc})") from None
    built = build(s.layout, s.dt_s, with_structure=False)
    info = next(a for a in built.axes if a.name == axis)
    return name, s.layout.axes[axis], info.moving_mass, info.load, info.kind.unit


def identify(paths: list[str], axis: str, layout_file: str | None = None, columns: dict[str, str] | None = None,
             mass: float | None = None) -> Result:
    """Fit the axis's LuGre and ripple parameters to the records (module doc). Raises DataError."""
    records = [load(p, axis, columns or {}) for p in paths]
    from microrobot.identification import presliding, ripple, stribeck

    dirs = [Path(p) for p in paths if Path(p).is_dir()]
    layout_name, st, model_mass, load_n, unit = axis_model(axis, layout_file, dirs)
    m = model_mass if mass is None else mass
    records = [d.with_motor_constant(st.motor.K_f) for d in records]
    by = {e: [d for d in records if d.experiment == e] for e in EXPERIMENTS}
    values = {n: float(getattr(st.friction, n)) for n in FRICTION}
    on = st.ripple.enabled
    values.update({n: float(getattr(st.ripple, n)) * (1.0 if on or n == "omega" else 0.0) for n in RIPPLE})
    ci: dict[str, tuple[float, float] | None] = {n: None for n in FRICTION + RIPPLE}
    res = Result(axis=axis, layout=layout_name, mass=m, load=load_n, K_f=st.motor.K_f, unit=unit, values=values,
                 ci95=ci, from_layout=[], records=records)
    if by["ripple"]:
        res.ripple_fit = ripple.fit(by["ripple"], load_n, float(st.ripple.omega))
        _take(res, res.ripple_fit, RIPPLE)

    def ripple_force(x):
        return values["A_r1"] * np.sin(values["omega"] * x) + values["A_r2"] * np.cos(values["omega"] * x)

    if by["stribeck"]:
        res.stribeck_fit = stribeck.fit(by["stribeck"], load_n, m, ripple_force)
        _take(res, res.stribeck_fit, ("F_c", "F_s", "v_s", "sigma_2"))
    if by["presliding"]:
        res.presliding_fit = presliding.fit(by["presliding"], m, load_n,
                                            tuple(values[n] for n in ("F_c", "F_s", "v_s", "sigma_2")),
                                            tuple(values[n] for n in RIPPLE))
        _take(res, res.presliding_fit, ("sigma_0", "sigma_1"))
    res.from_layout = [n for n in FRICTION + RIPPLE if ci[n] is None]
    return res


def _take(res: Result, fit, names) -> None:
    for n in names:
        if fit.ci95[n] is not None:  # (None: held at the layout's value)
            res.values[n] = float(getattr(fit, n))
            res.ci95[n] = tuple(float(v) for v in fit.ci95[n])


def figure(res: Result, path: Path) -> Path | None:
    """Data against the fitted model, one panel per stage found (PNG); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    panels = [p for p in ("stribeck", "ripple", "presliding") if getattr(res, f"{p}_fit") is not None]
    if not panels:
        return None
    u, fu = res.unit, ("N" if res.unit == "m" else "N*m")
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
    for ax, name in zip(axes[0], panels):
        if name == "stribeck":
            f = res.stribeck_fit
            for sign, mark, label in ((1, "o", "v > 0"), (-1, "s", "v < 0")):
                k = np.sign(f.v) == sign
                ax.plot(np.abs(f.v[k]), np.abs(f.f[k]), mark, mfc="none", label=f"plateaus, {label}")
            v = np.geomspace(np.abs(f.v).min() / 2, np.abs(f.v).max() * 1.5, 300)
            ax.plot(v, f.force(v), "k-", lw=1, label=f"fit: F_c {f.F_c:.4g}, F_s {f.F_s:.4g} {fu},\n"
                    f"v_s {f.v_s:.3g} {u}/s, sigma_2 {f.sigma_2:.3g}")
            ax.set_xscale("log")
            ax.set_xlabel(f"|v| [{u}/s]")
            ax.set_ylabel(f"|friction| [{fu}]")
            ax.set_title("Stribeck curve (steady plateaus)")
        elif name == "ripple":
            f = res.ripple_fit
            scale = 1e3 if u == "m" else 1.0
            order = np.argsort(f.x)
            ax.plot(f.x * scale, f.f, ".", ms=3, label="data, friction level removed")
            ax.plot(f.x[order] * scale, f.force(f.x[order]), "k-", lw=1,
                    label=f"fit: A_r1 {f.A_r1:.4g}, A_r2 {f.A_r2:.4g} {fu},\nomega {f.omega:.5g} rad/{u}"
                          + (" (the layout's: stroke too short)" if f.ci95["omega"] is None else ""))
            ax.set_xlabel(f"x [{'mm' if u == 'm' else 'rad'}]")
            ax.set_ylabel(f"ripple force [{fu}]")
            ax.set_title("Force ripple (constant velocity)")
        else:
            f = res.presliding_fit
            scale, su = (1e6, "um") if u == "m" else (1e6, "urad")
            ax.plot(f.t, (f.x - f.x[0]) * scale, ".", ms=2, label="data (position)")
            ax.plot(f.t, (f.x_model - f.x[0]) * scale, "k-", lw=0.8,
                    label=f"model: sigma_0 {f.sigma_0:.4g}, sigma_1 {f.sigma_1:.4g}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"x - x(0) [{su}]")
            ax.set_title("Presliding (model driven by the recorded force)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"microrobot identify: axis {res.axis}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
