"""WorldCamera on CPU (2 worlds, small images): analytic depth of a box on the table, back-projected
surface points, object/hand segmentation, point count and noise, a hidden object, camera poses,
config errors, torch views, world keys; and (GPU only) the capture replayed from a CUDA graph."""

import math

import numpy as np
import pytest
import warp as wp

from dexplore.assets.hands import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.camera import CameraConfig, CameraConfigError, WorldCamera, shape_labels
from dexplore.sim.config import SimConfig
from dexplore.sim.world import HandObjectWorld

N = 2
PALM_DOWN = (0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5))
HAND_AWAY = (0.0, 0.9, 0.3)  # outside the view of a camera above the box


def _quat_to_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix_to_quat(R):
    w = math.sqrt(max(1e-12, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    return np.array([(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w])


def _look_at(eye, target):
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0, 0, 1.0])
    if np.linalg.norm(r) < 1e-6:
        r = np.cross(f, [0, 1.0, 0])
    r /= np.linalg.norm(r)
    R = np.stack([r, np.cross(r, f), -f], 1)
    return np.concatenate([eye, _matrix_to_quat(R)]).astype(np.float32)


@pytest.fixture(scope="module")
def world():
    hand = load_hand("inspire")
    cfg = SimConfig(world_count=N, substeps=2, seed=1)
    return HandObjectWorld.build(hand, [load_object("box")], np.zeros(N, int), cfg)


def _place(world, hand_pos, box_xy=(0.02, -0.01), yaw=0.4, hand_quat=PALM_DOWN):
    """Hand at hand_pos (palm-down by default), the box resting on the table at box_xy turned by yaw about z."""
    n, J = world.cfg.world_count, world.finger_count
    wrist = np.tile([*hand_pos, *(np.asarray(hand_quat) / np.linalg.norm(hand_quat))], (n, 1))
    fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
    obj = world.objects[0]
    z = obj.rest_height * world.randomization.shape_scale
    q = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    pose = np.array([[box_xy[0], box_xy[1], z[w], *q] for w in range(n)])
    world.reset(np.ones(n, bool), wrist, fq, pose)
    return pose


def _box_half(world):
    v = np.concatenate([np.asarray(h[0]) for h in world.objects[0].hulls])
    return v.min(0), v.max(0)


def _ray_box(o, d, lo, hi):
    """Slab test: (n,) ray parameter of the entry point, inf where the ray misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    tn, tf = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
    return np.where((tf >= tn) & (tf > 0), np.maximum(tn, 0), np.inf)


def _analytic_depth(cam, pose7, box_pose, lo, hi, scale, table_half, margin=0.0):
    """Depth along the optical axis of the box (scaled, posed) and the table top per pixel."""
    fx, fy, cx, cy = cam.intrinsics
    h, wd = cam.cfg.height, cam.cfg.width
    v, u = np.meshgrid(np.arange(h), np.arange(wd), indexing="ij")
    d_cam = np.stack([(u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, -np.ones_like(u, float)], -1).reshape(-1, 3)
    R = _quat_to_matrix(pose7[3:])
    o, d = pose7[:3].astype(float), d_cam @ R.T  # depth = ray parameter since d_cam.z = -1
    Rb = _quat_to_matrix(box_pose[3:])
    t_box = _ray_box((o - box_pose[:3]) @ Rb, d @ Rb, lo * scale - margin, hi * scale + margin)
    hx, hy, hz = table_half
    t_tab = _ray_box(o[None], d, np.array([-hx, -hy, -2 * hz]) - margin, np.array([hx, hy, 0.0]) + margin)
    return t_box.reshape(h, wd), t_tab.reshape(h, wd)


def _camera(world, **kw):
    cfg = CameraConfig(**{"width": 80, "height": 64, "point_noise": 0.0, "num_points": 64, "frame": "world", **kw})
    return WorldCamera(world, cfg, seed=3)


def _set_pose(cam, poses):
    cam.set_poses(np.asarray(poses, np.float32))


def test_depth_of_a_box_on_the_table_is_analytic(world):
    box_pose = _place(world, HAND_AWAY)
    cam = _camera(world)
    eyes = [(0.15, -0.12, 0.25), (-0.05, 0.2, 0.3)]
    poses = [_look_at(e, (box_pose[0, 0], box_pose[0, 1], 0.02)) for e in eyes]
    _set_pose(cam, poses)
    cam.capture()
    depth, sidx = cam.depth.numpy(), cam.shape_index.numpy()
    labels = shape_labels(world.model, world.layout)
    lo, hi = _box_half(world)
    th = world.cfg.table_half_extents
    for w in range(N):
        s = world.randomization.shape_scale[w]
        tb, tt = _analytic_depth(cam, poses[w], box_pose[w], lo, hi, s, th)
        tb_in, _ = _analytic_depth(cam, poses[w], box_pose[w], lo, hi, s, th, margin=-1e-3)
        tb_out, tt_out = _analytic_depth(cam, poses[w], box_pose[w], lo, hi, s, th, margin=1e-3)
        edge = np.isfinite(tb_in) != np.isfinite(tb_out)  # rays grazing a box edge
        sure = ~edge
        want = np.where(np.isfinite(tb), np.minimum(tb, tt), np.where(np.isfinite(tt), tt, 0.0))
        assert np.isfinite(tb[sure]).sum() > 50  # the box fills part of the view
        err = np.abs(depth[w] - want)[sure]
        assert err.max() < 1e-3, f"world {w}: depth error {err.max():.2e} m"
        lab = np.where(sidx[w] == 0xFFFFFFFF, -1, labels[np.minimum(sidx[w], len(labels) - 1)])
        np.testing.assert_array_equal(lab[sure & np.isfinite(tb)], 1)
        np.testing.assert_array_equal(lab[sure & ~np.isfinite(tb) & np.isfinite(tt)], 0)  # table
        assert np.all(depth[w][lab == -1] == 0.0)


def _box_surface_distance(p, box_pose, lo, hi, scale):
    q = (p - box_pose[:3]) @ _quat_to_matrix(box_pose[3:])
    c, e = (lo + hi) / 2 * scale, (hi - lo) / 2 * scale
    a = np.abs(q - c) - e
    outside = np.linalg.norm(np.maximum(a, 0), axis=1)
    return outside + np.minimum(a.max(1), 0)  # signed distance to the box surface


def test_points_lie_on_the_box_and_keep_only_object_and_hand(world):
    box_pose = _place(world, HAND_AWAY)
    cam = _camera(world, num_points=64)
    _set_pose(cam, [_look_at((0.15, -0.12, 0.25), box_pose[w, :3]) for w in range(N)])
    cam.capture()
    pts, lab, cnt = cam.points.numpy(), cam.point_label.numpy(), cam.valid_count.numpy()
    lo, hi = _box_half(world)
    for w in range(N):
        k = cnt[w]
        assert k == 64  # more box pixels than slots: FPS fills them all
        assert np.all(lab[w, :k] == 1)
        d = _box_surface_distance(pts[w, :k], box_pose[w], lo, hi, world.randomization.shape_scale[w])
        assert np.abs(d).max() < 1e-3
    # the cloud spreads over the box, not a clump of neighbouring pixels
    extent = np.ptp(pts[0, :cnt[0]], axis=0).max()
    assert extent > 0.5 * (hi - lo).max() * world.randomization.shape_scale[0]


def test_hand_points_are_labelled_hand(world):
    box_pose = _place(world, (0.12, 0.0, 0.18))
    cam = _camera(world, num_points=256)
    _set_pose(cam, [_look_at((0.35, -0.35, 0.5), (0.06, 0.0, 0.08))] * N)
    cam.capture()
    pts, lab, cnt = cam.points.numpy(), cam.point_label.numpy(), cam.valid_count.numpy()
    lo, hi = _box_half(world)
    palm = world.wrist_pose.numpy()[:, :3]
    for w in range(N):
        k = cnt[w]
        assert (lab[w, :k] == 1).sum() > 10 and (lab[w, :k] == 2).sum() > 10
        d_box = _box_surface_distance(pts[w, :k][lab[w, :k] == 1], box_pose[w], lo, hi,
                                      world.randomization.shape_scale[w])
        assert np.abs(d_box).max() < 1e-3
        hand = pts[w, :k][lab[w, :k] == 2]
        assert np.linalg.norm(hand - palm[w], axis=1).max() < 0.25  # on the hand, not the table
        assert hand[:, 2].min() > 0.05
        assert np.all(lab[w, k:] == 0) and np.all(pts[w, k:] == 0)


@pytest.mark.parametrize("frame", ["root", "heading"])
def test_points_in_the_root_frame(world, frame):
    # tilted so that the root's +x axis has a heading (palm-down it points straight down)
    _place(world, (0.12, 0.0, 0.2), hand_quat=(0.2, 0.6, 0.1, 0.75))
    cam = _camera(world, num_points=128, frame=frame)
    assert cam.points is not cam.points_world
    _set_pose(cam, [_look_at((0.35, -0.35, 0.5), (0.06, 0.0, 0.08))] * N)
    cam.capture()
    pw, pr, lab = cam.points_world.numpy(), cam.points.numpy(), cam.point_label.numpy()
    root = world.wrist_pose.numpy()
    for w in range(N):
        R = _quat_to_matrix(root[w, 3:])
        if frame == "heading":
            yaw = math.atan2(R[1, 0], R[0, 0])  # heading of the root's +x axis
            R = _quat_to_matrix([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        keep = lab[w] != 0
        assert keep.sum() > 20
        np.testing.assert_allclose(pr[w][keep], (pw[w][keep] - root[w, :3]) @ R, atol=1e-5)
        assert np.all(pr[w][~keep] == 0)
    assert np.abs(pr - pw).max() > 0.05  # really another frame


def test_point_count_and_noise_follow_the_settings(world):
    box_pose = _place(world, HAND_AWAY)
    noise = 0.01
    cam = _camera(world, num_points=48, point_noise=noise)
    _set_pose(cam, [_look_at((0.0, -0.2, 0.25), box_pose[w, :3]) for w in range(N)])
    cam.capture()
    assert cam.points.shape == (N, 48, 3) and cam.point_label.shape == (N, 48)
    pts, cnt = cam.points.numpy(), cam.valid_count.numpy()
    lo, hi = _box_half(world)
    d = np.concatenate([_box_surface_distance(pts[w, :cnt[w]], box_pose[w], lo, hi,
                                              world.randomization.shape_scale[w]) for w in range(N)])
    assert np.all(cnt == 48)
    assert d.min() > -noise - 1e-3 and d.max() < noise + 1e-3  # pushed along rays by at most noise
    assert np.abs(d).max() > 0.3 * noise  # and the noise is there
    first = pts.copy()
    cam.capture()  # same scene, new noise
    assert np.abs(cam.points.numpy() - first).max() > 1e-4


def test_sim2real_options_off_run_the_plain_pipeline_and_on_corrupt_it(world):
    import dexplore_kernels.depth as dkd
    import dexplore_kernels.points as dkp

    _place(world, HAND_AWAY)
    off = _camera(world, point_noise=0.005, frame="root")
    assert off.cam_pose_est is off.cam_pose  # no extra array, no extra kernel
    off.capture()
    # bit for bit the steps without the options: render, back-project, sample, into the root frame
    n, h, wd, m = N, 64, 80, 64 * 80
    cand, lab = wp.zeros((n, m), dtype=wp.vec3), wp.zeros((n, m), dtype=wp.int32)
    pts, plab, cnt = wp.zeros((n, 64), dtype=wp.vec3), wp.zeros((n, 64), dtype=wp.int32), wp.zeros(n, dtype=wp.int32)
    root = wp.zeros((n, 64), dtype=wp.vec3)
    dkd.depth_to_points(off.depth, off.shape_index, off.shape_label, off.cam_pose, off.intrinsics, 0.005, 3,
                        wp.zeros(1, dtype=wp.int32), cand, lab)
    dkp.farthest_points(cand, lab, wp.zeros(n, dtype=wp.int32), wp.zeros((n, m), dtype=float), pts, plab, cnt)
    dkp.points_to_root(pts, plab, wp.array(world.wrist_pose.numpy(), dtype=wp.transform), False, root)
    np.testing.assert_array_equal(off.points_world.numpy().reshape(n, 64, 3), pts.numpy())
    np.testing.assert_array_equal(off.points.numpy().reshape(n, 64, 3), root.numpy())
    on = _camera(world, point_noise=0.005, frame="root", depth_noise=0.003, pixel_dropout=0.1, pose_jitter_pos=0.01,
                 pose_jitter_rot=0.02)
    # the camera poses are drawn as without the options (their own random streams)
    np.testing.assert_array_equal(on.cam_pose.numpy(), off.cam_pose.numpy())
    assert np.abs(on.cam_pose_est.numpy()[:, :3] - on.cam_pose.numpy()[:, :3]).max() > 1e-3
    clean = off.depth.numpy()
    on.capture()
    d = on.depth.numpy()
    ret = clean > 0
    lost = ret & (d == 0)
    assert 0.05 < lost.sum() / ret.sum() < 0.15
    err = (d - clean)[ret & ~lost]
    assert 0.002 < err.std() < 0.004
    assert np.abs(on.points.numpy() - off.points.numpy()).max() > 1e-3
    assert "depth noise" in on.cfg.sim2real_summary() and off.cfg.sim2real_summary() == ""
    with pytest.raises(CameraConfigError, match="pixel_dropout"):
        CameraConfig(pixel_dropout=0.95).validate()


def test_worlds_with_one_key_see_the_same_camera_and_noise(world):
    _place(world, HAND_AWAY)  # both worlds hold the same scene
    opts = dict(point_noise=0.005, depth_noise=0.003, pixel_dropout=0.1, pose_jitter_pos=0.01, pose_jitter_rot=0.02)
    own = _camera(world, **opts)
    assert np.abs(own.cam_pose.numpy()[0] - own.cam_pose.numpy()[1]).max() > 1e-3
    cfg = CameraConfig(**{"width": 80, "height": 64, "num_points": 64, "frame": "world", **opts})
    keyed = WorldCamera(world, cfg, seed=3, keys=np.array([1, 1]))
    for _ in range(2):  # a redraw and a second capture keep them together
        keyed.capture()
        for name in ("cam_pose", "cam_pose_est", "depth", "points", "point_label", "valid_count"):
            a = getattr(keyed, name).numpy()
            np.testing.assert_array_equal(a[0], a[1], err_msg=name)
        keyed.redraw(np.ones(N, np.int32))
    assert keyed.valid_count.numpy()[0] > 0
    # key 1 is world 1's own draw
    np.testing.assert_array_equal(WorldCamera(world, cfg, seed=3, keys=np.array([1, 1])).cam_pose.numpy()[0],
                                  own.cam_pose.numpy()[1])
    for bad in (np.array([0]), np.array([0.0, 1.0]), np.array([-1, 0])):
        with pytest.raises(ValueError, match="keys"):
            WorldCamera(world, cfg, keys=bad)


def test_hidden_object_gives_an_empty_flagged_cloud(world):
    _place(world, HAND_AWAY)
    cam = _camera(world)
    # looking at an empty corner of the table, then at the sky
    _set_pose(cam, [_look_at((0.35, 0.35, 0.25), (0.35, 0.35, 0.0)), _look_at((0.0, 0.0, 1.0), (0.3, 0.0, 1.5))])
    cam.capture()
    pts, lab, cnt = cam.points.numpy(), cam.point_label.numpy(), cam.valid_count.numpy()
    np.testing.assert_array_equal(cnt, 0)
    assert np.all(lab == 0) and np.all(pts == 0) and np.all(np.isfinite(pts))
    depth = cam.depth.numpy()
    assert np.all(depth[0] > 0) and np.all(depth[1] == 0)  # the table is seen, then nothing


def test_redraw_keeps_poses_on_the_hemisphere(world):
    cfg = CameraConfig(width=8, height=8, radius_range=(0.55, 0.6), elevation_range=(0.7, 0.9),
                       azimuth_range=(0.0, 1.0), look_at=(0.05, 0.0, 0.1), num_points=8)
    cam = WorldCamera(world, cfg, seed=11)
    p0 = cam.cam_pose.numpy().copy()
    for p in p0:
        off = p[:3] - np.array(cfg.look_at)
        r = np.linalg.norm(off)
        assert 0.55 - 1e-5 <= r <= 0.6 + 1e-5
        assert 0.7 - 1e-4 <= math.asin(off[2] / r) <= 0.9 + 1e-4
        assert -1e-4 <= math.atan2(off[1], off[0]) <= 1.0 + 1e-4
        np.testing.assert_allclose(_quat_to_matrix(p[3:])[:, 2], off / r, atol=1e-5)  # -Z at look_at
    cam.redraw(np.array([False, True]))
    p1 = cam.cam_pose.numpy()
    np.testing.assert_array_equal(p1[0], p0[0])
    assert np.abs(p1[1] - p0[1]).max() > 1e-5
    cam.redraw(wp.array([1, 0], dtype=wp.int32, device=world.cfg.device))
    assert np.abs(cam.cam_pose.numpy()[0] - p0[0]).max() > 1e-5
    with pytest.raises(ValueError, match="shape"):
        cam.redraw(np.ones(3))


def test_capture_allocates_nothing(world, monkeypatch):
    from warp._src import context

    _place(world, (0.12, 0.0, 0.18))
    cam = _camera(world, num_points=32, point_noise=0.01)
    cam.capture()  # warm-up: kernels compiled and loaded
    ptrs = [a.ptr for a in (cam.depth, cam.points, cam.point_label, cam.valid_count, cam.cam_pose)]
    sizes = []
    orig = context.CpuDefaultAllocator.allocate

    def counting(self, size):
        sizes.append(size)
        return orig(self, size)

    monkeypatch.setattr(context.CpuDefaultAllocator, "allocate", counting)
    wp.zeros(4, dtype=float, device="cpu")
    assert len(sizes) == 1  # the counter sees an allocation
    sizes.clear()
    cam.capture()
    cam.capture()
    monkeypatch.undo()
    assert sizes == []
    assert [a.ptr for a in (cam.depth, cam.points, cam.point_label, cam.valid_count, cam.cam_pose)] == ptrs
    assert cam.valid_count.numpy().min() > 0


def test_torch_views_are_zero_copy(world):
    cam = _camera(world, num_points=16)
    v = cam.torch_views()
    assert tuple(v["points"].shape) == (N, 16, 3) and v["points"].data_ptr() == cam.points.ptr
    assert tuple(v["depth"].shape) == (N, 64, 80) and v["depth"].data_ptr() == cam.depth.ptr
    assert tuple(v["cam_pose"].shape) == (N, 7) and v["valid_count"].data_ptr() == cam.valid_count.ptr
    assert v["point_label"].data_ptr() == cam.point_label.ptr
    assert v["points_world"].data_ptr() == cam.points_world.ptr == cam.points.ptr  # frame="world": one array


def test_intrinsics_keep_the_femto_field_of_view():
    for w, h in ((64, 64), (320, 288), (640, 576)):
        fx, fy, cx, cy = CameraConfig(width=w, height=h).intrinsics()
        assert math.isclose(2 * math.degrees(math.atan(w / 2 / fx)), 75.0, rel_tol=1e-6)
        assert math.isclose(2 * math.degrees(math.atan(h / 2 / fy)), 65.0, rel_tol=1e-6)
        assert (cx, cy) == (w / 2, h / 2)
    assert math.isclose(CameraConfig(width=640, height=576).intrinsics()[0], 417.0, abs_tol=0.05)


@pytest.mark.parametrize("field,value", [
    ("width", 0), ("height", 2.5), ("num_points", 0), ("radius_range", (0.8, 0.5)), ("radius_range", (0.0, 0.5)),
    ("elevation_range", (0.0, 1.0)), ("elevation_range", (0.5, 2.0)), ("azimuth_range", (-4.0, 4.0)),
    ("look_at", (0.0, 0.0)), ("point_noise", -0.01), ("point_noise", float("nan")), ("radius_range", (0.5,)),
    ("frame", "camera"),
])
def test_bad_camera_config_names_the_field(field, value):
    with pytest.raises(CameraConfigError) as e:
        CameraConfig(**{field: value}).validate()
    msg = str(e.value)
    assert msg.startswith(f"CameraConfig.{field}:") and "\n" not in msg
    assert isinstance(e.value, ValueError)


def test_bench_camera_cpu_smoke(tmp_path, monkeypatch, capsys):
    import json
    import sys

    from experiments import bench_camera

    out = tmp_path / "cam.json"
    monkeypatch.setattr(sys, "argv", ["bench_camera.py", "--device", "cpu", "--worlds", "2", "--size", "16", "12",
                                      "--points", "16", "--reps", "1", "--orders", "TILED", "--object", "box",
                                      "--out", str(out)])
    bench_camera.main()
    rows = json.loads(out.read_text())
    assert len(rows) == 1 and rows[0]["worlds"] == 2 and rows[0]["render_order"] == "TILED"
    assert rows[0]["images_per_s"] > 0 and rows[0]["own_object_only_ms"] > 0
    monkeypatch.setattr(sys, "argv", ["bench_camera.py", "--device", "cpu", "--size", "0", "12"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        bench_camera.main()
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("bench_camera.py: error: CameraConfig.width:") and err.count("\n") == 1


@pytest.mark.gpu
def test_capture_replays_from_a_cuda_graph():
    hand = load_hand("inspire")
    w = HandObjectWorld.build(hand, [load_object("box")], np.zeros(4, int), SimConfig(world_count=4, device="cuda:0"))
    _place(w, (0.12, 0.0, 0.18))
    cam = WorldCamera(w, CameraConfig(width=48, height=40, point_noise=0.0, num_points=128), seed=2)
    cam.capture()  # warm-up: compiles and loads every kernel outside the capture
    eager = (cam.depth.numpy().copy(), cam.points.numpy().copy(), cam.valid_count.numpy().copy())
    assert eager[2].min() > 0
    with wp.ScopedDevice("cuda:0"):
        with wp.ScopedCapture() as cap:
            cam.capture()
        cam.depth.zero_()
        cam.points.zero_()
        cam.valid_count.zero_()
        wp.capture_launch(cap.graph)
    np.testing.assert_allclose(cam.depth.numpy(), eager[0], atol=1e-6)
    np.testing.assert_allclose(cam.points.numpy(), eager[1], atol=1e-6)
    np.testing.assert_array_equal(cam.valid_count.numpy(), eager[2])
    # a redraw between replays moves the camera and the replay follows it
    cam.redraw(np.ones(4, bool))
    wp.capture_launch(cap.graph)
    assert np.abs(cam.depth.numpy() - eager[0]).max() > 1e-3
