"""dexplore_kernels.depth / .points on CPU against NumPy oracles: pinhole rays, camera poses on
the hemisphere, back-projection with labels and noise, compaction and farthest-point sampling."""

import numpy as np
import pytest
import warp as wp

import dexplore_kernels.depth as dkd
import dexplore_kernels.points as dkp
from dexplore_kernels import KernelArgumentError

DEV = "cpu"
FX, FY, CX, CY = 20.0, 24.0, 7.5, 6.0
H, WD = 10, 14


def _quat_to_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _pixel_dirs(h=H, wd=WD, fx=FX, fy=FY, cx=CX, cy=CY):
    v, u = np.meshgrid(np.arange(h), np.arange(wd), indexing="ij")
    return np.stack([(u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, -np.ones_like(u, float)], -1)


def test_pinhole_rays_match_the_oracle():
    rays = wp.zeros((H, WD, 1, 2), dtype=wp.vec3, device=DEV)
    dkd.pinhole_rays(FX, FY, CX, CY, rays)
    r = rays.numpy()
    d = _pixel_dirs()
    np.testing.assert_allclose(r[:, :, 0, 1], d / np.linalg.norm(d, axis=-1, keepdims=True), atol=1e-6)
    assert np.all(r[:, :, 0, 0] == 0.0)
    # top-left pixel looks left (-x) and up (+y), bottom-right right and down
    assert r[0, 0, 0, 1][0] < 0 < r[0, 0, 0, 1][1] and r[-1, -1, 0, 1][0] > 0 > r[-1, -1, 0, 1][1]
    with pytest.raises(KernelArgumentError, match="rays"):
        dkd.pinhole_rays(FX, FY, CX, CY, wp.zeros((H, WD, 2), dtype=wp.vec3, device=DEV))


def _poses(n, mask, draws=None, radius=(0.5, 0.8), elev=(0.5, 1.2), azim=(-np.pi, np.pi), look=(0.1, -0.2, 0.1),
           pose=None, sph=None, seed=3):
    mask_w = wp.array(np.asarray(mask, np.int32), dtype=wp.int32, device=DEV)
    draws = draws if draws is not None else wp.zeros(n, dtype=wp.int32, device=DEV)
    pose = pose if pose is not None else wp.zeros(n, dtype=wp.transform, device=DEV)
    sph = sph if sph is not None else wp.zeros(n, dtype=wp.vec3, device=DEV)
    dkd.sample_camera_poses(mask_w, seed, draws, radius, elev, azim, look, pose, sph)
    return pose, sph, draws


def test_camera_poses_lie_on_the_hemisphere_and_look_at_the_target():
    n, look = 64, np.array([0.1, -0.2, 0.1])
    pose, sph, draws = _poses(n, np.ones(n), look=tuple(look))
    p, s = pose.numpy(), sph.numpy()
    eye, q = p[:, :3], p[:, 3:]
    r, el, az = s[:, 0], s[:, 1], s[:, 2]
    assert np.all((0.5 <= r) & (r <= 0.8)) and np.all((0.5 <= el) & (el <= 1.2)) and np.all(np.abs(az) <= np.pi)
    off = eye - look
    np.testing.assert_allclose(np.linalg.norm(off, axis=1), r, atol=1e-5)
    np.testing.assert_allclose(np.arcsin(off[:, 2] / r), el, atol=1e-4)
    np.testing.assert_allclose(np.arctan2(off[:, 1], off[:, 0]), az, atol=1e-4)
    assert r.std() > 0.05 and az.std() > 0.5  # really drawn, not constant
    for k in range(n):
        R = _quat_to_matrix(q[k])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-5)
        np.testing.assert_allclose(-R[:, 2], -off[k] / r[k], atol=1e-5)  # -Z looks at the target
        assert abs(R[2, 0]) < 1e-5 and R[2, 1] > 0  # image x horizontal, image up towards world up
    np.testing.assert_array_equal(draws.numpy(), 1)


def test_redraw_changes_only_masked_worlds():
    n = 6
    pose, sph, draws = _poses(n, np.ones(n))
    before = pose.numpy().copy()
    mask = np.array([0, 1, 0, 0, 1, 0])
    _poses(n, mask, draws=draws, pose=pose, sph=sph)
    after = pose.numpy()
    np.testing.assert_array_equal(after[mask == 0], before[mask == 0])
    assert np.all(np.abs(after[mask == 1] - before[mask == 1]).max(axis=1) > 1e-4)
    np.testing.assert_array_equal(draws.numpy(), 1 + mask)


