"""chutelab.open_frames: recordings as lazy arrays, checked against files another writer made
(tifffile: BigTIFF, ImageJ stacks with every directory or the first only) and against the real
camera files in ../shared/camera_files."""
import os
import pathlib

import numpy as np
import pytest
import tifffile

import chutelab


def require(path):
    """Reference data outside the repository: missing, a failure under CI, else a skip."""
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"CI: {path} missing")
        pytest.skip(f"{path} missing")
    return path


@pytest.fixture(scope="module")
def camera_files():
    root = pathlib.Path(os.environ["CHUTELAB_SOURCE_DIR"]).parent / "shared" / "camera_files"
    return require(root)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_bigtiff_stack_reads_bit_for_bit_and_lazily(tmp_path, dtype):
    frames = np.random.default_rng(3).integers(0, np.iinfo(dtype).max, (6, 17, 23), dtype=dtype)
    path = tmp_path / "big.tif"
    tifffile.imwrite(path, frames, bigtiff=True, photometric="minisblack")
    f = chutelab.open_frames(str(path))
    assert len(f) == 6 and f.shape == (6, 17, 23) and f.source == "multi-page TIFF"
    assert f.frame_rate_hz is None and f.time(0) is None
    for k in (5, 0, 3, -1):
        assert f[k].dtype == dtype and np.array_equal(f[k], frames[k])
    assert np.array_equal(f[1:5:2], frames[1:5:2])
    assert f.path(2) == f"{path}[frame 2]"
    with pytest.raises(IndexError):
        f[6]


@pytest.mark.parametrize("truncate", [False, True])
def test_imagej_stack_gives_its_frames_and_rate(tmp_path, truncate):
    # truncate: the first directory only, as ImageJ writes a stack past 4 GB.
    frames = np.random.default_rng(4).integers(0, 4096, (9, 12, 8), dtype=np.uint16)
    path = tmp_path / "ij.tif"
    tifffile.imwrite(path, frames, imagej=True, truncate=truncate,
                     metadata={"axes": "TYX", "finterval": 5e-4})
    assert len(tifffile.TiffFile(path).pages) == (1 if truncate else 9)
    f = chutelab.open_frames(str(path))
    assert len(f) == 9
    assert f.source == ("ImageJ TIFF stack (one directory)" if truncate else "multi-page TIFF")
    assert f.frame_rate_hz == pytest.approx(2000)
    assert f.time(4) == pytest.approx(4 * 5e-4)
    assert np.array_equal(f[0:9], frames)


def test_imagej_hyperstack_pages_have_no_frame_rate(tmp_path):
    frames = np.zeros((3, 2, 5, 4), dtype=np.uint16)  # 3 times x 2 slices
    tifffile.imwrite(tmp_path / "hyper.tif", frames, imagej=True,
                     metadata={"axes": "TZYX", "finterval": 1e-3})
    f = chutelab.open_frames(str(tmp_path / "hyper.tif"))
    assert len(f) == 6 and f.frame_rate_hz is None


def test_image_files_by_pattern_and_by_list(samples):
    pattern = str(samples / "piv" / "frame_%05d.png")
    f = chutelab.open_frames(pattern)
    assert len(f) == len(list((samples / "piv").glob("frame_*.png"))) and f.source == "image files"
    assert np.array_equal(f[3], chutelab.read_image(str(samples / "piv" / "frame_00003.png")))
    files = [str(samples / "piv" / f"frame_{k:05d}.png") for k in (4, 2)]
    listed = chutelab.open_frames(files)
    assert np.array_equal(listed[0], f[4]) and listed.path(1) == files[1]
    colour = chutelab.open_frames(str(samples / "beads" / "cam1" / "%05d.png"), colour=True)
    assert colour.shape[1:] == (512, 512, 3)


def test_missing_or_damaged_sources_are_value_errors(tmp_path):
    with pytest.raises(ValueError, match="nope_%05d.png"):
        chutelab.open_frames(str(tmp_path / "nope_%05d.png"))
    frames = np.zeros((4, 6, 6), dtype=np.uint16)
    path = tmp_path / "cut.tif"
    tifffile.imwrite(path, frames, imagej=True, truncate=True, metadata={"axes": "TYX"})
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ValueError, match="cut.tif"):
        chutelab.open_frames(str(path))


def test_real_camera_files(camera_files):
    beam = chutelab.open_frames(str(camera_files / "beam.mraw"))
    assert beam.shape == (4, 80, 1024) and beam.source == "Photron mraw"
    assert beam.frame_rate_hz == pytest.approx(50000)
    assert beam[0].dtype == np.uint16 and beam[0].max() < 4096  # 12 bits in 16-bit storage
    ball = chutelab.open_frames(str(camera_files / "ball_12bit.mraw"))
    assert ball.shape == (15, 384, 384)
    chart = chutelab.open_frames(str(camera_files / "chart1.cine"))
    assert chart.shape == (1, 1080, 2048) and chart.source == "Phantom cine"
    assert "25 fps" in chart.describe()


