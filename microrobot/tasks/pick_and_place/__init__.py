"""task.kind = "pick_and_place": params.py (the [task] keys and checks), phases.py (the phases a cycle
composes), task.py (its hooks on tasks/cycle.py's driver), results.py (per-part results)."""
