"""Tests for jaxprm.map_files: every format round-trips, bad input raises."""

from __future__ import annotations

import re
from pathlib import Path

import jax
import numpy as np
import pytest
from PIL import Image

from jaxprm import plot
from jaxprm.map_files import (
    MAX_PIXELS,
    classify_pixels,
    load_map,
    read_map_data,
    reference_problem,
    save_movingai_map,
    save_ros_map,
)
from jaxprm.maps import (
    MAX_MAP_SIDE,
    GridMap,
    pixel_to_world,
    sdf_at,
    stack_maps,
)

MAPS = Path(__file__).resolve().parent.parent / "maps"


def _occ(seed=0, shape=(9, 14)):
    occ = np.random.default_rng(seed).random(shape) < 0.3
    occ[0, 0] = False
    return occ


def _raises(path, problem, exc=ValueError):
    """pytest.raises matching a message that names `path` and `problem`."""
    return pytest.raises(exc, match=re.escape(str(path)) + ".*" + problem)


def _write_yaml(path: Path, **keys) -> Path:
    lines = []
    for k, v in keys.items():
        lines.append(f"{k}: {v}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _grey_image(tmp_path: Path, values, name="grey.png") -> Path:
    img = np.asarray(values, np.uint8)
    p = tmp_path / name
    Image.fromarray(img, mode="L").save(p)
    return p


# --------------------------------------------------------------------------
# Round trips.


@pytest.mark.parametrize("image_format", ["pgm", "png"])
def test_ros_map_round_trip(tmp_path, image_format):
    occ = _occ()
    path = save_ros_map(
        occ,
        tmp_path / "m.yaml",
        0.25,
        (-1.5, 2.0),
        image_format=image_format,
        reference_start=(0, 0),
        reference_goal=(13, 8),
    )
    assert (tmp_path / f"m.{image_format}").is_file()
    m = load_map(path)
    assert isinstance(m, GridMap)
    assert m.shape == occ.shape
    np.testing.assert_array_equal(np.asarray(m.occupancy), occ)
    assert float(m.resolution) == 0.25
    np.testing.assert_allclose(np.asarray(m.origin), [-1.5, 2.0])
    start, goal = reference_problem(path)
    assert start.dtype == np.float64 and start.shape == (2,)
    np.testing.assert_allclose(start, [-1.5 + 0.5 * 0.25, 2.0 + 8.5 * 0.25])
    np.testing.assert_allclose(
        goal, np.asarray(pixel_to_world(m, np.array([13, 8]))), atol=1e-6
    )


def test_save_ros_map_from_grid_map_uses_its_frame(tmp_path):
    gm = GridMap.from_occupancy(_occ(1), 0.05, (3.0, -4.0))
    path = save_ros_map(gm, tmp_path / "g.yaml")
    m = load_map(path)
    np.testing.assert_array_equal(np.asarray(m.occupancy), _occ(1))
    assert float(m.resolution) == pytest.approx(0.05)
    np.testing.assert_allclose(np.asarray(m.origin), [3.0, -4.0])
    np.testing.assert_allclose(np.asarray(m.sdf), np.asarray(gm.sdf))
    assert reference_problem(path) is None


def test_ros_yaml_reads_exponent_floats_without_a_dot(tmp_path):
    # ROS map_server (YAML 1.2) reads `5e-2` as a number; YAML 1.1 would
    # make it a string.
    occ = _occ()
    save_ros_map(occ, tmp_path / "m.yaml", 0.05)
    path = _write_yaml(
        tmp_path / "sci.yaml",
        image="m.pgm",
        resolution="5e-2",
        origin="[-1E1, 2e+0, 0]",
        occupied_thresh="65e-2",
        free_thresh="1.96e-1",
        negate=0,
    )
    m = load_map(path)
    assert float(m.resolution) == np.float32(0.05)
    np.testing.assert_array_equal(np.asarray(m.origin), [-10.0, 2.0])
    np.testing.assert_array_equal(np.asarray(m.occupancy), occ)
    with _raises(path, "resolution=inf must be finite and > 0"):
        load_map(_write_yaml(path, image="m.pgm", resolution="1e400"))


def test_explicit_resolution_and_origin_override_yaml(tmp_path):
    path = save_ros_map(
        _occ(),
        tmp_path / "m.yaml",
        0.5,
        (1.0, 1.0),
        reference_start=(2, 3),
        reference_goal=(4, 5),
    )
    m = load_map(path, resolution=2.0, origin=(10.0, 20.0, 0.7))
    assert float(m.resolution) == 2.0
    np.testing.assert_allclose(np.asarray(m.origin), [10.0, 20.0])
    start, _ = reference_problem(path, resolution=2.0, origin=(10.0, 20.0))
    np.testing.assert_allclose(start, [10.0 + 2.5 * 2, 20.0 + (9 - 3.5) * 2])


def test_yaml_image_path_relative_and_absolute(tmp_path):
    sub = tmp_path / "images"
    sub.mkdir()
    _grey_image(sub, np.where(_occ(), 0, 254), name="a.pgm")
    rel = _write_yaml(tmp_path / "rel.yaml", image="images/a.pgm", resolution=1)
    absolute = _write_yaml(
        tmp_path / "abs.yaml", image=str(sub / "a.pgm"), resolution=1
    )
    for path in (rel, absolute):
        occ = read_map_data(path).occupancy
        np.testing.assert_array_equal(occ, _occ())


# Grey values and their classes under the default thresholds
# (p = (255 - v) / 255; occupied p > 0.65, free p < 0.196).
VALUES = np.array([[0, 50, 100, 128, 200, 205, 230, 254, 255]], np.uint8)
EXPECTED = {
    # (mode, negate): class of each value; "#" occupied, "?" unknown, "."
    # free.
    ("trinary", 0): "##????...",
    ("scale", 0): "##.......",
    # raw: v > 100 unknown; v / 100 against the thresholds.
    ("raw", 0): "..#??????",
    ("trinary", 1): ".???#####",
    ("scale", 1): "....#####",
    ("raw", 1): "????.....",
}


@pytest.mark.parametrize("mode, negate", sorted(EXPECTED))
def test_modes_and_negate(tmp_path, mode, negate):
    _grey_image(tmp_path, VALUES, "v.pgm")
    path = _write_yaml(
        tmp_path / "v.yaml",
        image="v.pgm",
        resolution=0.1,
        origin="[0.0, 0.0, 0.0]",
        negate=negate,
        occupied_thresh=0.65,
        free_thresh=0.196,
        mode=mode,
    )
    want = np.array([list(EXPECTED[mode, negate])])
    data = read_map_data(path)
    np.testing.assert_array_equal(data.unknown, want == "?")
    np.testing.assert_array_equal(data.occupancy, want != ".")
    free_unknown = read_map_data(path, unknown_is_obstacle=False)
    np.testing.assert_array_equal(free_unknown.occupancy, want == "#")
    m = load_map(path, unknown_is_obstacle=False)
    np.testing.assert_array_equal(np.asarray(m.occupancy), want == "#")


def test_unknown_cells_from_map_saver_value(tmp_path):
    occ = _occ()
    unknown = np.zeros_like(occ)
    unknown[2:4, 5:9] = True
    occ[unknown] = False
    path = save_ros_map(occ, tmp_path / "u.yaml", 1.0, (0, 0), unknown=unknown)
    data = read_map_data(path)
    np.testing.assert_array_equal(data.unknown, unknown)
    np.testing.assert_array_equal(data.occupancy, occ | unknown)
    data = read_map_data(path, unknown_is_obstacle=False)
    np.testing.assert_array_equal(data.occupancy, occ)


def test_colour_channels_are_averaged(tmp_path):
    # Yellow: channel mean 170 (p = 0.33, unknown), although its luma (226)
    # would be free; red: mean 85 (p = 0.67, occupied).
    rgb = np.zeros((1, 3, 3), np.uint8)
    rgb[0, 0] = (255, 255, 0)
    rgb[0, 1] = (255, 0, 0)
    rgb[0, 2] = (255, 255, 255)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    data = read_map_data(tmp_path / "c.png")
    np.testing.assert_array_equal(data.unknown, [[True, False, False]])
    np.testing.assert_array_equal(data.occupancy, [[True, True, False]])


def test_alpha_channel_follows_map_server(tmp_path):
    rgba = np.zeros((1, 3, 4), np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # opaque white: free
    rgba[0, 1] = (255, 255, 255, 0)  # transparent white
    rgba[0, 2] = (128, 128, 128, 0)  # transparent grey (p = 0.5)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "a.png")
    kw = dict(image="a.png", resolution=1)
    trinary = _write_yaml(tmp_path / "t.yaml", mode="trinary", **kw)
    scale = _write_yaml(tmp_path / "s.yaml", mode="scale", **kw)
    # Trinary averages alpha in: transparent white has mean 191 -> unknown;
    # transparent grey has mean 96 -> p = 0.62 -> unknown.
    np.testing.assert_array_equal(
        read_map_data(trinary).unknown, [[False, True, True]]
    )
    # Scale ignores alpha in the mean; a transparent intermediate pixel is
    # unknown, a transparent free pixel stays free.
    data = read_map_data(scale)
    np.testing.assert_array_equal(data.unknown, [[False, False, True]])
    np.testing.assert_array_equal(data.occupancy, [[False, False, True]])


def test_palette_and_binary_images(tmp_path):
    occ = _occ(2)
    img = Image.fromarray(np.where(occ, 0, 255).astype(np.uint8), mode="L")
    img.convert("1").save(tmp_path / "b.png")
    img.convert("P").save(tmp_path / "p.png")
    img.convert("RGB").save(tmp_path / "r.bmp")
    for name in ("b.png", "p.png", "r.bmp"):
        got = read_map_data(tmp_path / name).occupancy
        np.testing.assert_array_equal(got, occ, err_msg=name)


def test_sixteen_bit_image_is_scaled(tmp_path):
    img = np.array([[0, 30000, 65535]], np.uint16)
    Image.fromarray(img).save(tmp_path / "w.png")
    data = read_map_data(tmp_path / "w.png")
    # 30000 / 257 = 116.7 -> p = 0.54 -> unknown.
    np.testing.assert_array_equal(data.unknown, [[False, True, False]])
    np.testing.assert_array_equal(data.occupancy, [[True, True, False]])


def test_bare_png_defaults_and_overrides(tmp_path):
    occ = _occ(3)
    p = _grey_image(tmp_path, np.where(occ, 10, 250), "bare.png")
    m = load_map(p)
    np.testing.assert_array_equal(np.asarray(m.occupancy), occ)
    assert float(m.resolution) == 1.0
    np.testing.assert_allclose(np.asarray(m.origin), [0.0, 0.0])
    m = load_map(p, 0.1, (5.0, 6.0))
    assert float(m.resolution) == pytest.approx(0.1)
    np.testing.assert_allclose(np.asarray(m.origin), [5.0, 6.0])
    assert reference_problem(p) is None


def test_jpeg_image(tmp_path):
    occ = np.zeros((16, 16), bool)
    occ[4:12, 4:12] = True
    Image.fromarray(np.where(occ, 0, 255).astype(np.uint8)).save(
        tmp_path / "j.jpg", quality=95
    )
    np.testing.assert_array_equal(
        read_map_data(tmp_path / "j.jpg").occupancy, occ
    )


def test_movingai_round_trip(tmp_path):
    occ = _occ(4)
    path = save_movingai_map(occ, tmp_path / "m.map")
    m = load_map(path)
    np.testing.assert_array_equal(np.asarray(m.occupancy), occ)
    assert float(m.resolution) == 1.0
    assert reference_problem(path) is None
    m = load_map(path, resolution=0.5)
    assert float(m.resolution) == 0.5


def test_movingai_terrain_characters(tmp_path):
    path = tmp_path / "t.map"
    path.write_text("type octile\nheight 2\nwidth 4\nmap\n.GS@\nOTW.\n")
    np.testing.assert_array_equal(
        read_map_data(path).occupancy,
        [[False, False, False, True], [True, True, True, False]],
    )
    # CRLF line ends and a trailing blank line are fine.
    path.write_bytes(b"type octile\r\nheight 1\r\nwidth 2\r\nmap\r\n.@\r\n\r\n")
    np.testing.assert_array_equal(
        read_map_data(path).occupancy, [[False, True]]
    )


@pytest.mark.parametrize("dtype", [bool, np.int8, np.int64, np.uint8])
def test_npy_round_trip(tmp_path, dtype):
    occ = _occ(5)
    np.save(tmp_path / "m.npy", occ.astype(dtype))
    m = load_map(tmp_path / "m.npy", 0.2)
    np.testing.assert_array_equal(np.asarray(m.occupancy), occ)
    assert float(m.resolution) == pytest.approx(0.2)
    assert reference_problem(tmp_path / "m.npy") is None


def test_classify_pixels_never_both():
    v = np.arange(256, dtype=np.float64)[None]
    for mode in ("trinary", "scale", "raw"):
        for negate in (False, True):
            occ, unk = classify_pixels(v, negate=negate, mode=mode)
            assert not (occ & unk).any()


# --------------------------------------------------------------------------
# Shipped maps.


def test_warehouse_map_and_reference_problem():
    path = MAPS / "warehouse.yaml"
    m = load_map(path)
    assert m.shape == (550, 897)
    assert float(m.resolution) == 1.0
    np.testing.assert_allclose(np.asarray(m.origin), [0.0, 0.0])
    start, goal = reference_problem(path)
    np.testing.assert_allclose(start, [50.5, 499.5])
    np.testing.assert_allclose(goal, [847.5, 49.5])
    d = np.asarray(jax.jit(sdf_at)(m, np.stack([start, goal])))
    assert (d >= 3.0).all(), d
    occ = np.asarray(m.occupancy)
    assert not occ[50, 50] and not occ[500, 847]


@pytest.mark.parametrize(
    "name", ["narrow_passage.yaml", "cluttered.yaml", "office.yaml"]
)
def test_shipped_reference_problems_are_free(name):
    path = MAPS / name
    data = read_map_data(path)
    start, goal = reference_problem(path)
    for px, xy in ((data.reference_start, start), (data.reference_goal, goal)):
        col, row = (int(v) for v in px)
        assert not data.occupancy[row, col]
        h = data.occupancy.shape[0]
        np.testing.assert_allclose(
            xy,
            [
                data.origin[0] + (col + 0.5) * data.resolution,
                data.origin[1] + (h - row - 0.5) * data.resolution,
            ],
        )


def test_render_map_png(tmp_path):
    from jaxprm.plot import render_map_png

    m = load_map(MAPS / "maze.map")
    out = render_map_png(m, tmp_path / "maze.png", title="maze")
    with Image.open(out) as im:
        assert im.size[0] > 100


def test_render_single_row_and_very_tall_maps(tmp_path):
    from jaxprm.plot import MAX_FIGURE_INCHES, render_map_png, render_plan_png

    row = np.zeros((1, 20), bool)
    row[0, 5] = True  # a one-row map with both kinds of cell
    tall = np.zeros((3000, 3), bool)
    tall[1000, 1] = True
    for name, occ in (("row", row), ("tall", tall)):
        m = GridMap.from_occupancy(occ)
        out = render_map_png(m, tmp_path / f"{name}.png")
        with Image.open(out) as im:
            assert 0 < im.size[1] <= MAX_FIGURE_INCHES * 110

    class NoPath:  # a failed plan: no roadmap, no waypoints
        def raw_waypoints(self):
            return np.zeros((0, 2))

        waypoints = raw_waypoints

    out = render_plan_png(
        GridMap.from_occupancy(tall),
        NoPath(),
        (1.5, 10.0),
        (1.5, 2990.0),
        tmp_path / "p.png",
    )
    with Image.open(out) as im:
        assert 0 < im.size[1] <= MAX_FIGURE_INCHES * 110


# --------------------------------------------------------------------------
# Bad input.


def test_missing_files(tmp_path):
    missing = tmp_path / "nope.yaml"
    with _raises(missing, "not found", FileNotFoundError):
        load_map(missing)
    with _raises(missing, "not found", FileNotFoundError):
        reference_problem(missing)
    path = _write_yaml(tmp_path / "m.yaml", image="gone.pgm", resolution=1)
    with _raises(tmp_path / "gone.pgm", "not found", FileNotFoundError):
        load_map(path)


def test_unknown_extension(tmp_path):
    path = tmp_path / "m.txt"
    path.write_text("hello")
    with _raises(path, "unknown map file extension '.txt'"):
        load_map(path)
    with _raises(path, "unknown map file extension"):
        reference_problem(path)


def test_directory_is_rejected(tmp_path):
    d = tmp_path / "dir.yaml"
    d.mkdir()
    with _raises(d, "not a regular file"):
        load_map(d)


@pytest.mark.parametrize(
    "text, problem",
    [
        ("image: [unclosed\n", "malformed YAML: line 2, column 1: expected"),
        ("image: a: b\n", "malformed YAML: line 1, column 9: mapping values"),
        ("- image: a.pgm\n", "must be a mapping"),
        ("just a string\n", "must be a mapping"),
        ("", "must be a mapping"),
        ("resolution: 1.0\n", "missing required key 'image'"),
        ("image: a.pgm\n", "missing required key 'resolution'"),
        ("image: 5\nresolution: 1\n", "image must be a non-empty file name"),
        ("image: a.pgm\nresolution: abc\n", "resolution must be a number"),
        ("image: a.pgm\nresolution: true\n", "resolution must be a number"),
        ("image: a.pgm\nresolution: 0\n", r"resolution=0 must be finite"),
        ("image: a.pgm\nresolution: -0.5\n", "must be finite and > 0"),
        ("image: a.pgm\nresolution: .nan\n", "must be finite and > 0"),
        ("image: a.pgm\nresolution: .inf\n", "must be finite and > 0"),
        ("image: a.pgm\nresolution: 1\norigin: 3\n", "origin must be"),
        ("image: a.pgm\nresolution: 1\norigin: [1]\n", "origin must be"),
        ("image: a.pgm\nresolution: 1\norigin: [a, 0, 0]\n", "origin must"),
        ("image: a.pgm\nresolution: 1\nnegate: 2\n", "negate must be 0 or 1"),
        ("image: a.pgm\nresolution: 1\nmode: fancy\n", "mode must be one of"),
        (
            "image: a.pgm\nresolution: 1\noccupied_thresh: 1.5\n",
            r"occupied_thresh must be a number in \[0, 1\]",
        ),
        (
            "image: a.pgm\nresolution: 1\nfree_thresh: -0.1\n",
            r"free_thresh must be a number in \[0, 1\]",
        ),
        (
            "image: a.pgm\nresolution: 1\nfree_thresh: high\n",
            r"free_thresh must be a number in \[0, 1\]",
        ),
        (
            "image: a.pgm\nresolution: 1\nfree_thresh: 0.8\n",
            "free_thresh=0.8 exceeds occupied_thresh",
        ),
        (
            "image: a.pgm\nresolution: 1\nreference_start: [1, 2]\n",
            "give both reference_start and reference_goal",
        ),
        (
            "image: a.pgm\nresolution: 1\nreference_start: [1]\n"
            "reference_goal: [1, 2]\n",
            r"reference_start must be \[column, row\]",
        ),
    ],
)
def test_malformed_yaml(tmp_path, text, problem):
    _grey_image(tmp_path, np.full((4, 5), 254), "a.pgm")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with _raises(path, problem):
        load_map(path)
    with _raises(path, problem):
        reference_problem(path)


def test_reference_pixel_outside_image(tmp_path):
    _grey_image(tmp_path, np.full((4, 5), 254), "a.pgm")
    path = _write_yaml(
        tmp_path / "r.yaml",
        image="a.pgm",
        resolution=1,
        reference_start="[0, 0]",
        reference_goal="[5, 1]",
    )
    with _raises(path, "reference_goal.*outside the 5 x 4 image"):
        load_map(path)
    with _raises(path, "reference_goal.*outside"):
        reference_problem(path)


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": float("nan")}, "resolution"),
        ({"origin": (1.0,)}, "origin"),
        ({"origin": (np.inf, 0.0)}, "origin"),
    ],
)
def test_bad_explicit_arguments(tmp_path, kwargs, problem):
    path = save_movingai_map(_occ(), tmp_path / "m.map")
    with _raises(path, problem):
        load_map(path, **kwargs)


