"""task.kind = "pick_and_place": params.py (the [task] keys and checks), phases.py (the phases a cycle
composes), task.py (the cycle driver, failure and recovery), results.py (per-part results)."""
