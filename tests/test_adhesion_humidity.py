"""Humidity and the pick-and-place release (issue 18), one part of the gantry demo with ideal sensors:
the cases of scenarios/sweeps/pick_and_place_humidity*.toml. The capillary pull-off of a face does not
depend on RH above layout.adhesion.capillary_min_relative_humidity (0.2), so the release-vs-humidity
boundary is a step there: with one finger wetting and the wafer without a meniscus, the plain release
places below the threshold and loses the part above it; the press strategy places it above it too."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest


DEMO = "pick_and_place_gantry"
ONE_PART = {"sensors.ideal": True, "task.parts": [{"slot": "0_0", "site": "a"}], "task.place.max_force_n": 4e-4}
WET = {"hamaker_j": 1e-19, "surface_tension_n_per_m": 0.073, "contact_angle_rad": 0.3}


def laws(**pairs) -> dict:
    return {f"layout.adhesion.{pair}.{k}": v for pair, keys in pairs.items() for k, v in keys.items()}


ONE_WET_FINGER = laws(finger_left=WET, finger_right={**WET, "contact_angle_rad": 1.5}, part_wafer={"hamaker_j": 1e-19},
                      part_tray=WET)


@pytest.mark.parametrize("rh, strategy, placed", [(0.19, "plain", True), (0.6, "plain", False), (0.6, "press", True)])
def test_one_wet_finger_defeats_a_plain_release_above_the_threshold_and_press_saves_it(run_scenario, rh, strategy,
                                                                                        placed):
    r = run_scenario(DEMO, **ONE_PART, **ONE_WET_FINGER, **{"layout.adhesion.relative_humidity": rh,
                                                            "task.release.strategy": strategy})
    part = r.parts[0]
    assert part["success"] == placed, part["failure_reason"]
    if placed:
        assert abs(part["placement_error_x_m"]) < 0.2e-6 and abs(part["placement_error_y_m"]) < 0.2e-6
    else:
        assert "release" in part["failure_reason"] and "left the wafer with the gripper" in part["failure_reason"]


def test_the_finger_s_pull_off_steps_at_the_threshold_by_the_laws_ratio(run_scenario):
    """The left finger's pull-off (its pad's asperities, each vdW A*r/(6*D0^2) below the threshold, plus the
    meniscus's 4*pi*gamma*r*cos(theta) above it): the ratio of the two runs is the laws' ratio, whatever the
    number of asperities touching."""
    pull = {}
    for rh, strategy in ((0.19, "plain"), (0.6, "press")):
        r = run_scenario(DEMO, **ONE_PART, **ONE_WET_FINGER, **{"layout.adhesion.relative_humidity": rh,
                                                                "task.release.strategy": strategy})
        m = json.loads((Path(r.out_dir) / "metrics.json").read_text())
        pull[rh] = m["contacts"]["finger_left"]["pull_off_force_n"]
    vdw = 1e-19 * 1e-6 / (6 * 0.4e-9 ** 2)
    cap = 4 * math.pi * 0.073 * 1e-6 * math.cos(0.3)
    assert abs(pull[0.6] / pull[0.19] / ((vdw + cap) / vdw) - 1) < 0.02
    assert 10 <= pull[0.19] / vdw <= 200  # some tens of asperities on the pad