def test_jpeg_is_read_with_its_warning(tmp_path, exe):
    """JPEG (Pillow's encoder): grey and colour, within the compression's few counts of the
    original, and the command warns once what its compression costs."""
    from PIL import Image

    from conftest import run

    rng = np.random.default_rng(5)
    smooth = np.kron(rng.integers(40, 200, (8, 8)), np.ones((8, 8))).astype(np.uint8)
    Image.fromarray(smooth).save(tmp_path / "grey.jpg", quality=95)
    grey = chutelab.read_image(str(tmp_path / "grey.jpg"))
    assert grey.dtype == np.uint8 and grey.shape == (64, 64)
    assert np.abs(grey.astype(int) - smooth).mean() < 2
    # Pillow's own decoding of the same file: the same libjpeg, within a count.
    assert np.abs(grey.astype(int) - np.asarray(Image.open(tmp_path / "grey.jpg"))).max() <= 1
    rgb = np.stack([smooth, 255 - smooth, smooth // 2], axis=-1)
    Image.fromarray(rgb).save(tmp_path / "colour.jpg", quality=95)
    colour = chutelab.open_frames(str(tmp_path / "colour.jpg"), colour=True)[0]
    assert colour.shape == (64, 64, 3)
    decoded = np.asarray(Image.open(tmp_path / "colour.jpg").convert("RGB")).astype(int)
    assert np.abs(colour.astype(int) - decoded).max() <= 1
    with pytest.raises(ValueError, match="colour"):  # a colour JPEG is not a grey image
        chutelab.read_image(str(tmp_path / "colour.jpg"))
    cut = tmp_path / "cut.jpg"
    cut.write_bytes((tmp_path / "grey.jpg").read_bytes()[:40])
    with pytest.raises(ValueError, match="cut.jpg: cannot decode image \\(JPEG"):
        chutelab.read_image(str(cut))
    stderr = run("piv", tmp_path / "grey.jpg", tmp_path / "grey.jpg", "--out", tmp_path / "j.h5")
    assert stderr.count("JPEG is lossy") == 1, stderr


def test_double_frame_stack_pairs_its_halves_and_keeps_dt_apart(tmp_path, samples):
    """piv --frame-split on a stack of double frames (A above B) gives each frame's pair, the
    same field as the two halves given apart; the stack's frame rate is the pairs', so dt is
    not taken from it."""
    import h5py

    from conftest import run

    a = chutelab.read_image(str(samples / "piv" / "frame_00000.png"))
    b = chutelab.read_image(str(samples / "piv" / "frame_00001.png"))
    tifffile.imwrite(tmp_path / "a.tif", a)
    tifffile.imwrite(tmp_path / "b.tif", b)
    tifffile.imwrite(tmp_path / "double.tif", np.stack([np.vstack([a, b])] * 2), imagej=True,
                     metadata={"axes": "TYX", "finterval": 0.1})
    run("piv", tmp_path / "a.tif", tmp_path / "b.tif", "--out", tmp_path / "apart.h5")
    stderr = run("piv", "--sequence", tmp_path / "double.tif", "--frame-split", "vertical",
                 "--set", "piv.dt_s=1e-4", "--out", tmp_path / "split.h5")
    with h5py.File(tmp_path / "apart.h5") as apart, h5py.File(tmp_path / "split.h5") as split:
        assert split["u"].shape[0] == 2  # two pairs
        assert np.array_equal(split["u"][0], apart["u"][0])
        assert np.array_equal(split["v"][1], apart["v"][0])
        assert split.attrs["dt_source"] == "piv.dt_s"
    assert "frame rate" not in stderr


def test_piv_sequence_splits_double_frames_in_python(tmp_path, samples):
    a = chutelab.read_image(str(samples / "piv" / "frame_00000.png"))
    b = chutelab.read_image(str(samples / "piv" / "frame_00001.png"))
    tifffile.imwrite(tmp_path / "d0.tif", np.hstack([a, b]))
    split = chutelab.piv_sequence([str(tmp_path / "d0.tif")], frame_split="horizontal")
    apart = chutelab.piv(a, b)
    assert np.array_equal(split.fields[0].u, apart.u)
    with pytest.raises(ValueError, match="frame_split"):
        chutelab.piv_sequence(np.stack([a, b]), frame_split="vertical")
