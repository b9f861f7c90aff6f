import numpy as np
import pytest
from PIL import Image

from acslam_gym.maps import MapError, MapSpec, generate, get_map, load_png, load_ros_map, map_names


@pytest.mark.parametrize("name", ["case1", "sparse", "compressed", "small_room", "empty_room"])
def test_presets_are_consistent(name):
    spec = get_map(name)
    assert spec.size[0] > 0 and spec.walls.shape[1] == 4 and spec.landmarks.shape[1] == 3
    if name in ("case1", "sparse", "compressed"):
        assert spec.size == (5.0, 5.0)  # 500 px at 1 px = 1 cm


def test_compressed_is_denser_than_sparse():
    assert get_map("compressed").n_landmarks > 2 * get_map("sparse").n_landmarks


def test_procedural_is_seeded_and_varied():
    a, b, c = generate(1), generate(1), generate(2)
    assert np.array_equal(a.walls, b.walls) and np.array_equal(a.landmarks, b.landmarks)
    assert a.start_pose == b.start_pose
    assert not (a.size == c.size and np.array_equal(a.landmarks, c.landmarks))
    assert "procedural" in map_names()
    with pytest.raises(MapError, match="seed"):
        get_map("procedural")


def _paper_bitmap(tmp_path):
    img = np.full((200, 300), 255, dtype=np.uint8)  # 3 m x 2 m at 1 cm/px
    img[:, :5] = img[:, -5:] = img[:5, :] = img[-5:, :] = 0  # border walls
    img[80:120, 150:155] = 0  # a short interior wall
    yy, xx = np.mgrid[0:200, 0:300]
    img[(yy - 50) ** 2 + (xx - 60) ** 2 <= 36] = 0  # a landmark of radius 6 px
    path = tmp_path / "paper.png"
    Image.fromarray(img).save(path)
    return path, img


def test_png_loader_finds_walls_and_landmarks(tmp_path):
    path, _ = _paper_bitmap(tmp_path)
    spec = load_png(path)
    assert spec.size == pytest.approx((3.0, 2.0))
    assert spec.n_landmarks == 1
    x, y, r = spec.landmarks[0]
    assert x == pytest.approx(0.605, abs=0.01) and y == pytest.approx(2.0 - 0.505, abs=0.01)
    assert r == pytest.approx(0.06, abs=0.01)
    assert len(spec.walls) >= 8


def test_ros_map_loader(tmp_path):
    _, img = _paper_bitmap(tmp_path)
    Image.fromarray(img).save(tmp_path / "room.pgm")
    (tmp_path / "room.yaml").write_text(
        "image: room.pgm\nresolution: 0.01\norigin: [-1.0, -2.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    spec = load_ros_map(tmp_path / "room.yaml")
    assert spec.size == pytest.approx((3.0, 2.0)) and spec.n_landmarks == 1
    assert spec.meta["ros_origin"] == (-1.0, -2.0, 0.0)
    assert get_map(str(tmp_path / "room.yaml")).n_landmarks == 1


@pytest.mark.parametrize(
    "yaml_text, match",
    [
        ("image: room.pgm\nresolution: 0.01\n", "missing key"),
        (
            "image: nothere.pgm\nresolution: 0.01\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
            "free_thresh: 0.2\n",
            "not found",
        ),
        (
            "image: room.pgm\nresolution: -1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
            "free_thresh: 0.2\n",
            "resolution",
        ),
        (
            "image: room.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.1\n"
            "free_thresh: 0.2\n",
            "free_thresh",
        ),
        (
            "image: room.pgm\nresolution: 0.05\norigin: [0, 0]\noccupied_thresh: 0.65\n"
            "free_thresh: 0.2\n",
            "origin",
        ),
        ("[1, 2", "YAML"),
    ],
)
def test_ros_loader_rejects_broken_files(tmp_path, yaml_text, match):
    Image.fromarray(np.full((10, 10), 255, np.uint8)).save(tmp_path / "room.pgm")
    f = tmp_path / "bad.yaml"
    f.write_text(yaml_text)
    with pytest.raises(MapError, match=match) as err:
        load_ros_map(f)
    assert "bad.yaml" in str(err.value) or "nothere" in str(err.value)


def test_png_loader_rejects_broken_files(tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png at all")
    with pytest.raises(MapError, match="broken.png"):
        load_png(bad)
    with pytest.raises(MapError, match="not found"):
        load_png(tmp_path / "missing.png")
    black = tmp_path / "black.png"
    Image.fromarray(np.zeros((5, 5), np.uint8)).save(black)
    with pytest.raises(MapError, match="no free space"):
        load_png(black)
    with pytest.raises(MapError, match="unknown map"):
        get_map("no_such_map")


def test_mapspec_validation():
    with pytest.raises(MapError, match="radius"):
        MapSpec("m", (1, 1), np.zeros((0, 4)), [[0.5, 0.5, -1.0]], (0.2, 0.2, 0))
    with pytest.raises(MapError, match="outside"):
        MapSpec("m", (1, 1), np.zeros((0, 4)), np.zeros((0, 3)), (2.0, 0.2, 0))
    with pytest.raises(MapError, match="NaN"):
        MapSpec("m", (1, 1), [[0, 0, np.nan, 1]], np.zeros((0, 3)), (0.2, 0.2, 0))
