"""The package's layers import one way (README "Architecture"): a module imports only modules of
its own layer or of layers below it, at the top of the file or inside a function alike."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "microrobot"

# Lowest first. A module's layer is the first entry its dotted name starts with.
LAYERS = [
    ("schema.params", "schema.records", "schema.resources"),  # dataclass and record machinery
    ("physics",),  # friction, ripple, contact, sensors, monitors: models and their parameters
    ("plant", "control"),  # layouts, stage and tool kinds, the model builder; the controllers
    ("tasks.params",),  # dataclass-only task parameters (and every kind's tasks/KIND/params.py: layer_of)
    ("tasks.registry", "identification.experiment"),  # task kinds: their parameter classes (the task classes
    # load lazily); the identification experiments' parameters and plans
    ("schema.scenario",),  # one scenario: every layer's parameters composed and cross-checked
    ("kernel",),  # records, the compiled loop, columns, the online metrics, Simulation
    ("world",),  # the simulated world between kernel calls: the part in play, obstacles, guards, the true chuck frame
    ("robot",),  # what a real controller has: encoders, force sensors, the camera, the nominal model, commands
    ("tasks",),  # the Task base, skills, phases, one package per task kind
    ("recording",),  # Rerun: reads rows, never drives
    ("results",),  # run directories, outputs, the runner
    ("sweeps",),
    ("identification",),  # fitting recorded data (its experiments sit with the tasks)
    ("interface",),  # the command line, plots, the benchmark, standalone MJCF
]


def layer_of(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 3 and parts[0] == "tasks" and parts[2] == "params":
        module = "tasks.params"  # a task kind's params module sits in the dataclass-only task layer
    best = None
    for rank, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if module == p or module.startswith(p + "."):
                if best is None or len(p) > best[1]:
                    best = (rank, len(p))
    assert best is not None, f"microrobot.{module} is in no layer of tests/test_layers.py"
    return best[0]


def imports(path: Path):
    tree = ast.parse(path.read_text())
    typing_only = set()  # imports under `if TYPE_CHECKING:` are annotations, not dependencies
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            typing_only |= {id(n) for b in node.body for n in ast.walk(b)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("microrobot.") and node.level == 0:
            base = node.module[len("microrobot."):]
            for alias in node.names:  # `from microrobot.pkg import module` imports that module
                sub = PACKAGE.joinpath(*base.split("."), alias.name)
                yield node.lineno, f"{base}.{alias.name}" if sub.with_suffix(".py").exists() or sub.is_dir() else base
        elif isinstance(node, ast.ImportFrom) and node.module == "microrobot":
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("microrobot."):
                    yield node.lineno, alias.name[len("microrobot."):]


def test_every_import_points_down_or_sideways():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        if rel.parts[0] in ("__main__", "__init__") or rel.name == "__init__" and not path.read_text().strip():
            continue  # the entry points (the package facade, __main__); empty package markers
        module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        own = layer_of(module)
        for line, target in imports(path):
            if layer_of(target) > own:
                bad.append(f"microrobot/{rel}.py:{line} imports microrobot.{target} (layer {layer_of(target)} above "
                           f"{own})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_validating_a_scenario_loads_no_simulation():
    """The schema and the task registry import no MuJoCo, numba or kernel: checking a file is cheap."""
    import subprocess
    import sys

    code = ("import sys; from microrobot.schema import scenario; scenario.load('pick_and_place_gantry'); "
            "bad = [m for m in ('mujoco', 'microrobot.kernel.loop', 'microrobot.kernel.sim') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
