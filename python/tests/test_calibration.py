"""chutelab.calibrate / calibrate_plates / Camera / triangulate against `chutelab calibrate` and
`chutelab camera` on data_samples/plates: the same camera files, bit for bit."""
import os
import pathlib

import numpy as np
import pytest

import chutelab
from conftest import refused, run

EXE = os.environ["CHUTELAB_EXE"]
SOURCE = pathlib.Path(os.environ["CHUTELAB_SOURCE_DIR"])
PLATES = SOURCE / "data_samples" / "plates"
SEED_CAMERA = SOURCE / "tests" / "fuzz" / "seeds" / "camera" / "pinhole.yaml"


def heights():
    rows = (line.split() for line in (PLATES / "heights.txt").read_text().splitlines())
    return [(float(z), name) for z, name in rows if z]


def without_provenance(path):
    text = pathlib.Path(path).read_text()
    return text[: text.index("provenance:")]


@pytest.fixture(scope="module")
def command_cameras(tmp_path_factory):
    """cam1..3 as scripts/run_chain step 1 makes them."""
    out = tmp_path_factory.mktemp("cal")
    for cam in ("cam1", "cam2", "cam3"):
        images = [f"--image={z}={PLATES / cam / name}" for z, name in heights()]
        run("calibrate", "--plate", PLATES / "plate.yaml", *images, "--out", out / f"{cam}.yaml")
    return out


@pytest.fixture(scope="module")
def python_cameras():
    return {
        cam: chutelab.calibrate_plates(
            str(PLATES / "plate.yaml"),
            {z: str(PLATES / cam / name) for z, name in heights()},
            name=cam,
        )
        for cam in ("cam1", "cam2", "cam3")
    }


def test_plates_give_the_commands_camera_files(command_cameras, python_cameras, tmp_path):
    for cam, camera in python_cameras.items():
        camera.save(str(tmp_path / f"{cam}.yaml"))
        assert (tmp_path / f"{cam}.yaml").read_text() == without_provenance(
            command_cameras / f"{cam}.yaml"
        ), cam
        assert camera.summary["selection_reason"]
        assert camera.rms_px < 0.5
        assert cam in repr(camera) and camera.model in repr(camera)


def test_plate_images_as_arrays_give_the_same_camera(python_cameras):
    images = {z: chutelab.read_image(str(PLATES / "cam2" / name)) for z, name in heights()}
    camera = chutelab.calibrate_plates(str(PLATES / "plate.yaml"), images, name="cam2")
    assert camera.to_yaml() == python_cameras["cam2"].to_yaml()


def test_points_give_the_commands_camera_file(python_cameras, tmp_path):
    points = python_cameras["cam1"].points
    rows = np.hstack([points["uv"], points["xyz"]])
    np.savetxt(tmp_path / "points.txt", rows, fmt="%.17g")
    run("calibrate", "--points", tmp_path / "points.txt", "--model", "pinhole",
        "--image-size", "512", "512", "--out", tmp_path / "cmd.yaml")
    camera = chutelab.calibrate(rows[:, :2], rows[:, 2:], model="pinhole", image_size=(512, 512),
                                name="cmd")
    assert camera.to_yaml() == without_provenance(tmp_path / "cmd.yaml").split("\n", 1)[1]
    assert camera.model.startswith("pinhole")


