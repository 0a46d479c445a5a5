"""task.kind = "insertion": params.py (the [task] keys and checks), model.py (the hole plate), phases.py (the
phases and its cycle), task.py (its hooks on tasks/cycle.py's driver), results.py (per-pin results)."""
