"""nav2 map_server files (whisker_slam.map_files): PGM layout, nav2's pixel and loading rules,
round trips and the errors of broken files."""

import numpy as np
import pytest
import yaml

from whisker_slam.map_files import (
    MapFileError,
    load_map,
    read_pgm,
    save_map,
    save_occupancy_grid,
)

# Rows are grid rows from the origin up (OccupancyGrid order): row 0 is the lowest y.
ASYMMETRIC = np.array([
    [100, 0, 0, 0],
    [0, 0, 0, -1],
    [0, 0, 0, 0],
], dtype=np.int8)


def test_pgm_header_and_orientation_put_max_y_on_top(tmp_path):
    yaml_path, image_path = save_map(tmp_path / 'm', ASYMMETRIC, 0.05, (-1.0, -2.0))
    blob = image_path.read_bytes()
    assert blob.startswith(b'P5\n')
    lines = [line for line in blob.split(b'\n') if not line.startswith(b'#')]
    assert lines[1] == b'4 3' and lines[2] == b'255'      # width height, maxval
    pixels, maxval = read_pgm(image_path)
    assert maxval == 255 and pixels.shape == (3, 4)
    # The occupied cell (ix 0, iy 0: lowest y, lowest x) is the image's bottom-left pixel.
    assert pixels[2, 0] == 0 and pixels[0, 0] == 254
    assert pixels[1, 3] == 205                             # the unknown cell at iy 1, ix 3
    document = yaml.safe_load(yaml_path.read_text())
    assert document == {'image': 'm.pgm', 'mode': 'trinary', 'resolution': 0.05,
                        'origin': [-1.0, -2.0, 0.0], 'negate': 0, 'occupied_thresh': 0.65,
                        'free_thresh': 0.25}


def test_trinary_round_trip_follows_the_thresholds(tmp_path):
    cells = np.array([[-1, 0, 19, 20, 21, 50], [64, 65, 66, 90, 100, -1]], dtype=np.int8)
    loaded = load_map(save_map(tmp_path / 'a', cells, 0.1, (0, 0), free_thresh=0.196)[0])
    # <= rint(19.6) = 20 free, >= 65 occupied, between them and -1 unknown.
    np.testing.assert_array_equal(loaded.cells, [[-1, 0, 0, 0, -1, -1],
                                                 [-1, 100, 100, 100, 100, -1]])
    assert (loaded.width, loaded.height, loaded.resolution) == (6, 2, 0.1)


def test_nav2_default_free_thresh_loads_unknown_as_free_as_nav2_does(tmp_path):
    # Unknown grey 205 has occupancy 1 - 205/255 = 0.196 < 0.25: nav2 serves it as free.
    cells = np.array([[-1, 30, 80]], dtype=np.int8)
    loaded = load_map(save_map(tmp_path / 'b', cells, 0.05, (0, 0))[0])
    np.testing.assert_array_equal(loaded.cells, [[0, 0, 100]])


def test_raw_mode_is_lossless(tmp_path):
    rng = np.random.default_rng(3)
    cells = rng.integers(-1, 101, size=(7, 9)).astype(np.int8)
    loaded = load_map(save_map(tmp_path / 'r', cells, 0.05, (1.0, 2.0, 0.5), mode='raw')[0])
    np.testing.assert_array_equal(loaded.cells, cells)
    assert loaded.origin == (1.0, 2.0, 0.5) and loaded.mode == 'raw'


def test_scale_mode_is_png_with_transparent_unknown(tmp_path):
    cells = np.array([[-1, 0, 50, 100]], dtype=np.int8)
    _, image = save_map(tmp_path / 's', cells, 0.05, (0, 0), mode='scale')
    assert image.suffix == '.png'
    loaded = load_map(tmp_path / 's.yaml')
    # 50 -> grey 128 -> occ 0.498 -> rint((0.498 - 0.25) / 0.4 * 100) = 62 (nav2's rescaling).
    np.testing.assert_array_equal(loaded.cells, [[-1, 0, 62, 100]])
    with pytest.raises(MapFileError, match='transparency'):
        save_map(tmp_path / 's2', cells, 0.05, (0, 0), mode='scale', image_format='pgm')


def test_negate_inverts_the_shades(tmp_path):
    yaml_path, _ = save_map(tmp_path / 'n', np.array([[0, 100]], dtype=np.int8), 0.05, (0, 0))
    document = yaml.safe_load(yaml_path.read_text())
    yaml_path.write_text(yaml.safe_dump(dict(document, negate=1)))
    np.testing.assert_array_equal(load_map(yaml_path).cells, [[100, 0]])


def test_save_occupancy_grid_reads_a_message_like_object(tmp_path):
    class Obj:
        pass

    msg, info = Obj(), Obj()
    info.width, info.height, info.resolution = 4, 3, 0.05
    info.origin = Obj()
    info.origin.position, info.origin.orientation = Obj(), Obj()
    info.origin.position.x, info.origin.position.y = -1.25, -1.25
    info.origin.orientation.x = info.origin.orientation.y = 0.0
    info.origin.orientation.z, info.origin.orientation.w = np.sin(0.25), np.cos(0.25)
    msg.info = info
    msg.data = ASYMMETRIC.reshape(-1)
    yaml_path, _ = save_occupancy_grid(tmp_path / 'g', msg, mode='raw')
    loaded = load_map(yaml_path)
    np.testing.assert_array_equal(loaded.data, ASYMMETRIC.reshape(-1))
    assert loaded.origin[2] == pytest.approx(0.5)


def test_errors_name_the_problem(tmp_path):
    yaml_path, image = save_map(tmp_path / 'e', ASYMMETRIC, 0.05, (0, 0))
    blob = image.read_bytes()
    image.write_bytes(blob[:-3])                                   # pixels cut short
    with pytest.raises(MapFileError, match='wrong size'):
        load_map(yaml_path)
    image.write_bytes(b'P6\n4 3\n255\n' + bytes(36))
    with pytest.raises(MapFileError, match='not a PGM'):
        load_map(yaml_path)
    image.write_bytes(b'P5\n4 x\n255\n' + bytes(12))
    with pytest.raises(MapFileError, match='bad PGM header'):
        load_map(yaml_path)
    image.unlink()
    with pytest.raises(MapFileError, match='missing'):
        load_map(yaml_path)
    document = yaml.safe_load(yaml_path.read_text())
    yaml_path.write_text(yaml.safe_dump({k: v for k, v in document.items() if k != 'origin'}))
    with pytest.raises(MapFileError, match="missing key 'origin'"):
        load_map(yaml_path)
    yaml_path.write_text(yaml.safe_dump(dict(document, origin=[0.0, 0.0])))
    with pytest.raises(MapFileError, match='3 elements'):
        load_map(yaml_path)
    with pytest.raises(MapFileError, match='cannot read'):
        load_map(tmp_path / 'nothing.yaml')
    with pytest.raises(MapFileError, match='do not make'):
        save_map(tmp_path / 'f', np.zeros(5, np.int8), 0.05, (0, 0), width=2, height=2)
    with pytest.raises(MapFileError, match='below occupied_thresh'):
        save_map(tmp_path / 'f', ASYMMETRIC, 0.05, (0, 0), free_thresh=0.7)
    with pytest.raises(MapFileError, match='resolution'):
        save_map(tmp_path / 'f', ASYMMETRIC, float('nan'), (0, 0))
