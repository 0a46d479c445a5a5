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
    ("design",),  # tools that read a whole scenario: the force loop's linear analysis, the gain tuner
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


def _module_of(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def imports(path: Path, module: str | None = None):
    """(line, module) of every import of the package in a file: at the top, inside a function, under
    `if TYPE_CHECKING:` and relative ones alike (an annotation-only import is still a dependency of
    the code's meaning, and a cycle through one is a cycle)."""
    tree = ast.parse(path.read_text())
    own = module or _module_of(path)
    package = own if path.name == "__init__.py" else own.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the file's package, up level - 1
                parts = package.split(".") if package else []
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            elif node.module == "microrobot":
                base = ""
            elif node.module and node.module.startswith("microrobot."):
                base = node.module[len("microrobot."):]
            else:
                continue
            for alias in node.names:  # `from microrobot.pkg import module` imports that module
                name = f"{base}.{alias.name}" if base else alias.name
                sub = PACKAGE.joinpath(*name.split("."))
                yield node.lineno, name if sub.with_suffix(".py").exists() or sub.is_dir() else base
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("microrobot."):
                    yield node.lineno, alias.name[len("microrobot."):]


def _modules():
    """(module, path) of every module but the entry points (the package facade, __main__) and empty
    package markers."""
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        if rel.parts[0] in ("__main__", "__init__") or rel.name == "__init__" and not path.read_text().strip():
            continue
        yield _module_of(path), path


def test_every_import_points_down_or_sideways():
    bad = []
    for module, path in _modules():
        own = layer_of(module)
        for line, target in imports(path):
            if target and layer_of(target) > own:
                bad.append(f"microrobot/{path.relative_to(PACKAGE)}:{line} imports microrobot.{target} (layer "
                           f"{layer_of(target)} above {own})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_module_imports_itself_through_others():
    """No import cycle between modules (every import counted, sideways ones too): a cycle makes two
    modules one, whatever their folders say, and hides which one to change."""
    graph = {module: set() for module, _ in _modules()}
    for module, path in _modules():
        graph[module] |= {t for _, t in imports(path) if t in graph and t != module}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, "import cycles:\n" + "\n".join(
        " <-> ".join(c) + ": " + "; ".join(f"{a} imports {sorted(graph[a] & set(c))}" for a in c) for c in cycles)


def test_the_layer_test_sees_every_kind_of_import(tmp_path):
    """imports() counts what the layer and cycle tests must see: annotation-only, function-level and
    relative imports, and `from microrobot.pkg import module`."""
    text = ("from __future__ import annotations\nfrom typing import TYPE_CHECKING\n"
            "if TYPE_CHECKING:\n    from microrobot.schema.scenario import Scenario\n"
            "def f():\n    from microrobot.kernel import sim\n"
            "from . import registry\nfrom ..plant.model import build\nimport microrobot.physics.lugre\n")
    path = tmp_path / "probe.py"
    path.write_text(text)
    found = sorted(t for _, t in imports(path, module="control.probe"))
    assert found == ["control.registry", "kernel.sim", "physics.lugre", "plant.model", "schema.scenario"]


def test_validating_a_scenario_loads_no_simulation():
    """The schema and the task registry import no MuJoCo, numba or kernel: checking a file is cheap."""
    import subprocess
    import sys

    code = ("import sys; from microrobot.schema import scenario; scenario.load('pick_and_place_gantry'); "
            "bad = [m for m in ('mujoco', 'microrobot.kernel.loop', 'microrobot.kernel.sim') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
