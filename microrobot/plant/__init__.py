"""The plant's plug-ins: what a layout's tool kind builds (tool_kinds.py)."""
