"""Per-axis controllers: each module declares a controller kind (kind.py), registry.py lists them and
holds the compiled per-step dispatch; config.py the scenario keys generated from them."""