def test_straight_down_camera_is_well_defined():
    pose, _, _ = _poses(2, np.ones(2), elev=(np.pi / 2, np.pi / 2), look=(0.0, 0.0, 0.0))
    for q in pose.numpy()[:, 3:]:
        R = _quat_to_matrix(q)
        assert np.all(np.isfinite(R))
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-5)


def _scene(n=2, seed=0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.3, 1.0, (n, H, WD)).astype(np.float32)
    depth[0, 0, :3] = 0.0  # misses
    shape = rng.integers(0, 4, (n, H, WD)).astype(np.uint32)
    shape[1, 2, 2] = 0xFFFFFFFF
    labels = np.array([0, 1, 2, 2], np.int32)  # shape 0: table, 1: object, 2-3: hand
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pose = np.concatenate([rng.normal(size=(n, 3)), q], 1).astype(np.float32)
    return depth, shape, labels, pose


def _back_project(depth, shape, labels, pose, noise_along=None):
    n = depth.shape[0]
    d = _pixel_dirs()
    lab = labels[np.minimum(shape, len(labels) - 1).astype(np.int64)]
    lab[(shape == 0xFFFFFFFF) | ~(depth > 0)] = 0
    cam = depth[..., None] * d[None]
    if noise_along is not None:
        cam = cam + noise_along[..., None] * (d / np.linalg.norm(d, axis=-1, keepdims=True))[None]
    out = np.zeros((n, H, WD, 3))
    for w in range(n):
        out[w] = cam[w] @ _quat_to_matrix(pose[w, 3:]).T + pose[w, :3]
    out[lab == 0] = 0.0
    return out.reshape(n, -1, 3), lab.reshape(n, -1)


def _run_depth_to_points(depth, shape, labels, pose, noise, frame=0, seed=5):
    n = depth.shape[0]
    cp = wp.zeros((n, H * WD), dtype=wp.vec3, device=DEV)
    cl = wp.zeros((n, H * WD), dtype=wp.int32, device=DEV)
    dkd.depth_to_points(wp.array(depth, dtype=float, device=DEV), wp.array(shape, dtype=wp.uint32, device=DEV),
                        wp.array(labels, dtype=wp.int32, device=DEV), wp.array(pose, dtype=wp.transform, device=DEV),
                        (FX, FY, CX, CY), noise, seed, wp.array([frame], dtype=wp.int32, device=DEV), cp, cl)
    return cp.numpy(), cl.numpy()


def test_depth_to_points_matches_the_oracle_without_noise():
    depth, shape, labels, pose = _scene()
    pts, lab = _run_depth_to_points(depth, shape, labels, pose, 0.0)
    ref_pts, ref_lab = _back_project(depth, shape, labels, pose)
    np.testing.assert_array_equal(lab, ref_lab)
    np.testing.assert_allclose(pts, ref_pts, atol=2e-5)
    assert set(np.unique(lab)) == {0, 1, 2} and np.all(lab[0, :3] == 0) and lab[1, 2 * WD + 2] == 0


def test_depth_to_points_noise_is_along_the_ray_within_bounds():
    depth, shape, labels, pose = _scene(seed=1)
    noise = 0.01
    clean, lab = _run_depth_to_points(depth, shape, labels, pose, 0.0)
    noisy, lab2 = _run_depth_to_points(depth, shape, labels, pose, noise)
    np.testing.assert_array_equal(lab, lab2)
    keep = lab > 0
    for w in range(depth.shape[0]):
        eye = pose[w, :3]
        step = noisy[w][keep[w]] - clean[w][keep[w]]
        mag = np.linalg.norm(step, axis=1)
        assert mag.min() >= -1e-6 and mag.max() <= noise + 1e-5
        ray = clean[w][keep[w]] - eye
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        np.testing.assert_allclose(np.einsum("ij,ij->i", step, ray), mag, atol=2e-5)  # away from the camera
    m = np.linalg.norm(noisy - clean, axis=-1)[keep]
    assert 0.4 * noise < m.mean() < 0.6 * noise and m.max() > 0.9 * noise  # U(0, noise), not a constant
    again, _ = _run_depth_to_points(depth, shape, labels, pose, noise, frame=1)
    assert np.abs(again - noisy)[keep].max() > 1e-3  # the capture counter re-draws the noise


