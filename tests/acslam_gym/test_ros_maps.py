"""ROS map_server maps: the three modes, negate, image paths, missing images, export."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from acslam_gym.maps import (
    MapError,
    building_map,
    get_map,
    load_ros_map,
    ros_occupancy,
    save_ros_map,
)

YAML = ("image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: {negate}\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n{mode}")


def _room(grey_inside: int = 254) -> np.ndarray:
    """A 2 m x 1.5 m room (40 x 30 px): black border, ``grey_inside`` elsewhere."""
    img = np.full((30, 40), grey_inside, np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    return img


def _write(tmp_path, img, mode="", negate=0, image="room.pgm", name="room.yaml"):
    Image.fromarray(img).save(tmp_path / "room.pgm" if image == "room.pgm" else image)
    y = tmp_path / name
    y.write_text(YAML.format(image=image, negate=negate, mode=mode))
    return y


# --------------------------------------------------------------- pixel interpretation
def test_trinary_thresholds_as_map_server():
    # p = (255 - x) / 255: x=0 -> 1.0 occupied, x=254 -> 0.004 free, x=128 -> 0.498 unknown
    x = np.array([[0, 89, 90, 128, 205, 206, 254]], np.uint8)
    v = ros_occupancy(x, "trinary", False, 0.65, 0.196)
    # 89 -> p = 0.651 > 0.65 occupied; 90 -> 0.647 unknown; 205 -> 0.19608, not < 0.196
    np.testing.assert_array_equal(v, [[100, 100, -1, -1, -1, 0, 0]])


def test_negate_flips_the_grey_values_not_the_thresholds():
    x = np.array([[0, 128, 254]], np.uint8)
    v = ros_occupancy(x, "trinary", True, 0.65, 0.196)
    np.testing.assert_array_equal(v, [[0, -1, 100]])


def test_scale_mode_grades_the_cells_between_the_thresholds():
    x = np.array([[0, 128, 254]], np.uint8)
    v = ros_occupancy(x, "scale", False, 0.65, 0.196)
    p = (255 - 128) / 255
    assert v[0, 0] == 100 and v[0, 2] == 0
    assert v[0, 1] == int(99 * (p - 0.196) / (0.65 - 0.196))
    # a fully transparent pixel between the thresholds is unknown in scale mode; the
    # alpha channel is left out of the grey average (it is averaged in, in trinary mode)
    rgba = np.array([[[128, 128, 128, 0], [128, 128, 128, 255]]], np.uint8)
    s = ros_occupancy(rgba, "scale", False, 0.65, 0.196)
    assert s[0, 0] == -1 and s[0, 1] == v[0, 1]
    t = ros_occupancy(rgba, "trinary", False, 0.65, 0.196)
    assert t[0, 0] == -1  # (128 * 3 + 0) / 4 = 96: p = 0.62, unknown


def test_raw_mode_takes_the_grey_value_as_the_occupancy():
    x = np.array([[0, 42, 100, 101, 255]], np.uint8)
    np.testing.assert_array_equal(ros_occupancy(x, "raw"), [[0, 42, 100, -1, -1]])
    np.testing.assert_array_equal(ros_occupancy(x, "raw", negate=True),
                                  [[-1, -1, -1, -1, 0]])
    with pytest.raises(MapError, match="mode"):
        ros_occupancy(x, "binary")


# --------------------------------------------------------------- loading whole maps
@pytest.mark.parametrize("mode", ["", "mode: trinary\n", "mode: scale\n", "mode: raw\n"])
def test_each_mode_loads_the_room(tmp_path, mode):
    img = _room()
    if "raw" in mode:  # raw: the values are occupancy percentages
        img = np.where(img == 0, 100, 0).astype(np.uint8)
    spec = load_ros_map(_write(tmp_path, img, mode))
    assert spec.size == pytest.approx((2.0, 1.5))
    assert spec.meta["ros_mode"] == (mode.split(": ")[1].strip() if mode else "trinary")
    cells = spec.meta["ros_cells"]
    assert cells["occupied"] == 2 * 40 + 2 * 28 and cells["unknown"] == 0
    assert cells["free"] == 28 * 38
    x, y, _ = spec.start_pose
    assert 0.5 < x < 1.5 and 0.4 < y < 1.1  # in the middle of the room


def test_unknown_cells_are_obstacles_unless_asked_otherwise(tmp_path):
    img = _room()
    img[5:25, 25:35] = 128  # an unknown patch
    y = _write(tmp_path, img)
    closed = load_ros_map(y)
    opened = load_ros_map(y, unknown_is_obstacle=False)
    assert closed.meta["ros_cells"]["unknown"] == 200
    assert len(closed.walls) > len(opened.walls)
    # scale mode: the same grey (p = 0.498, graded 65) is an obstacle at 50 %, free at 70 %
    ys = _write(tmp_path, img, "mode: scale\n", name="scale.yaml")
    assert load_ros_map(ys).meta["ros_cells"]["partial"] == 200
    assert len(load_ros_map(ys).walls) == len(closed.walls)
    assert len(load_ros_map(ys, obstacle_percent=70).walls) == len(opened.walls)


def test_negated_image_loads_as_the_same_room(tmp_path):
    plain = load_ros_map(_write(tmp_path, _room()))
    neg = load_ros_map(_write(tmp_path, 254 - _room() + 1, negate=1, name="neg.yaml"))
    assert neg.meta["ros_cells"] == plain.meta["ros_cells"]
    np.testing.assert_allclose(np.sort(neg.walls, axis=0), np.sort(plain.walls, axis=0))


def test_relative_and_absolute_image_paths(tmp_path):
    sub = tmp_path / "maps"
    sub.mkdir()
    Image.fromarray(_room()).save(sub / "room.pgm")
    rel = tmp_path / "rel.yaml"  # relative to the yaml's folder, not the working dir
    rel.write_text(YAML.format(image="maps/room.pgm", negate=0, mode=""))
    absolute = tmp_path / "elsewhere" / "abs.yaml"
    absolute.parent.mkdir()
    absolute.write_text(YAML.format(image=str(sub / "room.pgm"), negate=0, mode=""))
    assert load_ros_map(rel).meta["ros_cells"] == load_ros_map(absolute).meta["ros_cells"]


def test_a_missing_image_is_named_in_the_error(tmp_path):
    y = tmp_path / "plan.yaml"
    y.write_text(YAML.format(image="floor_3.pgm", negate=0, mode=""))
    with pytest.raises(MapError, match=r"plan\.yaml: its image 'floor_3\.pgm' was not found"):
        load_ros_map(y)
    y.write_text(YAML.format(image="/no/such/dir/floor_3.pgm", negate=0, mode=""))
    with pytest.raises(MapError, match="/no/such/dir/floor_3.pgm"):
        load_ros_map(y)


@pytest.mark.parametrize("text, match", [
    ("mode: grey\n", "unknown mode"),
    ("", "negate"),
])
def test_bad_mode_and_negate_are_named(tmp_path, text, match):
    Image.fromarray(_room()).save(tmp_path / "room.pgm")
    y = tmp_path / "bad.yaml"
    negate = 2 if match == "negate" else 0
    y.write_text(YAML.format(image="room.pgm", negate=negate, mode=text))
    with pytest.raises(MapError, match=match):
        load_ros_map(y)


def test_save_and_load_round_trip_keeps_walls_and_posts(tmp_path):
    spec = building_map("pillar_hall", 0)
    y = save_ros_map(spec, tmp_path / "hall.yaml", resolution=0.05)
    back = get_map(str(y))
    assert back.size == pytest.approx(spec.size, abs=0.05)
    assert back.n_landmarks == spec.n_landmarks
    d = np.hypot(*(back.landmarks[:, None, :2] - spec.landmarks[None, :, :2]).transpose(2, 0, 1))
    assert d.min(axis=1).max() < 0.05  # every pillar found within a pixel
    with pytest.raises(MapError, match="yaml"):
        save_ros_map(spec, tmp_path / "hall.txt")
