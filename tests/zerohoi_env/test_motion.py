import io
import pickle
import zipfile
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zerohoi_env import rotations as rot
from zerohoi_env.motion import SCHEMA_VERSION, HOIMotion, MotionFormatError, write_npz_bytes
from zerohoi_env.skeleton import forward_kinematics, rest_pose


def _motion(num_frames=30, fps=30.0, seed=0, with_object=True):
    rng = np.random.default_rng(seed)
    t = np.arange(num_frames) / fps
    root, local = rest_pose(num_frames)
    root[:, 0] = 0.5 * np.sin(1.3 * t)
    root[:, 1] = 0.2 * np.cos(0.7 * t)
    axis = rng.normal(size=(24, 3)) * 0.3
    local = rot.from_axis_angle(axis[None] * np.sin(t)[:, None, None])
    kwargs = {}
    if with_object:
        kwargs = dict(object_pos=root + [0.4, 0.0, 0.2], object_rot=rot.from_axis_angle(np.outer(np.sin(t), [0.0, 0.0, 1.0])))
    return HOIMotion(fps=fps, root_pos=root, local_rot=local, meta={"method": "test", "seed": seed}, **kwargs)


def test_save_load_round_trip_to_float32_precision(tmp_path):
    m = _motion()
    m.save(tmp_path / "m.npz")
    back = HOIMotion.load(tmp_path / "m.npz")
    for key in ("root_pos", "local_rot", "object_pos", "object_rot"):
        np.testing.assert_allclose(getattr(back, key), getattr(m, key), atol=1e-6)
    np.testing.assert_allclose(back.joints, m.joints, atol=1e-5)
    assert back.fps == 30.0 and back.meta == {"method": "test", "seed": 0}


