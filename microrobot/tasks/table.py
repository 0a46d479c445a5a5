"""The terminal's metric cells and per-part tables (the CLI, and every part-handling kind's results)."""
from __future__ import annotations


def fmt(value, scale: float = 1.0, digits: str = ".6g", none: str = "never") -> str:
    """A metric for the terminal: `none` where there is no value, booleans in lower case, floats scaled
    to display units and formatted with `digits`, anything else as str."""
    if value is None:
        return none
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return format(value * scale, digits)
    return str(value)


def parts_table(head: tuple, rows: list, notes: list[str], summary: str) -> str:
    """Right-aligned columns under `head`, each row followed by its note (a failure reason; "" for none)
    on a line of its own, then the summary line."""
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    lines = ["  " + "  ".join(h.rjust(w) for h, w in zip(head, widths))]
    for r, note in zip(rows, notes):
        lines.append("  " + "  ".join(c.rjust(w) for c, w in zip(r, widths)))
        if note:
            lines.append(note)
    lines.append(summary)
    return "\n".join(lines)
