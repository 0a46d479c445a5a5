"""Pick-and-place's additions to the robot model: the obstacle bodies (world/obstacles.py) that stand in
for the resting parts the tool comes near, as many as one disc of the tool's reach can hold."""
from __future__ import annotations

from microrobot.plant.model import add_obstacle_parts
from microrobot.tasks.obstacle_pool import pool_size


def extend_model(spec, scenario) -> None:
    lay = scenario.layout
    sites = [(s.x_m, s.y_m) for s in scenario.task.sites]
    add_obstacle_parts(spec, lay, pool_size(lay, sites, lay.parts.pocket_tolerance_m))
