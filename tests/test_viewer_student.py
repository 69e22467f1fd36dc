"""dexplore-view of a dexplore-distill student on CPU: a one-iteration student of the tiny teacher
of test_distill.py plays a few frames; each frame's recorded point cloud, labels and camera pose
are the student camera's own arrays; the rollout file keeps them (and files without them still
load); the scene draws the frustum where the camera looks and the cloud coloured by label; a
student of another hand or of an older observation version is refused by name."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_distill import DISTILL, teacher  # noqa: F401  (the module-scoped tiny teacher fixture)
from test_viewer import free_port

from dexplore.cli import distill as distill_cli

FRAMES = 4


@pytest.fixture(scope="module")
def student(teacher, tmp_path_factory):  # noqa: F811
    run = tmp_path_factory.mktemp("student") / "run"
    assert distill_cli.main(DISTILL + ["--teacher", str(teacher), "--run-dir", str(run), "--iterations", "1",
                                       "--no-evaluate"]) == 0
    return run


@pytest.fixture(scope="module")
def played(student):
    """(rollouts, actor) of the student in 2 CPU worlds, FRAMES control steps."""
    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.learn.student_actor import StudentActor, load_student, resolve_student_run
    from dexplore.viewer.env_recorder import make_eval_env, play_student

    _, ckpt, cfg = resolve_student_run(student)
    model, ck = load_student(ckpt, "cpu")
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    env = make_eval_env(load_hand(cfg.env.hand), corpus.subset("train", 2), cfg.env, cfg.sim, "cpu")
    actor = StudentActor(model, ck, seed=3)
    return play_student(env, actor, FRAMES), actor


def test_student_rollout_holds_the_cameras_arrays(played):
    rollouts, actor = played
    cam = actor.sobs.camera
    assert len(rollouts) == 2
    fx, fy, cx, cy = cam.intrinsics
    for w, r in enumerate(rollouts):
        P = cam.cfg.num_points
        assert r.points.shape == (FRAMES + 1, P, 3) and r.point_label.shape == (FRAMES + 1, P)
        assert r.camera_pose.shape == (FRAMES + 1, 7)
        # the last frame recorded is what the camera holds now (the student acted on it)
        np.testing.assert_array_equal(r.points[-1], cam.points_world.numpy()[w])
        np.testing.assert_array_equal(r.point_label[-1], cam.point_label.numpy()[w])
        np.testing.assert_array_equal(r.camera_pose[-1], cam.cam_pose.numpy()[w])
        assert int((r.point_label[-1] > 0).sum()) == int(cam.valid_count.numpy()[w])
        # the camera is drawn once per episode: fixed over the rollout
        np.testing.assert_array_equal(r.camera_pose, np.repeat(r.camera_pose[:1], FRAMES + 1, 0))
        assert r.camera_fov == pytest.approx((2 * np.arctan(cy / fy), cx / cy))
        # object points lie on the simulated object (world frame): within its mesh radius + noise
        radius = np.linalg.norm(r.geometry.object_mesh[0], axis=1).max()
        obj = r.point_label == 1                                       # (T, P)
        assert obj.any() and (r.point_label == 2).any()               # both are seen
        d = np.linalg.norm(r.points - r.object_pose[:, None, :3], axis=-1)[obj]
        assert d.max() < radius + cam.cfg.point_noise + 1e-3
        assert (r.points[r.point_label == 0] == 0).all()               # empty slots hold 0


def test_rollout_file_keeps_the_cloud_and_old_files_load(played, tmp_path):
    from dexplore.viewer.rollout import RolloutError, load_rollout_npz, save_rollout_npz

    r = played[0][0]
    back = load_rollout_npz(save_rollout_npz(r, tmp_path / "student.npz"))
    for k in ("points", "point_label", "camera_pose"):
        np.testing.assert_array_equal(getattr(back, k), getattr(r, k))
    assert back.camera_fov == pytest.approx(r.camera_fov)
    plain = dataclasses.replace(r, points=None, point_label=None, camera_pose=None, camera_fov=(0.0, 0.0))
    path = save_rollout_npz(plain, tmp_path / "plain.npz")
    assert "points" not in np.load(path).files
    old = load_rollout_npz(path)
    assert old.points is None and old.camera_pose is None
    np.testing.assert_array_equal(old.object_pose, r.object_pose)
    # a file with a cloud but no camera pose is refused, naming the file
    data = dict(np.load(tmp_path / "student.npz"))
    del data["camera_pose"]
    np.savez(tmp_path / "broken.npz", **data)
    with pytest.raises(RolloutError, match=r"broken\.npz.*camera_pose"):
        load_rollout_npz(tmp_path / "broken.npz")
    with pytest.raises(RolloutError, match="point_label"):
        dataclasses.replace(r, point_label=r.point_label[:, :-1]).validate()


def _rot(wxyz) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_scene_draws_frustum_and_labelled_cloud(played):
    import viser

    from dexplore.viewer.scene import POINT_COLORS, RolloutScene

    r = played[0][1]
    server = viser.ViserServer(port=free_port(), verbose=False)
    try:
        scene = RolloutScene(server)
        scene.show(r, FRAMES)
        cam, pts = scene.handles["/student/camera"], scene.handles["/student/points"]
        np.testing.assert_allclose(cam.position, r.camera_pose[FRAMES, :3], atol=1e-6)
        # viser's frustum looks along its +Z: that must be the camera's -Z, towards the object
        q = r.camera_pose[FRAMES, 3:]
        gl = _rot([q[3], q[0], q[1], q[2]])
        cv = _rot(cam.wxyz)
        np.testing.assert_allclose(cv[:, 2], -gl[:, 2], atol=1e-6)
        np.testing.assert_allclose(cv[:, 1], -gl[:, 1], atol=1e-6)
        to_obj = r.object_pose[FRAMES, :3] - r.camera_pose[FRAMES, :3]
        assert cv[:, 2] @ to_obj / np.linalg.norm(to_obj) > 0.8
        filled = r.point_label[FRAMES] > 0
        # viser sends float16 positions: within half a float16 step at 0.5 m
        np.testing.assert_allclose(pts.points[filled], r.points[FRAMES][filled], rtol=0, atol=3e-4)
        np.testing.assert_array_equal(pts.colors[filled], POINT_COLORS[r.point_label[FRAMES][filled]])
        assert set(map(tuple, np.asarray(pts.colors))) <= {tuple(POINT_COLORS[1]), tuple(POINT_COLORS[2])}
        assert cam.visible and pts.visible
        scene.visible["point cloud"] = False
        scene.show(r, 0)
        assert not pts.visible and cam.visible
        # a rollout without a camera drops the student's nodes
        scene.show(dataclasses.replace(r, points=None, point_label=None, camera_pose=None, camera_fov=(0.0, 0.0)), 0)
        assert not any(k.startswith("/student/") for k in scene.handles)
    finally:
        server.stop()


def test_view_cli_serves_a_student_run(student, capsys):
    from dexplore.cli import view as view_cli
    from dexplore.viewer.student import student_source

    source = student_source(student, worlds=1, frames=2, device="cpu", goal="none")
    (r,) = source()
    assert r.frame_count == 3 and r.points.shape[:2] == r.point_label.shape and r.camera_pose.shape == (3, 7)
    (again,) = source()                            # "new rollouts" replays the same cameras and eps
    np.testing.assert_array_equal(again.camera_pose, r.camera_pose)

    argv = [str(student), "--worlds", "1", "--frames", "2", "--device", "cpu", "--port", str(free_port()),
            "--seconds", "0.1"]
    assert view_cli.main(argv + ["--goal", "wrist,object"]) == 0
    assert "serving 1 rollout(s)" in capsys.readouterr().out
    assert view_cli.main(argv + ["--goal", "elbow"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "elbow" in err[0]


def test_a_student_of_another_hand_is_refused_by_name(student):
    from dexplore.learn.errors import CheckpointError
    from dexplore.learn.student_actor import load_student, resolve_student_run

    _, ckpt, cfg = resolve_student_run(student)
    load_student(ckpt, "cpu", hand=cfg.env.hand)  # its own hand loads
    with pytest.raises(CheckpointError, match=r"distilled for hand 'inspire', its task is 'allegro'") as e:
        load_student(ckpt, "cpu", hand="allegro")
    assert str(ckpt) in str(e.value)


def test_a_student_of_an_older_observation_version_is_refused_by_name(student, tmp_path, capsys):
    """A checkpoint without the observation version (one distilled before the keypoint_cloud block
    was put in the cloud's frame) is refused by dexplore-eval, -export, -view and a resume, in one
    line naming the checkpoint and both versions, and nothing is written; an export of one is
    refused by the Controller naming its manifest."""
    import json
    import shutil

    import dexplore_kernels as dk
    from dexplore.cli import evaluate as eval_cli
    from dexplore.cli import export as export_cli
    from dexplore.cli import view as view_cli
    from dexplore.deploy import Controller, DeployError
    from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint

    assert dk.STUDENT_OBS_VERSION == 2
    assert load_checkpoint(latest_checkpoint(student / "checkpoints"))["dims"]["observation_version"] == 2
    old = tmp_path / "old"
    shutil.copytree(student, old, ignore=shutil.ignore_patterns("tensorboard", "eval"))
    ckpt = latest_checkpoint(old / "checkpoints")
    ck = load_checkpoint(ckpt)
    del ck["dims"]["observation_version"]
    save_checkpoint(ckpt, ck)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    commands = {"dexplore-eval": lambda: eval_cli.main([str(old), "--split", "train", "--max-sequences", "1",
                                                        "--device", "cpu", "--out", str(tmp_path / "eval-out")]),
                "dexplore-export": lambda: export_cli.main([str(old), "--out", str(tmp_path / "export-out")]),
                "dexplore-view": lambda: view_cli.main([str(old), "--worlds", "1", "--frames", "2", "--device", "cpu",
                                                        "--port", str(free_port()), "--seconds", "0.1"]),
                "dexplore-distill": lambda: distill_cli.main(["--resume", str(old), "--iterations", "2",
                                                              "--no-evaluate"])}
    for prog, run in commands.items():
        capsys.readouterr()
        assert run() == 2, prog
        err = "\n".join(x for x in capsys.readouterr().err.strip().splitlines()
                        if x != "dexplore-distill: loading Warp, Newton and torch...")
        assert err.startswith(f"{prog}: error: {ckpt}: ") and "\n" not in err, (prog, err)
        assert "observation version 1, this dexplore makes version 2" in err, (prog, err)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    # an export of such a student (here: a manifest without the version) is refused by the Controller
    out = tmp_path / "export"
    assert export_cli.main([str(student), "--out", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["observation"]["version"] == 2
    Controller(out, camera_pose=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))  # its own version loads
    del m["observation"]["version"]
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DeployError, match=r"observation version 1, this dexplore makes version 2") as e:
        Controller(out, camera_pose=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
    assert str(out / "manifest.json") in str(e.value)
