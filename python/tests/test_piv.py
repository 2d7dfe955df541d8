"""chutelab.piv and piv_sequence against the command on data_samples/piv, bit for bit."""
import h5py
import numpy as np
import pytest

import chutelab
from conftest import run_command


@pytest.fixture(scope="module")
def frames(samples):
    return sorted((samples / "piv").glob("frame_*.png"))


def read_product(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in ("u", "v", "flag", "peak_ratio", "x", "y")} | {
            "mean_u": f["mean/u"][()], "count": f["count"][()]}


def test_pair_is_the_command_bit_for_bit(exe, frames, tmp_path):
    out = tmp_path / "pair.h5"
    assert run_command(exe, "piv", frames[0], frames[1], "--out", out)[0] == 0
    want = read_product(out)
    a, b = chutelab.read_image(str(frames[0])), chutelab.read_image(str(frames[1]))
    field = chutelab.piv(a, b)
    assert field.u.shape == (field.ny, field.nx) == want["u"].shape[1:]
    np.testing.assert_array_equal(field.x, want["x"])
    np.testing.assert_array_equal(field.y, want["y"])
    for name in ("u", "v", "flag", "peak_ratio"):
        np.testing.assert_array_equal(getattr(field, name), want[name][0], err_msg=name)
    assert field.summary["passes"][-1]["window"] == 16
    # float32 images give the same field (the engine correlates in float).
    same = chutelab.piv(a.astype(np.float32), b.astype(np.float32))
    np.testing.assert_array_equal(same.u, field.u)


def test_options_are_the_config_keys(exe, frames, tmp_path):
    out = tmp_path / "one_pass.h5"
    code, _ = run_command(exe, "piv", frames[0], frames[1], "--out", out,
                          "--set", "piv.passes=[{window: 24, overlap: 0.5}]",
                          "--set", "piv.subpixel=parabolic")
    assert code == 0
    a, b = chutelab.read_image(str(frames[0])), chutelab.read_image(str(frames[1]))
    field = chutelab.piv(a, b, passes=[{"window": 24, "overlap": 0.5}], subpixel="parabolic")
    assert field.window == 24
    np.testing.assert_array_equal(field.u, read_product(out)["u"][0])


def test_sequence_is_the_command_bit_for_bit(exe, samples, frames, tmp_path):
    out = tmp_path / "seq.h5"
    pattern = str(samples / "piv" / "frame_%05d.png")
    code, _ = run_command(exe, "piv", "--sequence", pattern, "--pairing", "sliding",
                          "--last", 5, "--out", out, "--threads", 2)
    assert code == 0
    want = read_product(out)
    from_files = chutelab.piv_sequence(pattern, pairing="sliding", last=5)
    images = [chutelab.read_image(str(p)) for p in frames[:6]]
    from_arrays = chutelab.piv_sequence(np.stack(images), pairing="sliding")
    for seq in (from_files, from_arrays):
        assert len(seq.fields) == 5
        np.testing.assert_array_equal(seq.x, want["x"])  # views that keep the result alive
        np.testing.assert_array_equal(seq.y, want["y"])
        np.testing.assert_array_equal(np.stack([f.u for f in seq.fields]), want["u"])
        np.testing.assert_array_equal(seq.mean_u, want["mean_u"])
        np.testing.assert_array_equal(seq.count, want["count"])


def test_images_are_not_copied(frames):
    a = chutelab.read_image(str(frames[0]))
    assert chutelab._image_address(a) == a.ctypes.data
    view = a[10:200, 20:300]  # rows with a stride: still no copy
    assert chutelab._image_address(view) == view.ctypes.data
    with pytest.raises(ValueError, match="adjacent"):
        chutelab._image_address(a[:, ::2])


def test_bad_input_gives_the_commands_message(exe, frames, tmp_path):
    a, b = chutelab.read_image(str(frames[0])), chutelab.read_image(str(frames[1]))
    code, stderr = run_command(exe, "piv", frames[0], frames[1], "--out", tmp_path / "x.h5",
                               "--set", "piv.passes[0].window=4")
    assert code == 2
    with pytest.raises(ValueError) as error:
        chutelab.piv(a, b, passes=[{"window": 4}])
    # Same problem text; the source differs ("--set ..." against "keyword arguments").
    problem = str(error.value).split(": ", 1)[1]
    assert problem in stderr, (str(error.value), stderr)
    with pytest.raises(ValueError, match=r"unknown key .piv.subpixl. \(did you mean .piv.subpixel.\?\)"):
        chutelab.piv(a, b, subpixl="gaussian")
    with pytest.raises(ValueError, match="must be finite"):
        chutelab.piv(a.astype(np.float32) * np.float32("nan"), b.astype(np.float32))
    with pytest.raises(ValueError, match="2-D"):
        chutelab.piv(np.zeros((4, 64, 64), np.uint8), b)
    with pytest.raises(ValueError, match="dtype"):
        chutelab.piv(a.astype(np.int32), b)
    with pytest.raises(ValueError, match="pairing"):
        chutelab.piv_sequence([a, b], pairing="abc")
    # Values no option can take are ValueErrors naming the key, and the message stays short.
    with pytest.raises(ValueError, match=r"passes.*out of any option's range"):
        chutelab.piv(a, b, passes=[{"window": 2**63}])
    with pytest.raises(ValueError) as error:
        chutelab.piv(a, b, subpixel="x" * 10_000_000)
    assert "subpixel" in str(error.value) and len(str(error.value)) < 3000
    with pytest.raises(ValueError, match=r"empty image \(0 x 64 pixels\)"):
        chutelab.piv(np.zeros((0, 64), np.float64), b)


def test_progress_can_stop_the_work(frames):
    a, b = chutelab.read_image(str(frames[0])), chutelab.read_image(str(frames[1]))
    seen = []
    chutelab.piv(a, b, progress=lambda *event: seen.append(event))
    assert seen and all(len(e) == 4 for e in seen)
    with pytest.raises(chutelab.Cancelled):
        chutelab.piv(a, b, progress=lambda *event: False)
