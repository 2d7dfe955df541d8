"""chutelab.detect / ptv / bed_height against `chutelab ptv` and `chutelab bedheight` on
data_samples/ptv (scripts/run_chain steps 2 and 3, on the first 30 frames): the same products,
bit for bit."""
import os
import pathlib

import h5py
import numpy as np
import pytest
import yaml

import chutelab
from conftest import refused, run

EXE = os.environ["CHUTELAB_EXE"]
SOURCE = pathlib.Path(os.environ["CHUTELAB_SOURCE_DIR"])
SAMPLES = SOURCE / "data_samples"
CAMS = ("cam1", "cam2", "cam3")
# The first 30 frames of each camera, the same glob on both sides.
GLOBS = [str(SAMPLES / "ptv" / cam / "000[0-2]?.png") for cam in CAMS]
TRACK_COLUMNS = {"id": "id", "frame": "frame", "X": "x", "Y": "y", "Z": "z", "U": "u", "V": "v",
                 "W": "w", "AX": "ax", "AY": "ay", "AZ": "az", "residual_px": "residual_px"}
PARTICLE_COLUMNS = {"frame": "frame", "X": "x", "Y": "y", "Z": "z", "residual_px": "residual_px",
                    "cameras": "cameras"}


def frames_of(glob):
    return sorted(pathlib.Path(glob).parent.glob(pathlib.Path(glob).name))


@pytest.fixture(scope="module")
def products(tmp_path_factory):
    """Cameras, tracks and bed height made by the commands (run_chain steps 1-3)."""
    out = tmp_path_factory.mktemp("ptv")
    heights = [line.split() for line in (SAMPLES / "plates/heights.txt").read_text().splitlines()]
    for cam in CAMS:
        images = [f"--image={z}={SAMPLES / 'plates' / cam / name}" for z, name in heights]
        run("calibrate", "--plate", SAMPLES / "plates/plate.yaml", *images, "--out",
            out / f"{cam}.yaml")
    cameras = [a for cam in CAMS for a in ("--camera", out / f"{cam}.yaml")]
    frames = [a for glob in GLOBS for a in ("--frames", glob)]
    run("ptv", *cameras, *frames, "--out", out / "tracks.h5")
    run("bedheight", "--config", SAMPLES / "configs/bedheight.yaml", "--tracks",
        out / "tracks.h5", "--out", out / "bed.h5")
    return out


@pytest.fixture(scope="module")
def result(products):
    return chutelab.ptv([str(products / f"{cam}.yaml") for cam in CAMS], GLOBS)


def test_ptv_gives_the_commands_tracks_and_particles(products, result):
    tracks = result.tracks
    with h5py.File(products / "tracks.h5") as h5:
        for name, column in TRACK_COLUMNS.items():
            assert np.array_equal(h5["tracks"][name][()], getattr(tracks, column)), name
            assert h5["tracks"][name].dtype == getattr(tracks, column).dtype, name
        for name, column in PARTICLE_COLUMNS.items():
            assert np.array_equal(h5["particles"][name][()], result.particles[column]), name
        assert tracks.dt_s == h5["tracks"].attrs["dt_s"]
        assert tracks.track_count == h5["tracks"].attrs["track_count"]
    assert tracks.track_count > 10 and len(tracks) == len(tracks.id)
    assert np.array_equal(tracks.t, tracks.frame * tracks.dt_s)
    summary = result.summary
    assert summary["frames"] == 30 and summary["chosen"] and summary["measured"]
    assert f"{tracks.track_count} tracks" in repr(tracks)


def test_ptv_on_arrays_and_camera_objects_gives_the_same_tracks(products, result):
    cameras = [chutelab.Camera.load(str(products / f"{cam}.yaml")) for cam in CAMS]
    stacks = [np.stack([chutelab.read_image(str(f)) for f in frames_of(glob)]) for glob in GLOBS]
    seen = []
    paths = [str(f) for f in frames_of(GLOBS[2])]
    again = chutelab.ptv(cameras, [stacks[0], list(stacks[1]), paths],
                         progress=lambda stage, done, total, detail: seen.append(done))
    for column in TRACK_COLUMNS.values():
        assert np.array_equal(getattr(again.tracks, column), getattr(result.tracks, column)), column
    assert seen and seen[-1] == 30
    with pytest.raises(chutelab.Cancelled):  # progress returning False stops the run
        chutelab.ptv(cameras, GLOBS, progress=lambda *event: False)


def test_bed_height_gives_the_commands_product(products, result):
    options = yaml.safe_load((SAMPLES / "configs/bedheight.yaml").read_text())["bedheight"]
    from_memory = chutelab.bed_height(result.tracks, **options)
    from_file = chutelab.bed_height(str(products / "tracks.h5"), **options)
    loaded = chutelab.bed_height(chutelab.Tracks.load(str(products / "tracks.h5")), **options)
    with h5py.File(products / "bed.h5") as h5:
        for bed in (from_memory, from_file, loaded):
            for name in ("z", "x", "y", "height", "raw_height", "valid", "density", "profile",
                         "profile_valid"):
                assert np.array_equal(h5[name][()], getattr(bed, name), equal_nan=True), name
            assert bed.track_count == h5.attrs["track_count"]
    assert from_memory.profile_valid.any()


