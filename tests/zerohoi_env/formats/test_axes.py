"""Every reader's axis convention, pinned by literal coordinates.

The inputs are written by hand in each format's own frame (y up, facing +z, +x the body's left
for HumanML3D, HOI-Diff, BVH and the SMPL body of AMASS; z up for CHOIS), and the expected z-up
results are written as numbers too: head up, left hip at +y, toes forward (+x). Nothing here is
built with ``formats.common.Y_UP_TO_Z_UP``, so replacing it by the identity or by another proper
rotation (say +90 degrees about x, which also puts y up but turns the left side forward) fails.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from zerohoi_env import formats
from zerohoi_env import rotations as rot

S = np.sqrt(0.5)

# Our standing rest pose (22 SMPL body joints, metres, rounded to mm), pelvis 0.95 m up, written
# in the y-up frame: (left, up, forward).
Y_UP_POSE = np.array(
    [
        (0.000, 0.950, 0.000),  # 0 Pelvis
        (0.069, 0.859, -0.006),  # 1 L_Hip
        (-0.069, 0.859, -0.006),  # 2 R_Hip
        (0.000, 1.059, -0.027),  # 3 Torso
        (0.105, 0.480, -0.013),  # 4 L_Knee
        (-0.105, 0.480, -0.013),  # 5 R_Knee
        (0.000, 1.194, -0.026),  # 6 Spine
        (0.090, 0.082, -0.056),  # 7 L_Ankle
        (-0.090, 0.082, -0.056),  # 8 R_Ankle
        (0.000, 1.247, -0.001),  # 9 Chest
        (0.116, 0.030, 0.065),  # 10 L_Toe
        (-0.116, 0.030, 0.065),  # 11 R_Toe
        (0.000, 1.461, -0.044),  # 12 Neck
        (0.080, 1.367, -0.037),  # 13 L_Thorax
        (-0.080, 1.367, -0.037),  # 14 R_Thorax
        (0.000, 1.526, 0.007),  # 15 Head
        (0.174, 1.399, -0.046),  # 16 L_Shoulder
        (-0.174, 1.399, -0.046),  # 17 R_Shoulder
        (0.431, 1.386, -0.070),  # 18 L_Elbow
        (-0.431, 1.386, -0.070),  # 19 R_Elbow
        (0.683, 1.394, -0.073),  # 20 L_Wrist
        (-0.683, 1.394, -0.073),  # 21 R_Wrist
    ]
)

# The same pose in ours (z up): (forward, left, up).
Z_UP_POSE = np.array(
    [
        (0.000, 0.000, 0.950),  # 0 Pelvis
        (-0.006, 0.069, 0.859),  # 1 L_Hip
        (-0.006, -0.069, 0.859),  # 2 R_Hip
        (-0.027, 0.000, 1.059),  # 3 Torso
        (-0.013, 0.105, 0.480),  # 4 L_Knee
        (-0.013, -0.105, 0.480),  # 5 R_Knee
        (-0.026, 0.000, 1.194),  # 6 Spine
        (-0.056, 0.090, 0.082),  # 7 L_Ankle
        (-0.056, -0.090, 0.082),  # 8 R_Ankle
        (-0.001, 0.000, 1.247),  # 9 Chest
        (0.065, 0.116, 0.030),  # 10 L_Toe
        (0.065, -0.116, 0.030),  # 11 R_Toe
        (-0.044, 0.000, 1.461),  # 12 Neck
        (-0.037, 0.080, 1.367),  # 13 L_Thorax
        (-0.037, -0.080, 1.367),  # 14 R_Thorax
        (0.007, 0.000, 1.526),  # 15 Head
        (-0.046, 0.174, 1.399),  # 16 L_Shoulder
        (-0.046, -0.174, 1.399),  # 17 R_Shoulder
        (-0.070, 0.431, 1.386),  # 18 L_Elbow
        (-0.070, -0.431, 1.386),  # 19 R_Elbow
        (-0.073, 0.683, 1.394),  # 20 L_Wrist
        (-0.073, -0.683, 1.394),  # 21 R_Wrist
    ]
)
PELVIS, L_HIP, L_ANKLE, L_TOE, HEAD = 0, 1, 7, 10, 15
QUARTER_TURN_ABOUT_Z = np.array([S, 0.0, 0.0, S])  # wxyz: +x (forward) turns to +y (left)
# A y-up object turned a quarter turn about its up axis (y), seen in ours: the mesh keeps its own
# (y-up) local axes, so its local x (their left, turned to their back) lands on our -x, its local
# y (their up) on our +z and its local z (their forward, turned to their left) on our +y.
OBJECT_MATRIX_Z_UP = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


def two_frames(pose: np.ndarray) -> np.ndarray:
    return np.stack([pose, pose])


def assert_upright_facing_x(joints: np.ndarray, atol: float) -> None:
    """Head 0.576 m above the pelvis, left hip 6.9 cm to +y, left toe 12.1 cm ahead of the ankle."""
    np.testing.assert_allclose(joints[:, HEAD] - joints[:, PELVIS], [[0.007, 0.0, 0.576]] * len(joints), atol=atol)
    np.testing.assert_allclose(joints[:, L_HIP] - joints[:, PELVIS], [[-0.006, 0.069, -0.091]] * len(joints), atol=atol)
    np.testing.assert_allclose(joints[:, L_TOE] - joints[:, L_ANKLE], [[0.121, 0.026, -0.052]] * len(joints), atol=atol)


def same_rotation(q: np.ndarray, expected: np.ndarray) -> bool:
    return bool(np.all(np.abs(np.abs(np.sum(np.asarray(q) * expected, axis=-1)) - 1.0) < 1e-9))


def floor_lift(measured: float) -> float:
    """The vertical shift a reader applied: none, or its floor convention's lift of the toes
    (:data:`~zerohoi_env.formats.common.LOWEST_JOINT_HEIGHT_M`, 2.8 cm); nothing else."""
    allowed = [0.0, float(getattr(formats.common, "LOWEST_JOINT_HEIGHT_M", 0.0))]
    assert min(abs(measured - a) for a in allowed) < 1e-12, f"unexpected vertical shift {measured}"
    return measured


def centred_box(path) -> str:
    trimesh.creation.box(extents=(0.4, 0.2, 0.1)).export(path)  # vertex mean exactly 0
    return str(path)


# ------------------------------------------------------------------------------------ CHOIS (z up)


def test_chois_joints_are_already_z_up(tmp_path):
    np.savez(tmp_path / "seq.npz", global_jpos=two_frames(Z_UP_POSE))
    (m,) = formats.load_chois(tmp_path / "seq.npz")
    np.testing.assert_array_equal(m.joints[:, :22], two_frames(Z_UP_POSE))
    assert_upright_facing_x(m.joints, atol=1e-12)


# ------------------------------------------------------------------------------- HOI-Diff (y up)


def test_hoidiff_joints_and_object_pose_to_z_up(tmp_path):
    human = np.transpose(two_frames(Y_UP_POSE), (1, 2, 0))[None]  # (1, 22, 3, T)
    track = np.zeros((1, 1, 6, 2))
    track[0, 0, :3] = np.array([0.0, np.pi / 2, 0.0])[:, None]  # a quarter turn about their up (y)
    track[0, 0, 3:] = np.array([0.2, 0.8, 0.5])[:, None]  # 0.2 left, 0.8 up, 0.5 forward
    data = {"motion": human, "motion_obj": track, "lengths": np.array([2]), "text": ["t"], "obj_name": ["box"]}
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    (m,) = formats.load_hoidiff(tmp_path / "results.npy", object_mesh=centred_box(tmp_path / "box.obj"), fps=30.0)
    lift = floor_lift(m.joints[0, PELVIS, 2] - 0.950)
    np.testing.assert_allclose(m.joints[:, :22], two_frames(Z_UP_POSE) + [0.0, 0.0, lift], atol=1e-12)
    assert_upright_facing_x(m.joints, atol=1e-12)
    np.testing.assert_allclose(m.object_pos, [[0.5, 0.2, 0.8 + lift]] * 2, atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(m.object_rot), [OBJECT_MATRIX_Z_UP] * 2, atol=1e-12)


# --------------------------------------------------------------------------- generic (y or z up)


def test_generic_y_up_joints_and_object_to_z_up(tmp_path):
    aa = np.array([[0.0, np.pi / 2, 0.0]] * 2)
    np.savez(tmp_path / "g.npz", joints=two_frames(Y_UP_POSE), object_pos=np.array([[0.2, 0.8, 0.5]] * 2), object_rot=aa)
    m = formats.load_generic(tmp_path / "g.npz", up="y")
    np.testing.assert_allclose(m.joints[:, :22], two_frames(Z_UP_POSE), atol=1e-12)
    assert_upright_facing_x(m.joints, atol=1e-12)
    np.testing.assert_allclose(m.object_pos, [[0.5, 0.2, 0.8]] * 2, atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(m.object_rot), [OBJECT_MATRIX_Z_UP] * 2, atol=1e-12)


def test_generic_z_up_is_unchanged(tmp_path):
    np.save(tmp_path / "g.npy", two_frames(Z_UP_POSE))
    m = formats.load_generic(tmp_path / "g.npy", up="z")
    np.testing.assert_array_equal(m.joints[:, :22], two_frames(Z_UP_POSE))


def test_to_z_up_on_single_points():
    np.testing.assert_array_equal(formats.common.to_z_up([1.0, 2.0, 3.0], "y"), [3.0, 1.0, 2.0])
    np.testing.assert_array_equal(formats.common.to_z_up([1.0, 2.0, 3.0], "z"), [1.0, 2.0, 3.0])


# ------------------------------------------------------------------------------ HumanML3D (y up)


def test_humanml3d_joints_to_z_up(tmp_path):
    np.save(tmp_path / "j.npy", two_frames(Y_UP_POSE))
    m = formats.load_humanml3d(tmp_path / "j.npy", fps=30.0)
    # Fitted to our skeleton (bone lengths agree to the millimetre) and put on our floor.
    rel = m.joints[:, :22] - m.joints[:, :1]
    np.testing.assert_allclose(rel, two_frames(Z_UP_POSE - Z_UP_POSE[0]), atol=0.01)
    assert_upright_facing_x(m.joints, atol=0.01)
    np.testing.assert_allclose(m.joints[:, PELVIS, :2], [[0.0, 0.0]] * 2, atol=0.01)


# ------------------------------------------------------------------------------------ BVH (y up)

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 6.9 -9.1 -0.6
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 3.6 -37.9 -0.7
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET -1.5 -39.8 -4.3
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftToeBase
        {
          OFFSET 2.6 -5.2 12.1
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 0 0 2
          }
        }
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -6.9 -9.1 -0.6
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightLeg
    {
      OFFSET -3.6 -37.9 -0.7
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightFoot
      {
        OFFSET 1.5 -39.8 -4.3
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT RightToeBase
        {
          OFFSET -2.6 -5.2 12.1
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 0 0 2
          }
        }
      }
    }
  }
  JOINT Spine
  {
    OFFSET 0 10.9 -2.7
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Spine1
    {
      OFFSET 0 13.5 0.1
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT Spine2
      {
        OFFSET 0 5.3 2.5
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT Neck
        {
          OFFSET 0 21.4 -4.3
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT Head
          {
            OFFSET 0 6.5 5.1
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET 0 10 0
            }
          }
        }
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333333333
"""
BVH_FRAMES = (
    # root at 10 cm to the left and 20 cm forward, no rotation
    "10 95 20 0 0 0" + " 0 0 0" * 13,
    # the same, turned a quarter turn about the file's up axis (y): facing +x (their left)
    "10 95 20 0 0 90" + " 0 0 0" * 13,
)


