"""The task layer: what happens at phase boundaries, in Python, while the kernel runs the steps between.

base.py      Task (the hooks the runner calls), Stop (a condition that ends a phase), Event
registry.py  TASK_KINDS: task.kind -> its params dataclass, checks, task class and model hook
drive.py     drive(): the kernel between events, the task at them; RunInterrupted and the signals
schedule.py  ScheduledTask: [[moves]] and force.start_s (task.kind = "schedule")
skills.py    generator skills over a small context (move, descend to contact, force hold, grasp, ...)
cycle.py     PartCycleTask: the per-part cycle of registered phases, failure, recovery, guards, progress
table.py     the terminal's metric cells and per-part tables
kinematics.py, part.py   the chuck-frame kinematics and IK; the handled micro-part
pick_and_place/          task.kind = "pick_and_place"
insertion/               task.kind = "insertion"

Importing this package imports nothing: validating a scenario (registry.py and the kinds' params
modules) loads neither MuJoCo nor the kernel.
"""
