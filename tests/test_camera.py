"""The camera's pure core: the robot file's markers, the geometry of one frame (homography,
centre, heading, cell, confidence), the faults of a frame, the offline JSON line, and the
command's bad input (one line, exit code 2)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from camera_cases import HEIGHT, WIDTH, heading_error, markers_of, names_of, scatter
from hypothesis import given
from hypothesis import strategies as st

from chaincatch.camera.detect import (
    CameraSetup,
    Detector,
    Marker,
    centre_of,
    dictionary_id,
    sighting,
)
from chaincatch.camera.draw import ARENA, CORNER, ROBOT, drawn, jpeg_of
from chaincatch.camera.live import json_line
from chaincatch.camera.synthetic import CLEAN, Renderer
from chaincatch.cli import main
from chaincatch.errors import ConfigError
from chaincatch.gateway.config import radio_config_from_dict
from chaincatch.protocol.messages import ObservedPoses, RobotPose, decode, encode

# --- the robot file's markers -----------------------------------------------------------


def robots(**markers: Any) -> dict[str, Any]:
    return {
        "robots": {
            name: {"driver": "grid", "address16": i + 1, **({} if m is None else {"marker": m})}
            for i, (name, m) in enumerate(markers.items())
        }
    }


def test_a_robots_marker_is_read_and_is_optional() -> None:
    config = radio_config_from_dict(robots(a=4, b=None, c=49))
    assert [r.marker for r in config.robots] == [4, None, 49]


@pytest.mark.parametrize("bad", [3, 0, -1, 1000, "4", 4.0, True])
def test_a_bad_marker_id_says_which_ids_a_robot_may_have(bad: Any) -> None:
    with pytest.raises(ConfigError, match=r"robots\.a\.marker.*ArUco id from 4 to 999"):
        radio_config_from_dict(robots(a=bad))


def test_two_robots_with_one_marker_are_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="'a' and 'b' share marker 7"):
        radio_config_from_dict(robots(a=7, b=7))


def test_a_marker_beyond_the_dictionary_or_no_marker_at_all_is_refused() -> None:
    with pytest.raises(ConfigError, match="dictionary of 50 markers"):
        CameraSetup(8, 6, {"a": 50})
    CameraSetup(8, 6, {"a": 50}, dictionary_id("DICT_4X4_100"))
    with pytest.raises(ConfigError, match="marker = N"):
        CameraSetup(8, 6, {})
    with pytest.raises(ConfigError, match="not an ArUco dictionary"):
        dictionary_id("DICT_9X9_1")


# --- the geometry of one frame, without images --------------------------------------------

# an image 100 px a cell, y down: arena (x, y) at pixel (100 x, 600 - 100 y)
TO_IMAGE = np.array([[100.0, 0, 0], [0, -100.0, 600.0], [0, 0, 1]])


def square(
    x: float, y: float, heading: float, side: float = 0.4, to_image: np.ndarray = TO_IMAGE
) -> np.ndarray:
    """A marker's corners in the image (top-left, top-right, bottom-right, bottom-left as
    printed), centred on arena (x, y), its top edge toward `heading`."""
    front = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
    right = np.array([front[1], -front[0]])
    half = side / 2
    arena = [
        (x, y) + half * (sx * right + sy * front) for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1))
    ]
    pts = cv2.perspectiveTransform(np.array(arena).reshape(-1, 1, 2), to_image)
    return np.asarray(pts).reshape(4, 2)


def marker(i: int, quad: np.ndarray, confidence: float = 1.0) -> Marker:
    return Marker(i, quad, confidence, quad)


def corners(width: int = 6, height: int = 6, to_image: np.ndarray = TO_IMAGE) -> list[Marker]:
    spots = ((0, 0), (width, 0), (width, height), (0, height))
    return [marker(i, square(x, y, 90.0, to_image=to_image)) for i, (x, y) in enumerate(spots)]


SETUP = CameraSetup(6, 6, {"fb1": 4, "fb2": 5})


def test_a_robot_is_placed_in_cells_with_its_heading_counter_clockwise_from_x() -> None:
    seen = sighting(SETUP, (*corners(), marker(4, square(2.3, 4.6, 135.0))), None)
    pose = seen.poses["fb1"]
    assert pose.seen and pose.cell == (2, 4)
    assert pose.x == pytest.approx(2.3) and pose.y == pytest.approx(4.6)
    assert pose.heading == pytest.approx(135.0)
    assert 0.99 <= pose.confidence <= 1.0
    assert seen.poses["fb2"] == RobotPose(False)  # not in the frame: unseen, zeros
    assert seen.fresh and seen.problems == ()


@given(
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
    st.floats(-0.001, 0.001),
    st.floats(-0.001, 0.001),
    st.floats(0.3, 5.7),
    st.floats(0.3, 5.7),
    st.floats(0, 359.9),
)
def test_under_any_perspective_the_pose_is_where_the_robot_stands(
    shear: float, skew: float, px: float, py: float, x: float, y: float, heading: float
) -> None:
    """A camera seen at a slant (a homography with perspective terms): the corners give it
    back, the marker's centre (its diagonals, not its corners' mean) and heading hold."""
    to_image = np.array([[100.0, shear * 100, 50], [skew * 100, -100.0, 650.0], [px, py, 1]])
    quad = square(x, y, heading, to_image=to_image)
    seen = sighting(SETUP, (*corners(to_image=to_image), marker(4, quad)), None)
    pose = seen.poses["fb1"]
    assert pose.x == pytest.approx(x, abs=1e-6) and pose.y == pytest.approx(y, abs=1e-6)
    assert heading_error(pose.heading, heading) < 1e-4
    projected = cv2.perspectiveTransform(np.array([[[x, y]]]), to_image).reshape(2)
    assert np.allclose(centre_of(quad), projected, atol=1e-6)


def test_without_its_corners_a_frame_sees_no_robot_and_says_which_are_missing() -> None:
    some = corners()[:2] + corners()[3:]
    seen = sighting(SETUP, (*some, marker(4, square(2.5, 2.5, 0.0))), None)
    assert not seen.poses["fb1"].seen and seen.homography is None and not seen.fresh
    assert seen.problems == ("corner markers 2 not seen: no arena, no robot seen",)


def test_with_its_corners_hidden_a_frame_uses_the_last_homography_less_sure() -> None:
    first = sighting(SETUP, (*corners(), marker(4, square(1.5, 1.5, 0.0))), None)
    seen = sighting(SETUP, (marker(4, square(3.5, 1.5, 0.0)),), first.homography)
    pose = seen.poses["fb1"]
    assert pose.seen and pose.cell == (3, 1) and not seen.fresh
    assert pose.confidence < first.poses["fb1"].confidence * 0.6
    assert "the last homography is used" in seen.problems[0]


def test_a_hidden_corner_is_stood_in_for_by_the_last_homography_the_others_confirm() -> None:
    first = sighting(SETUP, (*corners(), marker(4, square(1.5, 1.5, 0.0))), None)
    robot = marker(4, square(0.5, 0.5, 0.0))  # parked on corner 0
    seen = sighting(SETUP, (*corners()[1:], robot), first.homography)
    assert seen.checked and not seen.fresh and seen.poses["fb1"].cell == (0, 0)
    assert seen.poses["fb1"].confidence > 0.99
    assert "which the others confirm" in seen.problems[0]
    nudged = TO_IMAGE @ np.array([[1, 0, 40.0], [0, 1, 0], [0, 0, 1]])  # the camera moved
    moved = sighting(SETUP, (*corners(to_image=nudged)[1:], robot), first.homography)
    assert not moved.poses["fb1"].seen and moved.homography is None
    assert "have moved" in moved.problems[0]


def test_a_marker_seen_twice_takes_the_clearer_and_a_strangers_marker_is_named() -> None:
    seen = sighting(
        SETUP,
        (
            *corners(),
            marker(4, square(1.5, 1.5, 0.0), 0.4),
            marker(4, square(4.5, 4.5, 0.0), 0.9),
            marker(9, square(3, 3, 0)),
        ),
        None,
    )
    assert seen.poses["fb1"].cell == (4, 4)
    assert seen.problems == (
        "markers 4 seen twice: the clearer one is taken",
        "markers 9 are no robot's in the robot file",
    )


def test_a_marker_far_off_the_arena_is_taken_as_unseen() -> None:
    seen = sighting(SETUP, (*corners(), marker(4, square(14.0, 3.0, 0.0))), None)
    assert seen.poses["fb1"] == RobotPose(False)
    assert seen.problems == ("fb1's marker seen far off the arena: taken as unseen",)


def test_a_marker_that_is_not_square_on_the_floor_is_less_sure() -> None:
    quad = square(2.5, 2.5, 0.0)
    quad[1] += (30.0, 0.0)  # one corner misread, far off
    pose = sighting(SETUP, (*corners(), marker(4, quad)), None).poses["fb1"]
    assert pose.seen and pose.confidence < 0.85


# --- the JSON line of the offline mode -----------------------------------------------------


def test_the_offline_line_is_the_issues_format() -> None:
    line = json_line(3, 0.1, {"a": RobotPose(True, 2.75, 0.25, 90.0, 0.9), "b": RobotPose(False)})
    assert json.loads(line) == {
        "frame": 3,
        "t": 0.1,
        "robots": {
            "a": {"seen": True, "x": 2.75, "y": 0.25, "cell": [2, 0], "heading": 90.0},
            "b": {"seen": False, "x": None, "y": None, "cell": None, "heading": None},
        },
    }


# --- frames ---------------------------------------------------------------------------------


def test_a_rendered_frame_gives_every_robot_back() -> None:
    names = names_of(6)
    renderer = Renderer(WIDTH, HEIGHT, markers_of(names), CLEAN, seed=1)
    truth = scatter(np.random.default_rng(2), names, corners=False)
    detector = Detector(CameraSetup(WIDTH, HEIGHT, markers_of(names), lens=renderer.lens))
    seen = detector.see(renderer.render(truth).image)
    for name, true in truth.items():
        pose = seen.poses[name]
        assert pose.seen and math.hypot(pose.x - true.x, pose.y - true.y) < 0.1
        assert heading_error(pose.heading, true.heading) < 5.0


def test_a_frame_with_no_arena_in_it_is_a_problem_not_an_error() -> None:
    detector = Detector(CameraSetup(WIDTH, HEIGHT, markers_of(names_of(3))))
    seen = detector.see(np.full((720, 1280, 3), 128, np.uint8))
    assert not any(pose.seen for pose in seen.poses.values())
    assert seen.problems == ("corner markers 0, 1, 2, 3 not seen: no arena, no robot seen",)


# --- bad input ------------------------------------------------------------------------------


def camera(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """`chaincatch camera ARGS` in this process (as the command line runs it): (code, stderr)."""
    code = main(["camera", *args])
    return code, capsys.readouterr().err


def robot_file(
    tmp_path: Path, text: str = '[robots.a]\ndriver = "grid"\naddress16 = "0001"\nmarker = 4\n'
) -> str:
    path = tmp_path / "robots.toml"
    path.write_text(text)
    return str(path)


ARENA_ARGS = "--robots R --width 8 --height 6"
BAD = [
    (f"{ARENA_ARGS} --json", "--source is needed"),
    ("--source x.avi --robots R --height 6 --json", "--width is needed"),
    (f"--source nope.avi {ARENA_ARGS} --json", "no such file"),
    (f"--source 0 {ARENA_ARGS} --dictionary X", "not an ArUco dictionary"),
    (f"--source x.avi {ARENA_ARGS} --calibration R", "not JSON"),
    (f"--source synthetic {ARENA_ARGS} --json", "has no --json"),
    (f"--source 0 {ARENA_ARGS} --marker-height 1", "--marker-height needs --calibration"),
    (f"markers {ARENA_ARGS} --out s.txt", "give a .pdf or a .png"),
    ("markers --charuco --square 30 --marker-size 30 --out b.png", "smaller than its square"),
    ("calibrate nope.png --out lens.json", "no such image"),
    ("calibrate blank.png --out blank.png", "the file exists; give --force"),
    (f"markers {ARENA_ARGS} --out blank.png", "the file exists; give --force"),
    ("calibrate blank.png --out lens.json", "found in 0 image(s)"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_is_one_line_and_exit_code_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: str, message: str
) -> None:
    path = robot_file(tmp_path)
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((60, 80), 128, np.uint8))
    files = (".avi", ".txt", ".png", ".json")
    given = [
        path if a == "R" else str(tmp_path / a) if a.endswith(files) else a for a in args.split()
    ]
    code, err = camera(capsys, *given)
    assert code == 2, err
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


def test_a_repeated_marker_in_the_robot_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (
        '[robots.a]\ndriver = "grid"\naddress16 = "0001"\nmarker = 4\n'
        '[robots.b]\ndriver = "grid"\naddress16 = "0002"\nmarker = 4\n'
    )
    path = robot_file(tmp_path, text)
    code, err = camera(capsys, "--source", "0", "--robots", path, "--width", "8", "--height", "6")
    assert code == 2 and "share marker 4" in err


def test_a_bad_frame_size_is_an_argument_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["camera", "--source", "synthetic", "--frame-size", "10x10"])
    assert stop.value.code == 2
    assert "give WxH in pixels" in capsys.readouterr().err


@pytest.mark.parametrize("board", ["2x5", "7x", "7by5"])
def test_a_bad_board_is_an_argument_error(
    board: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "board.png"
    with pytest.raises(SystemExit) as stop:
        main(["camera", "markers", "--charuco", "--board", board, "--out", str(out)])
    assert stop.value.code == 2
    assert "give COLSxROWS, e.g. 7x5 (3 or more each)" in capsys.readouterr().err
    assert not out.exists()


def test_the_published_image_is_small_and_shows_what_was_found() -> None:
    names = names_of(3)
    renderer = Renderer(WIDTH, HEIGHT, markers_of(names), CLEAN, seed=1)
    setup = CameraSetup(WIDTH, HEIGHT, markers_of(names), lens=renderer.lens)
    image = renderer.render(scatter(np.random.default_rng(3), names, corners=False)).image
    picture = drawn(image, setup, Detector(setup).see(image))
    assert picture.shape == (360, 640, 3)

    def has(colour: tuple[int, int, int]) -> bool:
        return bool((np.abs(picture.astype(int) - colour).sum(axis=2) < 30).any())

    assert has(ROBOT) and has(CORNER) and has(ARENA)
    decoded = cv2.imdecode(np.frombuffer(jpeg_of(picture), np.uint8), cv2.IMREAD_COLOR)
    assert decoded is not None and decoded.shape == picture.shape
    lost = drawn(np.full_like(image, 128), setup, Detector(setup).see(np.full_like(image, 128)))
    assert (lost[..., 2] > 200).any() and not (lost[..., 1] > 200).any()  # only the red words


@given(st.lists(st.tuples(st.floats(-5e4, 5e4), st.floats(-5e4, 5e4)), min_size=4, max_size=4))
def test_whatever_a_marker_looks_like_its_poses_make_a_message_receivers_take(
    points: list[tuple[float, float]],
) -> None:
    """Any quadrilateral read as a robot's marker (a misread, a degenerate one) gives poses
    that encode and decode: a bad frame never sends a message the gateway would refuse."""
    seen = sighting(SETUP, (*corners(), marker(4, np.array(points, dtype=np.float64))), None)
    message = ObservedPoses("g", 1, 0.5, seen.poses)
    assert decode(ObservedPoses, encode(message), "g") == message