def test_bvh_offsets_root_and_rotation_to_z_up(tmp_path):
    path = tmp_path / "literal.bvh"
    path.write_text(BVH + "\n".join(BVH_FRAMES) + "\n")
    m = formats.load_bvh(path)
    assert m.meta["scale"] == pytest.approx(0.01, rel=1e-3)
    j = m.joints
    # Frame 0: our rest pose, root 0.2 m forward (+x) and 0.1 m left (+y), ankles on our floor.
    assert_upright_facing_x(j[:1], atol=1e-4)
    np.testing.assert_allclose(j[0, PELVIS], [0.2, 0.1, 0.948], atol=1e-3)
    # Frame 1: turned about z by +90 degrees: forward is +y, the left hip at -x.
    np.testing.assert_allclose(j[1, HEAD] - j[1, PELVIS], [0.0, 0.007, 0.576], atol=1e-4)
    np.testing.assert_allclose(j[1, L_HIP] - j[1, PELVIS], [-0.069, -0.006, -0.091], atol=1e-4)
    np.testing.assert_allclose(j[1, L_TOE] - j[1, L_ANKLE], [-0.026, 0.121, -0.052], atol=1e-4)
    assert same_rotation(m.local_rot[1, 0], QUARTER_TURN_ABOUT_Z)


