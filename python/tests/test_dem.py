"""chutelab.Scene and chutelab.run against `chutelab dem` on data_samples/scenes/small.yaml."""
import _thread
import threading
import time

import h5py
import numpy as np
import pytest

import chutelab
from conftest import run_command

# Short, as tests/e2e runs it: two snapshots and fields averaged over the last 0.01 s.
SHORT = ["dem.run.end_time=0.03", "dem.run.average_time=0.01", "dem.run.snapshot_interval=0.02"]


@pytest.fixture(scope="module")
def small(samples):
    return str(samples / "scenes" / "small.yaml")


def command(exe, small, out, overrides):
    """`chutelab dem` on small.yaml; returns (exit code, stderr)."""
    sets = [arg for o in overrides for arg in ("--set", o)]
    return run_command(exe, "dem", "--config", small, "--out", out, "--threads", 1, *sets)


def datasets(path):
    found = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, d: found.update({name: d[()]})
                     if isinstance(d, h5py.Dataset) else None)
    return found


@pytest.fixture(scope="module")
def cli_run(exe, small, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run.h5"
    code, log = command(exe, small, out, SHORT)
    assert code == 0, log
    return out


def test_run_is_bit_identical_to_the_command(cli_run, small, tmp_path):
    out = tmp_path / "py.h5"
    run = chutelab.run(chutelab.Scene.from_yaml(small, SHORT), out=str(out))
    cli = datasets(cli_run)
    # The returned arrays are the command's, bit for bit.
    names = sorted(n for n in cli if n.startswith("snapshots/") and n.endswith("/position"))
    assert len(run.snapshots) == len(names) == 3  # t = 0, 0.02 and the end
    for snap, name in zip(run.snapshots, names):
        group = name.rsplit("/", 1)[0]
        for key in ("position", "velocity", "omega", "radius", "id"):
            assert np.array_equal(getattr(snap, key), cli[f"{group}/{key}"]), (group, key)
    assert run.last.position.shape == (len(run.last), 3)
    for key, value in run.fields.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, cli[f"fields/{key}"]), key
    for key, value in run.outflow.items():
        assert np.array_equal(value, cli[f"outflow/{key}"]), key
    assert np.array_equal(run.tracers["id"], cli["tracers/id"])
    assert np.array_equal(run.tracers["position"][:, 2], cli["tracers/Z"])
    assert run.fields["samples"] > 0 and run.summary["stop_reason"] == "end time"
    # out= holds the command's product: every dataset and the configuration.
    mine = datasets(out)
    assert mine.keys() == cli.keys()
    for name, value in cli.items():
        assert np.array_equal(mine[name], value), name
    with h5py.File(out, "r") as a, h5py.File(cli_run, "r") as b:
        assert a.attrs["config"] == b.attrs["config"] == run.effective_yaml
        assert a.attrs["dt"] == b.attrs["dt"] == chutelab.Scene.from_yaml(small).dt
    assert (tmp_path / "py.h5.config.yaml").read_text() == open(f"{cli_run}.config.yaml").read()
    assert (tmp_path / "py.h5.xdmf").exists()


def test_tracer_flags_are_the_tracers_of_the_run(small):
    run = chutelab.run(chutelab.Scene.from_yaml(small, SHORT))
    last = run.last
    assert last.tracer.dtype == np.bool_ and 0 < last.tracer.sum() < len(last)
    at_end = run.tracers["time"] == run.tracers["time"].max()
    assert set(run.tracers["id"][at_end]) == set(last.id[last.tracer])


def test_scene_from_keywords_reads_like_the_file(small):
    from_file = chutelab.Scene.from_yaml(small, {"dem.rpm": 8})
    assert from_file.rpm == 8 and from_file.overrides == ["dem.rpm=8"]
    keys = {
        "rpm": 8,
        "chute": {"z_start": -0.05, "z_outlet": 0.2},
        "particles": {"diameter": 3e-3, "density": 2550},
        "contact": {"particle_particle": {"e_n": 0.97, "e_t": 0.33, "mu": 0.12},
                    "particle_wall": {"e_n": 0.97, "e_t": 0.33, "mu": 0.22}},
        "stiffness": {"max_overlap": 0.02, "impact_speed": 2.0, "steps_per_contact": 20},
    }
    scene = chutelab.Scene(**keys)
    assert scene.source == "keyword arguments"
    assert scene.dt == from_file.dt and scene.k_n_wall == from_file.k_n_wall
    assert chutelab.Scene.from_dict(keys).effective_yaml == scene.effective_yaml
    assert "rpm: 8" in scene.effective_yaml
    assert scene.with_overrides(["dem.run.end_time=0.5"]).end_time == 0.5