def test_saving_twice_gives_identical_bytes(tmp_path):
    m = _motion()
    m.save(tmp_path / "a.npz")
    HOIMotion.load(tmp_path / "a.npz").save(tmp_path / "b.npz")
    m.save(tmp_path / "c.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes() == (tmp_path / "c.npz").read_bytes()


def test_joints_come_from_fk():
    m = _motion(with_object=False)
    np.testing.assert_allclose(m.joints, forward_kinematics(m.root_pos, m.local_rot)[0])
    assert not m.has_object


def test_joints_only_motion(tmp_path):
    joints = _motion().joints
    m = HOIMotion(fps=20.0, joints=joints)
    assert not m.has_rotations and m.global_rot is None
    m.save(tmp_path / "j.npz")
    np.testing.assert_allclose(HOIMotion.load(tmp_path / "j.npz").joints, joints, atol=1e-6)


def test_resample_20_to_30_and_back_reproduces_a_smooth_motion():
    m = _motion(num_frames=61, fps=20.0)
    back = m.resample(30.0).resample(20.0)
    n = back.num_frames
    np.testing.assert_allclose(back.joints, m.joints[:n], atol=1e-4)
    np.testing.assert_allclose(back.object_pos, m.object_pos[:n], atol=1e-4)
    assert np.max(rot.angle_between(back.object_rot, m.object_rot[:n])) < 1e-4


def test_resample_hits_original_frames_and_keeps_duration():
    m = _motion(num_frames=31, fps=30.0)
    up = m.resample(60.0)
    assert up.num_frames == 61 and up.duration_s == pytest.approx(m.duration_s)
    np.testing.assert_allclose(up.root_pos[::2], m.root_pos, atol=1e-12)
    np.testing.assert_allclose(up.local_rot[::2], m.local_rot, atol=1e-12)


def test_object_vertices_apply_the_pose():
    m = _motion(num_frames=4)
    v = np.array([[1.0, 0.0, 0.0]])
    world = m.object_vertices(v)
    np.testing.assert_allclose(world[:, 0], rot.rotate(m.object_rot, v[0]) + m.object_pos)


# ---------------------------------------------------------------- bad input
def test_bad_fps_and_too_few_frames():
    root, local = rest_pose(5)
    for fps in (0.0, -30.0, float("nan"), "fast"):
        with pytest.raises(MotionFormatError, match="fps"):
            HOIMotion(fps=fps, root_pos=root, local_rot=local)
    with pytest.raises(MotionFormatError, match="at least 2 frames"):
        HOIMotion(fps=30.0, root_pos=root[:1], local_rot=local[:1])


@settings(max_examples=25, deadline=None)
@given(
    field=st.sampled_from(["root_pos", "local_rot", "object_pos", "object_rot"]),
    frame=st.integers(0, 9),
    value=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_non_finite_values_name_field_and_frame(field, frame, value):
    m = _motion(num_frames=10)
    arrays = dict(root_pos=m.root_pos.copy(), local_rot=m.local_rot.copy(), object_pos=m.object_pos.copy(), object_rot=m.object_rot.copy())
    arrays[field][frame].flat[0] = value
    with pytest.raises(MotionFormatError, match=rf"{field}: non-finite value .* at frame {frame}"):
        HOIMotion(fps=30.0, **arrays)


@settings(max_examples=25, deadline=None)
@given(
    field=st.sampled_from(["root_pos", "local_rot", "joints", "object_pos", "object_rot"]),
    shape=st.lists(st.integers(1, 5), min_size=1, max_size=4).map(tuple),
)
def test_wrong_shapes_are_named(field, shape):
    good = {"root_pos": (10, 3), "local_rot": (10, 24, 4), "joints": (10, 24, 3), "object_pos": (10, 3), "object_rot": (10, 4)}
    if shape == good[field][1:] or shape[1:] == good[field][1:]:
        return
    m = _motion(num_frames=10)
    arrays = dict(root_pos=m.root_pos, local_rot=m.local_rot, object_pos=m.object_pos, object_rot=m.object_rot)
    if field == "joints":
        arrays = dict(joints=m.joints)
    arrays[field] = np.ones(shape)
    with pytest.raises(MotionFormatError, match=field):
        HOIMotion(fps=30.0, **arrays)


def test_non_unit_quaternion_names_the_frame():
    m = _motion(num_frames=10)
    q = m.local_rot.copy()
    q[7, 3] *= 1.5
    with pytest.raises(MotionFormatError, match="local_rot: non-unit quaternion at frame 7"):
        HOIMotion(fps=30.0, root_pos=m.root_pos, local_rot=q)


def test_mismatched_frame_counts():
    m = _motion(num_frames=10)
    with pytest.raises(MotionFormatError, match="object_pos: has 9 frames, expected 10"):
        HOIMotion(fps=30.0, root_pos=m.root_pos, local_rot=m.local_rot, object_pos=m.object_pos[:9], object_rot=m.object_rot)


def test_load_rejects_truncated_non_zip_unknown_version_and_pickles(tmp_path):
    good = tmp_path / "good.npz"
    _motion().save(good)
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(MotionFormatError, match="truncated"):
        HOIMotion.load(tmp_path / "trunc.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(MotionFormatError, match="not an .npz file"):
        HOIMotion.load(tmp_path / "text.npz")
    with pytest.raises(MotionFormatError, match="no such file"):
        HOIMotion.load(tmp_path / "missing.npz")

    members = dict(np.load(good))
    members["schema_version"] = np.array(SCHEMA_VERSION + 41, dtype=np.int32)
    (tmp_path / "v.npz").write_bytes(write_npz_bytes(members))
    with pytest.raises(MotionFormatError, match="schema_version: unknown version 42"):
        HOIMotion.load(tmp_path / "v.npz")

    # A member pickling an arbitrary object: refused without being unpickled.
    buf = io.BytesIO()
    np.save(buf, np.array([{"evil": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(tmp_path / "p.npz", "w") as zf:
        for key, arr in np.load(good).items():
            b = io.BytesIO()
            np.save(b, arr)
            zf.writestr(key + ".npy", b.getvalue())
        zf.writestr("meta_extra.npy", buf.getvalue())
    # ... and never handed to pickle: unpickling would fail the test, not raise MotionFormatError
    with (
        mock.patch.object(pickle, "load", side_effect=AssertionError("a member was unpickled")),
        mock.patch.object(pickle, "loads", side_effect=AssertionError("a member was unpickled")),
        pytest.raises(MotionFormatError, match="pickled object"),
    ):
        HOIMotion.load(tmp_path / "p.npz")


def test_save_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "m.npz"
    _motion().save(target)
    before = target.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        _motion(seed=1).save(target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]


def test_hand_rot_round_trips_and_is_optional(tmp_path):
    from zerohoi_env import hands
    from zerohoi_env.skeleton import rest_pose

    root, local = rest_pose(3)
    curled = hands.angles_to_hand_rot(np.tile(np.radians(30.0) * np.ones(hands.NUM_FINGER_DOFS), (3, 1)))
    m = HOIMotion(30.0, root_pos=root, local_rot=local, hand_rot=curled)
    back = HOIMotion.load(m.save(tmp_path / "h.npz"))
    np.testing.assert_allclose(back.hand_rot, curled, atol=1e-7)
    assert back.summary()["has_hand_rot"] is True
    # A motion without fingers (every file written before hand_rot existed) is the relaxed hand.
    plain = HOIMotion.load(HOIMotion(30.0, root_pos=root, local_rot=local).save(tmp_path / "p.npz"))
    assert plain.hand_rot is None
    np.testing.assert_array_equal(plain.hand_rot_or_relaxed, hands.relaxed_hand_rot(3))
    assert m.slice(1, 3).hand_rot.shape == (2, 30, 4) and m.resample(15.0).hand_rot.shape == (2, 30, 4)


def test_hand_rot_is_validated():
    from zerohoi_env.skeleton import rest_pose

    root, local = rest_pose(3)
    with pytest.raises(MotionFormatError, match=r"hand_rot: expected shape \(T, 30, 4\)"):
        HOIMotion(30.0, root_pos=root, local_rot=local, hand_rot=np.ones((3, 15, 4)))
    with pytest.raises(MotionFormatError, match="hand_rot: non-unit quaternion at frame 0"):
        HOIMotion(30.0, root_pos=root, local_rot=local, hand_rot=np.ones((3, 30, 4)))
    with pytest.raises(MotionFormatError, match="hand_rot: finger rotations need the body rotations"):
        HOIMotion(30.0, joints=np.zeros((3, 24, 3)), hand_rot=np.tile([1.0, 0, 0, 0], (3, 30, 1)))


def test_a_truncated_root_pos_names_both_frame_counts():
    from zerohoi_env.skeleton import rest_pose

    root, local = rest_pose(5)
    with pytest.raises(MotionFormatError, match="root_pos and local_rot: 3 and 5 frames"):
        HOIMotion(30.0, root_pos=root[:3], local_rot=local)