# ---------------------------------------------------------------------- AMASS (z-up world, SMPL body)


def test_amass_standing_body_and_knee_bend(tmp_path):
    poses = np.zeros((2, 156))
    poses[:, 0:3] = [np.pi / 2, 0.0, 0.0]  # AMASS's usual root: +90 degrees about x stands the y-up body up
    poses[1, 3 * 4 : 3 * 4 + 3] = [np.pi / 2, 0.0, 0.0]  # frame 1: left knee bent 90 degrees about SMPL's x (left)
    trans = np.array([[0.5, -0.2, 0.9]] * 2)
    np.savez(tmp_path / "a.npz", poses=poses, trans=trans, mocap_framerate=30.0)
    m = formats.load_amass(tmp_path / "a.npz")
    j = m.joints
    # The SMPL body faces its +z, which the root rotation sends to world -y; its left (+x) stays +x.
    for t in (0, 1):
        np.testing.assert_allclose(j[t, HEAD] - j[t, PELVIS], [0.0, -0.007, 0.576], atol=1e-9)
        np.testing.assert_allclose(j[t, L_HIP] - j[t, PELVIS], [0.069, 0.006, -0.091], atol=1e-9)
    np.testing.assert_allclose(j[0, L_TOE] - j[0, L_ANKLE], [0.026, -0.121, -0.052], atol=1e-9)
    np.testing.assert_allclose(j[:, PELVIS, :2], trans[:, :2], atol=1e-12)
    # The bent knee sends the shin backwards (world +y, behind the body), level with the knee.
    np.testing.assert_allclose(j[1, L_ANKLE] - j[1, 4], [-0.015, 0.398, 0.043], atol=1e-9)
