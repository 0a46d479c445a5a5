"""Load-time checks of the part-handling tasks' sites and tray (issue 19 item 1's last sentence): a
duplicate site, two sites closer than the part's footprint plus the fingers' margin, a part sent to a
site another part goes to, and a tray pitch that leaves the open fingers no room along or across the
opening are one-line ScenarioErrors naming the file and the key (exit 2), nothing created. Validation
only: nothing here runs a simulation."""
import math
import re
from pathlib import Path

import pytest

from conftest import cli_in_process
from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.tasks import params as task_params

DEMO = "pick_and_place_gantry"
SITES_AB = [{"name": "a", "x_m": -0.01, "y_m": 0.01}, {"name": "b", "x_m": -0.01, "y_m": 0.01}]
PARTS_AB = [{"slot": "0_0", "site": "a"}, {"slot": "0_1", "site": "b"}]


def _error(name, sets):
    with pytest.raises(ScenarioError) as e:
        scenario.load(name, sets)
    return str(e.value)


def _sites(dx, dy=0.0):
    return {"task.sites": [{"name": "a", "x_m": -0.01, "y_m": 0.01}, {"name": "b", "x_m": -0.01 + dx, "y_m": 0.01 + dy}],
            "task.parts": PARTS_AB}


@pytest.mark.parametrize("name", [DEMO, "insertion_gantry"])
def test_a_duplicate_site_is_an_error(name):
    msg = _error(name, {"task.sites": SITES_AB, "task.parts": PARTS_AB})
    assert "task.sites[1]" in msg and "duplicate of task.sites[0]" in msg


@pytest.mark.parametrize("name", [DEMO, "insertion_gantry"])
def test_two_parts_to_one_site_is_an_error(name):
    msg = _error(name, {"task.parts": [{"slot": "0_0", "site": "a"}, {"slot": "0_1", "site": "a"}]})
    assert "task.parts[1].site" in msg and "task.parts[0]" in msg


def test_site_spacing_is_the_footprint_plus_the_fingers_reach():
    s = scenario.load(DEMO)
    lay = s.layout
    h = lay.parts.size_m / 2
    # Independent: the closed fingers' outer corners, from the built model's finger geometry.
    m = model.build(lay, s.dt_s).model
    tx, wy = (float(v) for v in m.geom("finger_left").size[:2])
    corner = math.hypot(h + 2 * tx, wy)
    expected = h * math.sqrt(2) + corner + 1e-4
    assert task_params.min_site_spacing(lay) == pytest.approx(expected, rel=1e-12)
    assert expected > 2 * h * math.sqrt(2)  # more than the two footprints alone
    # Just beyond the limit loads (any direction); just inside it does not, naming the key and the distance.
    for ux, uy in ((1.0, 0.0), (0.0, 1.0), (math.sqrt(0.5), math.sqrt(0.5))):
        scenario.load(DEMO, _sites(1.001 * expected * ux, 1.001 * expected * uy))
        msg = _error(DEMO, _sites(0.999 * expected * ux, 0.999 * expected * uy))
        assert "task.sites[1]" in msg and f"{expected:g}" in msg
    msg = _error(DEMO, _sites(2e-4))  # the held-out case: 0.2 mm
    assert "0.0002 m away" in msg


def test_insertion_sites_keep_their_plate_pieces_apart():
    s = scenario.load("insertion_gantry")
    spacing = s.task.hole.plate_size_m * math.sqrt(2)
    assert spacing > task_params.min_site_spacing(s.layout)
    scenario.load("insertion_gantry", _sites(1.001 * spacing))
    assert "task.sites[1]" in _error("insertion_gantry", _sites(0.999 * spacing))


def test_the_finger_constants_are_the_models():
    s = scenario.load(DEMO)
    m = model.build(s.layout, s.dt_s).model
    tx, wy = m.geom("finger_left").size[:2]
    assert 2 * tx == task_params.FINGER_THICKNESS_M and wy == task_params.FINGER_HALF_WIDTH_M


def _pitch_limit(lay, home):
    """The smallest clear pitch, by bisection on an independent test: does either open finger's box (at
    home, the model's geometry) come within 1e-4 of a neighbour's square, in x and y at once?"""
    h, t, w, c = lay.parts.size_m / 2, task_params.FINGER_THICKNESS_M, task_params.FINGER_HALF_WIDTH_M, 1e-4

    def hits(p):
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                if (i, j) == (0, 0):
                    continue
                for side in (-1, 1):
                    fx = sorted((side * home, side * (home + t)))
                    gx = max(i * p - h - fx[1], fx[0] - (i * p + h))
                    gy = max(j * p - h - w, -w - (j * p + h))
                    if gx < c and gy < c:
                        return True
        return False
    lo, hi = 2 * h, 5e-3
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if hits(mid) else (lo, mid)
    return hi


@pytest.mark.parametrize("home, where", [(2.5e-4, "along the opening"), (2.0e-4, "across it")])
def test_the_tray_pitch_must_leave_the_open_fingers_room_in_x_and_y(home, where):
    lay = scenario.load(DEMO).layout
    limit = _pitch_limit(lay, home)
    sets = {"layout.axes.grip.home": home}
    scenario.load(DEMO, {**sets, "layout.parts.pitch_m": limit * 1.001})
    msg = _error(DEMO, {**sets, "layout.parts.pitch_m": limit * 0.999})
    assert "layout.parts.pitch_m" in msg and where in msg
    if where == "across it":  # fingers close to the part: only the row beside it (y) is in the way
        assert limit == pytest.approx(lay.parts.size_m / 2 + task_params.FINGER_HALF_WIDTH_M + 1e-4, rel=1e-9)
        # The same pitch with the fingers opened wider (clear of the row's x extent) is fine.
        scenario.load(DEMO, {"layout.axes.grip.home": 2.5e-4, "layout.parts.pitch_m": limit * 0.999})


def test_the_pitch_check_applies_to_insertion_too():
    assert "layout.parts.pitch_m" in _error("insertion_gantry", {"layout.parts.pitch_m": 6e-4})


def test_the_errors_are_one_line_naming_the_file_and_key(tmp_path):
    text = (Path(__file__).parent.parent / "scenarios" / f"{DEMO}.toml").read_text()
    bad = tmp_path / "close.toml"
    bad.write_text(re.sub(r"(?m)^x_m = 0\.0$", "x_m = -0.0098", text, count=1))  # site b 0.2 mm from site a
    r = cli_in_process("run", str(bad), "--no-record", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and str(bad) in line and "task.sites[1]" in line
    assert not (tmp_path / "o").exists()
