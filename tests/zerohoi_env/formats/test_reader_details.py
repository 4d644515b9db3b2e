"""Reader details that the mutation run (benchmarks/mutation.py) found untested: format names,
what a generic file may hold, encodings, HOI-Diff versions and frame rates, the retarget record."""

from __future__ import annotations

import numpy as np
import pytest

from tests.zerohoi_env.formats.test_axes import BVH, BVH_FRAMES, Y_UP_POSE, Z_UP_POSE, two_frames
from zerohoi_env import formats
from zerohoi_env.formats import hoidiff
from zerohoi_env.formats.retarget import retarget, retarget_motion
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import forward_kinematics


def test_guess_format_names():
    assert [formats.guess_format(f"x{s}") for s in (".bvh", ".BVH", ".npz", ".npy")] == ["bvh", "bvh", "amass", "humanml3d"]


def test_generic_refuses_a_pickled_npy_and_records_its_source(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="not a plain numeric .npy"):
        formats.load_generic(tmp_path / "obj.npy")
    np.save(tmp_path / "g.npy", two_frames(Z_UP_POSE))
    m = formats.load_generic(tmp_path / "g.npy", fps=30.0)
    assert m.meta == {"method": "import", "source": str(tmp_path / "g.npy"), "source_fps": 30.0}


def test_bvh_with_a_non_utf8_byte_in_a_name_still_loads(tmp_path):
    # a Latin-1 'e acute' in a spine joint's name (not valid UTF-8): read with replacement
    data = (BVH + "\n".join(BVH_FRAMES) + "\n").encode().replace(b"JOINT Spine1", b"JOINT Spine1\xe9", 1)
    path = tmp_path / "latin1.bvh"
    path.write_bytes(data)
    m = formats.load_bvh(path)
    assert m.num_frames == 2


def test_hoidiff_version_guess():
    assert hoidiff.guess_version({"obj_name": ["box", "chair"]}) == "2024"
    assert hoidiff.guess_version({"obj_name": [["box"], ["chair"]]}) == "head"
    assert hoidiff.guess_version({"obj_name": ["box"], "dataset": "behave"}) == "head"
    assert hoidiff.guess_version({}) == "2024"


def test_hoidiff_accepts_a_frame_rate_of_one(tmp_path):
    human = np.transpose(two_frames(Y_UP_POSE), (1, 2, 0))[None]
    np.save(tmp_path / "results.npy", {"motion": human, "lengths": np.array([2]), "text": ["t"]}, allow_pickle=True)
    (m,) = formats.load_hoidiff(tmp_path / "results.npy", fps=1.0)
    assert m.fps == 30.0 and m.num_frames == 31  # one second at 30 fps


def test_retarget_motion_records_the_mean_joint_error():
    joints = two_frames(Z_UP_POSE)
    joints = np.concatenate([joints, joints[:, [20, 21]] + [[0.0, 0.086, 0.0], [0.0, -0.086, 0.0]]], axis=1)
    m = retarget_motion(HOIMotion(30.0, joints=joints))
    fk, _ = forward_kinematics(*retarget(joints))
    expected = float(np.mean([np.linalg.norm(fk[t, j] - joints[t, j]) for t in range(2) for j in range(24)]))
    assert m.meta["retarget_mpjpe_m"] == pytest.approx(expected, rel=1e-9) and 0.0 < expected < 0.02
    np.testing.assert_array_equal(m.joints, joints)  # the given joints are kept
