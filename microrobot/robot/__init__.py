"""The robot as a real controller has it: observations, commands, the nominal model (interface.py)."""