def test_detect_reads_views_without_copying():
    image = chutelab.read_image(str(SAMPLES / "ptv/cam1/00000.png"))
    found = chutelab.detect(image, threshold=20)
    assert len(found["x"]) > 20
    assert ((found["x"] >= 0) & (found["x"] <= 511) & (found["y"] >= 0) & (found["y"] <= 511)).all()
    assert set(found) == {"x", "y", "peak", "intensity", "area_px", "clipped", "split"}
    # A window of a larger array: rows keep their stride (a view, not a copy), same particles.
    big = np.zeros((600, 700), np.uint8)
    big[40:552, 60:572] = image
    window = big[40:552, 60:572]
    assert not window.flags["C_CONTIGUOUS"]
    inside = chutelab.detect(window, threshold=20)
    for key in found:
        assert np.array_equal(inside[key], found[key]), key
    if hasattr(chutelab, "_image_address"):  # the lead's test hook: the pixels the engine sees
        assert chutelab._image_address(window) == window.ctypes.data
    with pytest.raises(ValueError, match="pixels of a row must be adjacent"):
        chutelab.detect(big[::2, ::2])
    as16 = chutelab.detect(image.astype(np.uint16), threshold=20)
    assert np.array_equal(as16["x"], found["x"])
    # Float images, as `piv` takes them (issue 31, row 16): the same particles. A float image
    # has no full scale: it clips at the saturation level it is given.
    as32 = chutelab.detect(image.astype(np.float32), threshold=20, saturation_level=255)
    for key in found:
        assert np.array_equal(as32[key], found[key]), key
    nan = image.astype(np.float32)
    nan[3, 4] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        chutelab.detect(nan, threshold=20)


def test_bad_inputs_raise_the_commands_messages(products, tmp_path):
    cams = [str(products / f"{cam}.yaml") for cam in CAMS]
    cli_cameras = [a for cam in cams for a in ("--camera", cam)]
    cli_frames = [a for glob in GLOBS for a in ("--frames", glob)]
    message = refused("ptv", *cli_cameras, *cli_frames, "--out", tmp_path / "t.h5",
                      "--set", "ptv.tracking.max_sped_m_s=3")
    with pytest.raises(ValueError) as error:
        chutelab.ptv(cams, GLOBS, tracking={"max_sped_m_s": 3})
    assert str(error.value).split(": ", 1)[1] == message.split(": ", 1)[1]
    assert "did you mean 'ptv.tracking.max_speed_m_s'" in str(error.value)
    message = refused("ptv", *cli_cameras, *cli_frames, "--out", tmp_path / "t.h5",
                      "--set", "ptv.tracking.max_gap_frames=99")
    with pytest.raises(ValueError) as error:
        chutelab.ptv(cams, GLOBS, tracking={"max_gap_frames": 99})
    assert str(error.value).split(": ", 1)[1] == message.split(": ", 1)[1]
    # One frame fewer in camera 2: the library's message, naming the frame.
    short = [GLOBS[0], str(SAMPLES / "ptv/cam2/000[0-2][0-8].png"), GLOBS[2]]
    message = refused("ptv", *cli_cameras, *[a for g in short for a in ("--frames", g)],
                      "--out", tmp_path / "t.h5")
    with pytest.raises(ValueError) as error:
        chutelab.ptv(cams, short)
    assert str(error.value) == message
    # A camera file with a NaN focal length.
    bad = tmp_path / "cam_fx.yaml"
    seed = SOURCE / "tests/fuzz/seeds/camera/pinhole.yaml"
    bad.write_text(seed.read_text().replace("  fx: 1000", "  fx: .nan"))
    message = refused("ptv", "--camera", bad, *cli_cameras[2:], *cli_frames, "--out",
                      tmp_path / "t.h5")
    with pytest.raises(ValueError) as error:
        chutelab.ptv([str(bad), *cams[1:]], GLOBS)
    assert str(error.value) == message
    assert message.startswith(f"{bad}: pinhole.fx must be a finite number")
    # Shapes and counts.
    with pytest.raises(ValueError, match="three cameras"):
        chutelab.ptv(cams[:2], GLOBS[:2])
    with pytest.raises(ValueError, match=r"frames\[0\]: a 3-D array"):
        chutelab.ptv(cams, [np.zeros((4, 4), np.uint8), GLOBS[1], GLOBS[2]])
    with pytest.raises(ValueError, match=r"frames\[0\]\[1\]: 8x8 differs from frames\[0\]\[0\]"):
        chutelab.ptv(cams, [[np.zeros((4, 4), np.uint8), np.zeros((8, 8), np.uint8)],
                            GLOBS[1], GLOBS[2]])
    with pytest.raises(ValueError, match="image: a 2-D array is needed"):
        chutelab.detect(np.zeros((2, 3, 4), np.uint8))
    with pytest.raises(ValueError, match="unknown key 'ptv.detection.treshold'"):
        chutelab.detect(np.zeros((8, 8), np.uint8), treshold=3)
    with pytest.raises(ValueError, match="unknown key 'bedheight.z_cell'"):
        chutelab.bed_height(chutelab.Tracks([0], [0], [0.0], [0.0], [0.0]), z_cell=3)
    with pytest.raises(ValueError, match="not sorted by frame"):
        chutelab.Tracks([0, 0], [1, 0], [0.0] * 2, [0.0] * 2, [0.0] * 2)
    with pytest.raises(ValueError, match=r"dt_s = nan: must be >= 0"):
        chutelab.Tracks([0], [0], [0.0], [0.0], [0.0], float("nan"))
    with pytest.raises(ValueError, match="no such file"):
        chutelab.bed_height(str(tmp_path / "missing.h5"))