def _fps_oracle(cand, lab, start, n_out):
    valid = np.flatnonzero(lab != 0)
    P, L = cand[valid], lab[valid]
    m = len(valid)
    out, out_lab = np.zeros((n_out, 3), np.float32), np.zeros(n_out, np.int32)
    if m <= n_out:
        out[:m], out_lab[:m] = P, L
        return out, out_lab, m
    dist = np.full(m, 3.0e38, np.float32)
    cur = start % m
    for k in range(n_out):
        out[k], out_lab[k] = P[cur], L[cur]
        d = ((P - P[cur]) ** 2).sum(-1).astype(np.float32)
        dist = np.minimum(dist, d)
        cur = int(np.argmax(dist))
    return out, out_lab, n_out


def _run_fps(cand, lab, start, n_out):
    n, m = lab.shape
    cp = wp.array(cand, dtype=wp.vec3, device=DEV)
    cl = wp.array(lab, dtype=wp.int32, device=DEV)
    pts = wp.zeros((n, n_out), dtype=wp.vec3, device=DEV)
    pl = wp.zeros((n, n_out), dtype=wp.int32, device=DEV)
    cnt = wp.zeros(n, dtype=wp.int32, device=DEV)
    dkp.farthest_points(cp, cl, wp.array(start, dtype=wp.int32, device=DEV),
                        wp.zeros((n, m), dtype=float, device=DEV), pts, pl, cnt)
    return pts.numpy(), pl.numpy(), cnt.numpy()


def test_farthest_points_match_the_oracle():
    rng = np.random.default_rng(7)
    n, m, n_out = 4, 300, 32
    cand = rng.uniform(-0.1, 0.1, (n, m, 3)).astype(np.float32)
    lab = rng.choice([0, 0, 1, 2], (n, m)).astype(np.int32)
    lab[2, 20:] = 0  # 20 or fewer valid: all kept
    lab[3] = 0  # nothing seen
    start = np.array([0, 5, 1, 0], np.int32)
    pts, pl, cnt = _run_fps(cand, lab, start, n_out)
    for w in range(n):
        ref, ref_lab, ref_cnt = _fps_oracle(cand[w], lab[w], start[w], n_out)
        assert cnt[w] == ref_cnt
        np.testing.assert_array_equal(pl[w], ref_lab)
        np.testing.assert_array_equal(pts[w], ref)
    assert cnt[0] == n_out and cnt[2] == (lab[2] != 0).sum() < n_out and cnt[3] == 0
    assert np.all(pl[3] == 0) and np.all(pts[3] == 0) and np.all(np.isfinite(pts))
    # another start gives another selection of the same candidates
    pts5, _, _ = _run_fps(cand, lab, np.array([5, 5, 1, 0], np.int32), n_out)
    assert not np.array_equal(pts5[0], pts[0])


def test_farthest_points_spread_the_cloud():
    """FPS covers a two-cluster cloud evenly; the first N valid pixels would not."""
    rng = np.random.default_rng(2)
    a = rng.normal([0, 0, 0], 0.005, (400, 3))
    b = rng.normal([0.2, 0, 0], 0.005, (40, 3))
    cand = np.concatenate([a, b])[None].astype(np.float32)
    pts, pl, cnt = _run_fps(cand, np.ones((1, 440), np.int32), np.zeros(1, np.int32), 16)
    far = (pts[0, :, 0] > 0.1).sum()
    assert cnt[0] == 16 and 4 <= far <= 12


def test_point_kernels_reject_bad_arrays():
    with pytest.raises(KernelArgumentError, match="dist"):
        dkp.farthest_points(wp.zeros((2, 5), dtype=wp.vec3), wp.zeros((2, 5), dtype=wp.int32),
                            wp.zeros(2, dtype=wp.int32), wp.zeros((2, 4), dtype=float),
                            wp.zeros((2, 3), dtype=wp.vec3), wp.zeros((2, 3), dtype=wp.int32), wp.zeros(2, dtype=wp.int32))
