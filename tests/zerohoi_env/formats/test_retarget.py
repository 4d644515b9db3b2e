"""Retargeting joints-only motions to skeleton rotations."""

from __future__ import annotations

import numpy as np
import pytest

from zerohoi_env import rotations as rot
from zerohoi_env.formats.retarget import RetargetConfig, retarget, retarget_motion
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import BODY_INDEX, forward_kinematics, rest_pose


def test_random_pose_joints_are_recovered_within_1cm(known):
    _, _, joints = known
    root, local = retarget(joints)
    fitted, _ = forward_kinematics(root, local)
    assert np.linalg.norm(fitted - joints, axis=-1).max() < 0.01


def test_joint_flexions_come_back_as_the_rotations_that_made_them():
    root, local = rest_pose(2)
    made = {
        "L_Hip": (0.0, -40.0, 0.0),
        "L_Knee": (0.0, 60.0, 0.0),
        "R_Knee": (0.0, 30.0, 0.0),
        "L_Shoulder": (0.0, 0.0, -50.0),
        "L_Elbow": (0.0, 0.0, -70.0),
    }
    for name, deg in made.items():
        local[:, BODY_INDEX[name]] = rot.from_axis_angle(np.radians(deg))
    joints, _ = forward_kinematics(root, local)
    _, got = retarget(joints, RetargetConfig(ik_iterations=0))
    for name in made:
        err = np.degrees(rot.angle_between(got[0, BODY_INDEX[name]], local[0, BODY_INDEX[name]]))
        # The forearm keeps its parent's twist (swing only), hence its looser bound.
        assert err < (3.0 if name == "L_Elbow" else 0.5), (name, err)
    for name in ("R_Hip", "L_Ankle", "Torso", "L_Thorax"):
        assert np.degrees(rot.angle_between(got[0, BODY_INDEX[name]], rot.identity())) < 0.5, name


def test_ik_reduces_the_error_of_a_longer_skeleton():
    from tests.zerohoi_env.formats.conftest import known_motion

    _, _, joints = known_motion(4)
    taller = joints[:, :1] + 1.08 * (joints - joints[:, :1])
    errs = []
    for iters in (0, 3):
        root, local = retarget(taller, RetargetConfig(ik_iterations=iters))
        errs.append(np.linalg.norm(forward_kinematics(root, local)[0] - taller, axis=-1).mean())
    assert errs[1] < errs[0]


def test_retarget_motion_keeps_the_given_joints_and_the_object(known):
    _, _, joints = known
    pos = np.tile([0.4, 0.0, 1.0], (len(joints), 1))
    m = HOIMotion(fps=30.0, joints=joints, object_pos=pos, object_rot=rot.identity((len(joints),)), meta={"method": "chois"})
    out = retarget_motion(m)
    assert out.has_rotations and out.has_object
    np.testing.assert_array_equal(out.joints, joints)
    assert out.meta["method"] == "chois" and out.meta["retarget_mpjpe_m"] < 1e-6


def test_bad_joints_are_refused():
    with pytest.raises(ValueError, match="joints"):
        retarget(np.zeros((5, 22, 3)))
    bad = np.zeros((5, 24, 3))
    bad[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        retarget(bad)


def test_an_imported_joints_only_motion_becomes_a_trackable_task(tmp_path):
    from baselines.evaluate import evaluate
    from reference_builder.from_motion import save_task_from_motion
    from zerohoi_env.tasks import load_task

    box = load_task("BoxHold")
    ref = box.reference.slice(0, 30)
    imported = HOIMotion(
        fps=30.0, joints=ref.joints, object_pos=ref.object_pos, object_rot=ref.object_rot, meta={"method": "chois", "source": "test"}
    )
    path = save_task_from_motion(imported, tmp_path / "ImportedHold", object_mesh=box.object_mesh)
    task = load_task(path)
    # The retargeted reference reproduces the imported joints (our skeleton made them).
    np.testing.assert_allclose(task.reference.joints, ref.joints, atol=1e-4)
    assert task.provenance["motion"]["method"] == "chois"
    res = evaluate(str(path), "pd-playback")
    assert res.task == "ImportedHold" and res.outcome["episode_len"] >= 1
