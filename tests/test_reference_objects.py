"""A reference's object as the env sees it: relative mesh paths against the reference file's
folder, and handedness checked against the hand (mirrored on request, the object mirrored too)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from dexplore.assets import load_hand, load_object
from dexplore.assets.objects import mirrored_object
from dexplore.data import load_corpus, mirror
from dexplore.data.corpus import Corpus
from dexplore.data.object_meshes import reference_object_path
from dexplore.data.reference import load_reference, save_reference
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.env.config import EnvConfigError
from dexplore.env.handedness import object_key, to_object_frame
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)


def _wedge(path):
    """A triangular prism without y symmetry, centred on its volume centroid [m], written to ``path``."""
    tri = np.array([[0.0, 0.0], [0.06, 0.0], [0.0, 0.03]])
    mesh = trimesh.convex.convex_hull(np.array([[x, y, z] for x, y in tri for z in (0.0, 0.04)]))
    mesh.apply_translation(-mesh.center_mass)
    mesh.export(path)
    return path


def test_relative_mesh_path_resolves_against_the_reference_folder(tmp_path, monkeypatch):
    sub = tmp_path / "refs"
    sub.mkdir()
    _wedge(sub / "wedge.obj")
    ref = load_corpus().get("box_000").replace(object_id="wedge.obj")
    save_reference(ref, sub / "seq.npz")
    monkeypatch.chdir(tmp_path)  # not the reference's folder: "wedge.obj" is not here
    loaded = load_reference(sub / "seq.npz")
    assert loaded.object_id == "wedge.obj"  # kept as stored (saves back unchanged)
    assert reference_object_path(loaded) == str((sub / "wedge.obj").resolve())
    assert object_key(loaded) == str((sub / "wedge.obj").resolve())  # what the env loads
    assert load_object(object_key(loaded)).name == "wedge"
    assert reference_object_path(load_corpus().get("box_000")) == "box"  # a library name as is
    family = ref.replace(object_id="ellipsoid_050x035x030", source=str(sub / "fam.npz"))
    assert reference_object_path(family) == "ellipsoid_050x035x030"  # and so is a family name


def test_mirrored_object_reflects_mesh_and_hulls(tmp_path):
    a = load_object(_wedge(tmp_path / "wedge.obj"))
    m = mirrored_object(a)
    flip = np.array([1.0, -1.0, 1.0])
    assert np.allclose(m.mesh.vertices, a.mesh.vertices * flip)
    assert m.mesh.is_watertight and m.mesh.volume == pytest.approx(a.mesh.volume)  # outward again
    for (v0, f0), (v1, f1) in zip(a.hulls, m.hulls):
        assert np.allclose(v1, v0 * flip) and trimesh.Trimesh(v1, f1).volume > 0
    assert m.rest_height == a.rest_height and m.name == "wedge (mirrored)"


def _left_capture():
    """A left-hand recording: the mirror of a right-hand one, stored as the file it would be."""
    ref = mirror(load_corpus().get("box_000"))
    return ref.replace(meta={**ref.meta, "mirrored": False}, name="box_000_left")


def test_left_reference_on_a_right_hand_is_refused_unless_mirrored():
    corpus = Corpus((_left_capture(),))
    with pytest.raises(EnvConfigError, match=r"box_000\.npz: a left-hand reference \(1 of 1 in the corpus\) cannot "
                                             r"drive a right robot hand; mirror them with --mirror-references"):
        DexploreEnv(load_hand("inspire"), corpus, EnvConfig(world_count=1, device="cpu"), SIM)


def test_mirrored_reference_tracks_the_mirrored_scene_and_object():
    left = _left_capture()
    env = DexploreEnv(load_hand("inspire"), Corpus((left,)),
                      EnvConfig(world_count=1, device="cpu", mirror_references=True), SIM)
    assert env.object_names == ["box (mirrored)"]
    assert np.allclose(env.objects[0].mesh.vertices, load_object("box").mesh.vertices * [1, -1, 1])
    want = mirror(left)
    assert want.side == "right" and want.meta["mirrored"] is True
    assert np.allclose(env.bank.keypoints[0, :want.num_frames], want.keypoints, atol=1e-6)


def test_user_mesh_poses_move_to_the_centroid_frame_not_silently(tmp_path):
    """A mesh whose file origin is not its centroid: the sim's object frame is the centroid, so
    the env moves the reference's object poses (about the file origin) by R c, and says so."""
    path = _wedge(tmp_path / "wedge.obj")
    mesh = trimesh.load(path)
    mesh.apply_translation([0.03, -0.02, 0.01])
    mesh.export(path)
    c = np.asarray(trimesh.load(path).center_mass)
    asset = load_object(path)
    assert np.allclose(asset.file_origin, -c) and np.allclose(asset.mesh.center_mass, 0, atol=1e-9)
    assert np.allclose(mirrored_object(asset).file_origin, -c * [1, -1, 1])
    base = load_corpus().get("box_000")
    ref = base.replace(object_id=str(path))
    env = DexploreEnv(load_hand("inspire"), Corpus((ref,)), EnvConfig(world_count=1, device="cpu"), SIM)
    R = Rotation.from_quat(ref.object_quat)
    want = ref.object_pos + R.apply(c)
    np.testing.assert_allclose(env.bank.obj_pose[0, :ref.num_frames, :3], want, atol=1e-5)
    np.testing.assert_allclose(env.bank.obj_pose[0, :ref.num_frames, 3:], ref.object_quat, atol=1e-6)
    assert to_object_frame(ref, asset).meta["object_frame_shift"] == pytest.approx(list(c))
    assert to_object_frame(base, load_object("box")) is base  # library objects: frame = file frame


def test_open_user_mesh_is_refused_unless_the_env_repairs_it(tmp_path):
    from dexplore.assets.meshes import MeshError

    sheet = tmp_path / "sheet.obj"  # an open surface, as scans come
    sheet.write_text("v 0 0 0\nv 0.06 0 0\nv 0 0.06 0\nv 0.06 0.06 0.03\nf 1 2 3\nf 2 4 3\n")
    ref = load_corpus().get("box_000").replace(object_id=str(sheet))
    with pytest.raises(MeshError, match=r"sheet\.obj: the mesh is not watertight.*--object-mesh-repair"):
        DexploreEnv(load_hand("inspire"), Corpus((ref,)), EnvConfig(world_count=1, device="cpu"), SIM)
    env = DexploreEnv(load_hand("inspire"), Corpus((ref,)),
                      EnvConfig(world_count=1, device="cpu", object_mesh_repair="hull"), SIM)
    assert env.objects[0].mesh.is_watertight
    with pytest.raises(EnvConfigError, match="object_mesh_repair must be"):
        EnvConfig(object_mesh_repair="voxel").validate()


def test_family_object_reference_loads_without_known_objects(tmp_path):
    """load_reference's default knows the family objects beside the library (a family-object
    file needed known_objects= before); an unknown name is still refused, naming the library."""
    from dexplore.data.reference import ReferenceError

    ref = load_corpus().get("box_000").replace(object_id="mug_r040_h090")
    assert load_reference(save_reference(ref, tmp_path / "fam.npz")).object_id == "mug_r040_h090"
    save_reference(ref.replace(object_id="mug_r041_h090"), tmp_path / "bad.npz")
    with pytest.raises(ReferenceError, match=r"bad\.npz: object_id: unknown object 'mug_r041_h090': not a library "
                                             r"object \(.*box.*; or one of the 55 family objects\)"):
        load_reference(tmp_path / "bad.npz")
