"""Per-axis commands: open-loop drives now; the closed-loop controllers build on the same loop."""
