"""Motion importers: a motion written out as BVH / AMASS / HumanML3D comes back as itself."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reference_builder import primitives
from zerohoi_env import formats
from zerohoi_env import rotations as rot
from zerohoi_env.formats import MotionImportError
from zerohoi_env.formats.common import Y_UP_TO_Z_UP as C
from zerohoi_env.skeleton import BODY_NAMES, CHILDREN, REST_OFFSETS


@pytest.fixture(scope="module")
def walk():
    return primitives.generate("walk_hold", "umbrella", (0.0, 0.0, 0.1), (0.85, 0.85, 0.9), False, True, duration_s=2.0).motion


def write_bvh(path, motion, unit=1.0, names=BODY_NAMES, rest_bend_deg=0.0):
    """Our skeleton as a y-up BVH written independently of the importer; ``rest_bend_deg`` bends
    the file's rest pose at the left elbow (an A-pose-like rest) and compensates in the motion."""
    offsets = np.array([C.T @ o for o in REST_OFFSETS]) * unit
    bend = Rotation.from_rotvec(np.radians(rest_bend_deg) * np.array([0.0, 1.0, 0.0]))  # about the file's y (up)
    local = rot.to_matrix(motion.local_rot)
    file_local = np.einsum("ij,tbjk,kl->tbil", C.T, local, C)
    if rest_bend_deg:
        offsets[20] = bend.apply(offsets[20])
        # The elbow's child bone is pre-rotated in the rest pose: undo it in the elbow's channel.
        file_local[:, 18] = file_local[:, 18] @ bend.inv().as_matrix()
        file_local[:, 20] = bend.as_matrix() @ file_local[:, 20]
    lines = ["HIERARCHY"]
    order = []

    def emit(b, depth):
        ind = "  " * depth
        order.append(b)
        lines.append(f"{ind}{'ROOT' if b == 0 else 'JOINT'} {names[b]}")
        lines.append(ind + "{")
        off = offsets[b] if b else np.zeros(3)
        lines.append(f"{ind}  OFFSET {off[0]:.10f} {off[1]:.10f} {off[2]:.10f}")
        lines.append(
            f"{ind}  CHANNELS "
            + ("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if b == 0 else "3 Zrotation Xrotation Yrotation")
        )
        for c in CHILDREN[b]:
            emit(c, depth + 1)
        if not CHILDREN[b]:
            lines.extend([f"{ind}  End Site", ind + "  {", f"{ind}    OFFSET 0 0 0.01", ind + "  }"])
        lines.append(ind + "}")

    emit(0, 0)
    eul = Rotation.from_matrix(file_local.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True).reshape(motion.num_frames, 24, 3)
    root = (motion.root_pos @ C) * unit
    lines += ["MOTION", f"Frames: {motion.num_frames}", "Frame Time: 0.0333333333333"]
    for t in range(motion.num_frames):
        vals = list(root[t]) + [v for b in order for v in eul[t, b]]
        lines.append(" ".join(f"{v:.10f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("unit", [1.0, 100.0])
def test_bvh_round_trip_in_metres_and_centimetres(tmp_path, walk, unit):
    path = tmp_path / "walk.bvh"
    write_bvh(path, walk, unit=unit)
    got = formats.load_motion_file(path)
    assert got.num_frames == walk.num_frames and got.fps == pytest.approx(30.0)
    assert np.abs(got.joints - walk.joints).max() < 1e-6


def test_bvh_mixamo_names_and_a_bent_rest_pose(tmp_path, walk):
    mixamo = list(BODY_NAMES)
    for ours, theirs in {
        "Pelvis": "mixamorig:Hips",
        "L_Hip": "mixamorig:LeftUpLeg",
        "L_Knee": "mixamorig:LeftLeg",
        "L_Shoulder": "mixamorig:LeftArm",
        "L_Elbow": "mixamorig:LeftForeArm",
        "L_Wrist": "mixamorig:LeftHand",
        "Torso": "mixamorig:Spine",
        "Spine": "mixamorig:Spine1",
        "Chest": "mixamorig:Spine2",
    }.items():
        mixamo[BODY_NAMES.index(ours)] = theirs
    path = tmp_path / "mixamo.bvh"
    write_bvh(path, walk, names=mixamo, rest_bend_deg=25.0)
    got = formats.load_bvh(path)
    assert np.abs(got.joints - walk.joints).max() < 1e-6


def test_amass_round_trip(tmp_path, walk):
    num = walk.num_frames
    qc = np.broadcast_to(rot.from_matrix(C), (num, 4))
    poses = np.zeros((num, 156))
    for j in range(1, 22):
        poses[:, 3 * j : 3 * j + 3] = rot.to_axis_angle(rot.multiply(rot.multiply(rot.conjugate(qc), walk.local_rot[:, j]), qc))
    poses[:, :3] = rot.to_axis_angle(rot.multiply(walk.local_rot[:, 0], qc))
    path = tmp_path / "a.npz"
    np.savez(path, poses=poses, trans=walk.root_pos, mocap_framerate=60.0)
    got = formats.load_motion_file(path)
    assert got.fps == 30.0 and got.num_frames == (num - 1) // 2 + 1  # 60 fps resampled to 30
    assert np.abs(got.joints[:, :22] - walk.joints[::2, :22]).max() < 1e-6


def test_humanml3d_joints_are_fitted(tmp_path, walk):
    short = walk.joints[:12, :22]
    path = tmp_path / "j.npy"
    np.save(path, short @ C)  # ours = C @ theirs
    got = formats.load_humanml3d(path, fps=30.0)
    assert np.linalg.norm(got.joints[:, :22] - short, axis=-1).mean() < 0.01


def test_bad_motion_files(tmp_path):
    with pytest.raises(MotionImportError, match="no such file"):
        formats.load_motion_file(tmp_path / "missing.bvh")
    bad = tmp_path / "bad.bvh"
    bad.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n"
    )
    with pytest.raises(MotionImportError, match="3 motion values for 2 frames"):
        formats.load_motion_file(bad)
    npz = tmp_path / "x.npz"
    np.savez(npz, poses=np.zeros((4, 10)), trans=np.zeros((4, 3)), mocap_framerate=30.0)
    with pytest.raises(MotionImportError, match="poses must be"):
        formats.load_motion_file(npz)
    (tmp_path / "x.txt").write_text("1")
    with pytest.raises(MotionImportError, match="--motion-format"):
        formats.load_motion_file(tmp_path / "x.txt")