@pytest.mark.parametrize(
    "text, problem",
    [
        ("type octile\nheight 1\nwidth 1\n", "malformed MovingAI header"),
        ("height 1\ntype octile\nwidth 1\nmap\n.\n", "line 1 must be 'type"),
        ("type octile\nheight 1\nwidth 1\nmaps\n.\n", "expected 'map'"),
        ("type octile\nheight x\nwidth 1\nmap\n.\n", "height must be"),
        ("type octile\nheight 1\nwidth -1\nmap\n.\n", "width must be"),
        ("type octile\nheight 1\nheight 1\nmap\n.\n", "repeated 'height'"),
        ("type octile\nsize 1\nwidth 1\nmap\n.\n", "malformed MovingAI header"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n", "has 1 rows.*height 2"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", "has 2 rows"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n...\n", "row 1 has 3"),
        ("type octile\nheight 1\nwidth 2\nmap\n.x\n", "character 'x'"),
        ("type octile\nheight 1\nwidth 2\nmap\n. \n", "character ' '"),
        ("type octile\nheight 0\nwidth 0\nmap\n", "zero size"),
        ("type octile\nheight 20000\nwidth 20000\nmap\n", "exceeds the limit"),
        (
            "type octile\nheight 1\nwidth 40000\nmap\n",
            f"exceeds {MAX_MAP_SIDE} cells a side",
        ),
    ],
)
def test_malformed_movingai(tmp_path, text, problem):
    path = tmp_path / "bad.map"
    path.write_text(text)
    with _raises(path, problem):
        load_map(path)


def test_movingai_not_ascii(tmp_path):
    path = tmp_path / "bad.map"
    path.write_bytes(b"type octile\nheight 1\nwidth 1\nmap\n\xff\n")
    with _raises(path, "not ASCII"):
        load_map(path)


@pytest.mark.parametrize(
    "array, problem",
    [
        (np.zeros(5, bool), "must be a 2-D"),
        (np.zeros((2, 2, 2), bool), "must be a 2-D"),
        (np.zeros((0, 3), bool), "zero size"),
        (np.zeros((3, 3), np.float32), "bool or 0/1 integers"),
        (np.array([[0, 1], [2, 0]]), "only 0 and 1"),
        (np.array([[None, 1]], dtype=object), "bool or 0/1 integers"),
    ],
)
def test_bad_npy(tmp_path, array, problem):
    path = tmp_path / "bad.npy"
    np.save(path, array, allow_pickle=True)
    with _raises(path, problem):
        load_map(path)


def test_npy_garbage(tmp_path):
    path = tmp_path / "bad.npy"
    path.write_bytes(b"not an npy file at all")
    with _raises(path, "not a valid .npy file"):
        load_map(path)


def test_image_pil_cannot_open(tmp_path):
    path = tmp_path / "bad.png"
    path.write_bytes(b"\x89PNG garbage that is not an image")
    with _raises(path, "cannot open image: not an image of a known format"):
        load_map(path)
    yaml_path = _write_yaml(tmp_path / "m.yaml", image="bad.png", resolution=1)
    with _raises(path, "cannot open image"):
        load_map(yaml_path)


def test_truncated_image(tmp_path):
    path = tmp_path / "short.pgm"
    path.write_bytes(b"P5\n10 10\n255\n" + bytes(20))
    with _raises(path, "cannot decode or convert image"):
        load_map(path)


@pytest.mark.parametrize(
    "width, height",
    [(10_001, 10_000), (20_000, 10_000)],  # above ours; above PIL's hard limit
)
def test_decompression_bomb_is_rejected_from_header(tmp_path, width, height):
    assert width * height > MAX_PIXELS
    # A header only: nothing is decoded, so the test stays fast.
    path = tmp_path / "bomb.pgm"
    path.write_bytes(f"P5\n{width} {height}\n255\n".encode())
    with _raises(path, "decompression bomb"):
        load_map(path)
    yaml_path = _write_yaml(tmp_path / "b.yaml", image="bomb.pgm", resolution=1)
    with _raises(path, "decompression bomb"):
        load_map(yaml_path)


def test_save_errors(tmp_path):
    with pytest.raises(ValueError, match="2-D"):
        save_ros_map(np.zeros(3, bool), tmp_path / "a.yaml", 1.0, (0, 0))
    with pytest.raises(ValueError, match="0/1"):
        save_ros_map(np.full((2, 2), 3), tmp_path / "a.yaml", 1.0, (0, 0))
    with pytest.raises(ValueError, match="image_format"):
        save_ros_map(_occ(), tmp_path / "a.yaml", 1.0, (0, 0), "gif")
    with pytest.raises(ValueError, match="resolution"):
        save_ros_map(_occ(), tmp_path / "a.yaml", -1.0, (0, 0))
    with pytest.raises(ValueError, match="both"):
        save_ros_map(_occ(), tmp_path / "a.yaml", reference_start=(0, 0))
    with pytest.raises(ValueError, match="outside"):
        save_ros_map(
            _occ(),
            tmp_path / "a.yaml",
            reference_start=(0, 0),
            reference_goal=(14, 0),
        )
    with pytest.raises(ValueError, match="2-D"):
        save_movingai_map(np.zeros((0, 2), bool), tmp_path / "a.map")


def test_plot_roadmap_path_and_markers():
    from matplotlib.figure import Figure

    from jaxprm.plot import (
        plot_map,
        plot_path,
        plot_roadmap,
        plot_start_goal,
    )

    m = GridMap.from_occupancy(_occ(), 0.5, (1.0, 2.0))
    nodes = np.array([[1.5, 2.5], [3.0, 4.0], [5.0, 4.5], [2.0, 5.0]])
    n = len(nodes)
    neighbors = np.array([[1, n], [2, 0], [n, n], [0, 2]])
    edge_mask = np.array(
        [[True, True], [True, False], [False, True]] + [[1, 1]]
    )
    node_mask = np.array([True, True, True, False])
    fig = Figure()
    ax = fig.add_subplot()
    image = plot_map(ax, m, show_sdf=True)
    assert image.get_extent() == [1.0, 8.0, 2.0, 6.5]
    lines = plot_roadmap(
        ax, nodes, neighbors, edge_mask.astype(bool), node_mask
    )
    # Valid: 0->1 and 1->2; the sentinel, masked edges and node 3 are not.
    segs = sorted(tuple(map(tuple, s)) for s in lines.get_segments())
    assert segs == [
        ((1.5, 2.5), (3.0, 4.0)),
        ((3.0, 4.0), (5.0, 4.5)),
    ]
    (path,) = plot_path(ax, nodes[:3], color="b")
    assert path.get_xydata().shape == (3, 2)
    s, g = plot_start_goal(ax, nodes[0], nodes[2])
    assert s.get_label() == "start" and g.get_label() == "goal"
    empty = plot_roadmap(
        ax, nodes, np.full((n, 2), n), np.zeros((n, 2), bool), node_mask
    )
    assert len(empty.get_segments()) == 0


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda ax, m: plot.plot_map(ax, np.zeros((5, 5))), "needs a GridMap"),
        (
            lambda ax, m: plot.map_extent(stack_maps([m, m])),
            r"single \(unbatched\) GridMap.*index the batch first",
        ),
        (
            lambda ax, m: plot.plot_roadmap(
                ax, 3.0, np.zeros((1, 1), int), np.ones((1, 1), bool), [1]
            ),
            r"nodes must be \[N, 2\], got shape \(\)",
        ),
        (
            lambda ax, m: plot.plot_roadmap(
                ax, np.zeros((2, 2)), [[1.5], [0.2]], [[1], [1]], [1, 1]
            ),
            "neighbors must be integer node indices",
        ),
        (lambda ax, m: plot.plot_path(ax, [1.0, 2.0]), r"waypoints must"),
        (
            lambda ax, m: plot.plot_start_goal(ax, [1, 2], [1, 2, 3]),
            r"goal must be \(x, y\), got shape \(3,\)",
        ),
    ],
)
def test_plot_inputs_of_the_wrong_kind_raise(call, message):
    from matplotlib.figure import Figure

    grid = GridMap.from_occupancy(_occ())
    with pytest.raises(ValueError, match=message):
        call(Figure().add_subplot(), grid)