def test_progress_is_called_with_increasing_steps_and_can_stop_the_run(small, tmp_path):
    scene = chutelab.Scene.from_yaml(small, SHORT + ["dem.run.progress_interval=0.001"])
    calls = []
    chutelab.run(scene, end_time=0.01, progress=lambda *event: calls.append(event))
    assert len(calls) >= 5
    steps = [done for _, done, _, _ in calls]
    assert steps == sorted(set(steps)) and calls[0][0] == "dem"
    assert all(total == calls[-1][2] for _, _, total, _ in calls)
    assert "particles" in calls[-1][3]

    seen = []
    out = tmp_path / "stopped.h5"
    with pytest.raises(chutelab.Cancelled):
        chutelab.run(scene, out=str(out),
                     progress=lambda *event: seen.append(event) or len(seen) < 3)
    assert len(seen) == 3 and not out.exists()


def test_the_run_releases_the_gil(small):
    # Another thread keeps running in the middle of the run (not only around it).
    stamps, running = [], [True]

    def tick():
        while running[0]:
            stamps.append(time.monotonic())
            time.sleep(0.001)

    thread = threading.Thread(target=tick)
    thread.start()
    try:
        start = time.monotonic()
        chutelab.run(chutelab.Scene.from_yaml(small, SHORT))
        end = time.monotonic()
    finally:
        running[0] = False
        thread.join()
    middle = [t for t in stamps if start + 0.25 * (end - start) < t < end - 0.25 * (end - start)]
    assert len(middle) >= 5, (end - start, len(stamps))


def test_restart_continues_a_checkpoint_as_one_run(small, tmp_path):
    scene = chutelab.Scene.from_yaml(small, SHORT + ["dem.run.checkpoint_interval=0.02"])
    whole = chutelab.run(scene)
    first = tmp_path / "first.h5"
    chutelab.run(scene, end_time=0.02, out=str(first))
    rest = chutelab.run(scene, restart=f"{first}.checkpoint.h5")
    assert np.array_equal(rest.last.position, whole.last.position)
    assert np.array_equal(rest.last.id, whole.last.id)


def test_ctrl_c_stops_the_run(small):
    def interrupt(*event):
        _thread.interrupt_main()  # as Ctrl-C: the signal arrives while the run goes on

    with pytest.raises(KeyboardInterrupt):
        chutelab.run(chutelab.Scene.from_yaml(small, SHORT), progress=interrupt)


@pytest.mark.parametrize("overrides", [
    ["dem.dt=.nan"],
    ["dem.stiffness.steps_per_contact=0", "dem.dt=1e-3"],
    ["dem.rmp=16"],
    ["dem.run.end_time=-1"],
])
def test_bad_settings_give_the_command_s_message(exe, small, overrides, tmp_path):
    code, log = command(exe, small, tmp_path / "bad.h5", overrides)
    assert code == 2
    message = log.strip().splitlines()[-1].removeprefix("chutelab: error: ")
    with pytest.raises(ValueError) as error:  # from the scene, or the run (the dt check)
        chutelab.run(chutelab.Scene.from_yaml(small, overrides))
    assert str(error.value) == message


def test_bad_keywords_name_the_key():
    unknown = r"^keyword arguments: unknown key 'dem\.rmp' \(did you mean 'dem\.rpm'\?\)$"
    with pytest.raises(ValueError, match=unknown):
        chutelab.Scene(rmp=16)
    with pytest.raises(ValueError, match=r"^keyword arguments: dem\.dt .*finite"):
        chutelab.Scene(dt=float("nan"))
    with pytest.raises(ValueError, match=r"dem\.run\.end_time = -1: must be positive"):
        chutelab.run(chutelab.Scene(), end_time=-1.0)
    with pytest.raises(ValueError, match="config file not found"):
        chutelab.Scene.from_yaml("no/such/scene.yaml")