def test_project_and_triangulate_match_the_command(command_cameras, python_cameras, tmp_path):
    loaded = [chutelab.Camera.load(str(command_cameras / f"{c}.yaml")) for c in python_cameras]
    low = np.max([c.volume[0] for c in loaded], axis=0)  # inside every camera's volume
    high = np.min([c.volume[1] for c in loaded], axis=0)
    world = np.random.default_rng(1).uniform(low, high, size=(20, 3))
    pixels = [camera.project(world) for camera in loaded]
    for mine, theirs in zip(python_cameras.values(), pixels):
        assert np.array_equal(mine.project(world), theirs)  # same coefficients, same bits
    np.savetxt(tmp_path / "world.txt", world, fmt="%.17g")
    run("camera", "project", "--camera", command_cameras / "cam1.yaml", "--points",
        tmp_path / "world.txt", "--out", tmp_path / "uv.txt")
    np.testing.assert_allclose(np.loadtxt(tmp_path / "uv.txt"), pixels[0], rtol=1e-9)

    xyz, residual, converged, inside = chutelab.triangulate(loaded, pixels)
    assert converged.all() and inside.all()
    np.testing.assert_allclose(xyz, world, atol=1e-9)
    np.savetxt(tmp_path / "uv3.txt", np.hstack(pixels), fmt="%.17g")
    run("camera", "triangulate", *[a for c in ("cam1", "cam2", "cam3")
                                   for a in ("--camera", command_cameras / f"{c}.yaml")],
        "--points", tmp_path / "uv3.txt", "--out", tmp_path / "xyz.txt")
    expected = np.loadtxt(tmp_path / "xyz.txt")
    np.testing.assert_allclose(xyz, expected[:, :3], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(residual, expected[:, 3], rtol=1e-6, atol=1e-12)


def test_project_and_line_of_sight_round_trip_on_a_synthetic_camera(tmp_path):
    camera = chutelab.Camera.load(str(SEED_CAMERA))
    assert camera.kind == "pinhole" and camera.image_size == (640, 480)
    low, high = camera.volume
    world = np.random.default_rng(2).uniform(low, high, size=(50, 3))
    uv = camera.project(world)
    assert uv.shape == (50, 2)
    assert np.array_equal(camera.project(world[3]), uv[3:4])  # one point as a 1-D array
    origins, directions, converged = camera.line_of_sight(uv)
    assert converged.all()
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1, atol=1e-12)
    offset = world - origins
    distance = np.linalg.norm(offset - (offset * directions).sum(1)[:, None] * directions, axis=1)
    assert distance.max() < 1e-7  # metres: the world point lies on its line of sight
    camera.save(str(tmp_path / "again.yaml"))
    assert chutelab.Camera.load(str(tmp_path / "again.yaml")).to_yaml() == camera.to_yaml()
    # A file's provenance survives a load and a save.
    made = tmp_path / "made.yaml"
    made.write_text(SEED_CAMERA.read_text() + "provenance:\n  kind: camera_model\n"
                    "  program: chutelab\n  program_version: 0.0.9\n  created: 2026-01-01T00:00:00Z\n"
                    "  inputs:\n    - plates/plate_0.png\n  config: |\n    calibration:\n"
                    "      model: pinhole\n")
    chutelab.Camera.load(str(made)).save(str(tmp_path / "resaved.yaml"))
    resaved = (tmp_path / "resaved.yaml").read_text()
    assert "provenance:" in resaved and "plates/plate_0.png" in resaved
    assert "model: pinhole" in resaved and "kind: camera_model" in resaved


def test_bad_inputs_raise_the_commands_messages(tmp_path):
    text = SEED_CAMERA.read_text()
    bad = tmp_path / "cam_fx.yaml"
    bad.write_text(text.replace("  fx: 1000", "  fx: .nan"))
    (tmp_path / "world.txt").write_text("0 0 0\n")
    message = refused("camera", "project", "--camera", bad, "--points", tmp_path / "world.txt",
                      "--out", tmp_path / "uv.txt")
    assert message.startswith(f"{bad}: pinhole.fx must be a finite number")
    with pytest.raises(ValueError) as error:
        chutelab.Camera.load(str(bad))
    assert str(error.value) == message
    with pytest.raises(ValueError) as error:
        chutelab.triangulate([str(bad), str(SEED_CAMERA)], [np.zeros((1, 2))] * 2)
    assert str(error.value) == message

    # Unknown keys: the same text after the source ("--set '...'" / "keyword arguments").
    uv, xyz = np.zeros((8, 2)), np.zeros((8, 3))
    message = refused("calibrate", "--points", tmp_path / "world.txt", "--out", tmp_path / "x.yaml",
                      "--set", "calibration.robust.outlier_sigmaa=4")
    with pytest.raises(ValueError) as error:
        chutelab.calibrate(uv, xyz, robust={"outlier_sigmaa": 4})
    assert str(error.value).split(": ", 1)[1] == message.split(": ", 1)[1]
    assert "did you mean 'calibration.robust.outlier_sigma'" in str(error.value)
    message = refused("calibrate", "--points", tmp_path / "world.txt", "--out", tmp_path / "x.yaml",
                      "--set", "calibration.noise_factor=-1")
    with pytest.raises(ValueError) as error:
        chutelab.calibrate(uv, xyz, noise_factor=-1)
    assert str(error.value).split(": ", 1)[1] == message.split(": ", 1)[1]
    with pytest.raises(ValueError, match="model"):
        chutelab.calibrate(uv, xyz, model="polynomial")

    # Wrong shapes and values.
    with pytest.raises(ValueError, match=r"points_uv: an \(N, 2\) array is needed"):
        chutelab.calibrate(np.zeros((8, 3)), xyz)
    with pytest.raises(ValueError, match="points_uv has 8 rows but points_xyz has 7"):
        chutelab.calibrate(uv, xyz[:7])
    with pytest.raises(ValueError, match="points_xyz: row 2 is not finite"):
        chutelab.calibrate(uv, np.where(np.arange(24).reshape(8, 3) == 7, np.nan, xyz))
    camera = chutelab.Camera.load(str(SEED_CAMERA))
    with pytest.raises(ValueError, match=r"xyz: an \(N, 3\) array is needed"):
        camera.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="at least two cameras"):
        chutelab.triangulate([camera], [np.zeros((1, 2))])
    with pytest.raises(ValueError, match=r"uv\[1\] has 2 rows but uv\[0\] has 1"):
        chutelab.triangulate([camera, camera], [np.zeros((1, 2)), np.zeros((2, 2))])
    with pytest.raises(ValueError, match="no such file|cannot|missing"):
        chutelab.Camera.load(str(tmp_path / "missing.yaml"))
