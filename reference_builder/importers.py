"""Motion-file importers for the motion-prior stage: BVH, AMASS-style npz, HumanML3D joints.

All three give an ``HOIMotion`` with rotations at 30 fps on our skeleton (z up, facing +x at the
zero pose). Conventions of the sources, stated once:

- BVH and the SMPL canonical frame (AMASS, HumanML3D) are y up with the character facing +z and
  its left along +x. ``C`` maps them to ours: our (x, y, z) = their (z, x, y).
- BVH: joints are matched by name (Mixamo, CMU and our own names, table :data:`BVH_NAMES`), the
  spine chain between the hips and the neck fills Torso/Spine/Chest in order; unmatched bodies
  keep their parent's orientation. The file's rest pose (all channels zero) is respected: each
  body is given the rotation that takes our rest bone onto the file's rest bone, so a T-pose file
  and an A-pose file both come out right. Lengths are scaled to our leg length.
- AMASS npz: ``poses`` (T, >= 66) SMPL axis-angles (the first 22 joints are used; the SMPL hand
  joints 22/23 stay straight), ``trans`` (T, 3), ``mocap_framerate``; its world is already z up.
- HumanML3D: ``new_joints`` arrays (T, 22, 3) at 20 fps, y up; rotations are fitted to the joint
  positions by optimisation (bone directions, torch).

Every importer puts the motion on the floor: the lowest ankle over the motion is placed at our
standing ankle height, because the sources' root offsets (SMPL's pelvis joint, BVH units) differ.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import ANKLE_HEIGHT_M, BODY_INDEX, NUM_BODIES, PARENTS, REST_OFFSETS, forward_kinematics

C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Their (y up, facing +z) coordinates -> ours (z up, facing +x): ``ours = C @ theirs``."""
_QC = rot.from_matrix(C)
TARGET_FPS = 30.0


class MotionImportError(ValueError):
    """A motion file that cannot be imported; the message names the file and the problem."""


BVH_NAMES: dict[str, str] = {
    "hips": "Pelvis", "pelvis": "Pelvis", "hip": "Pelvis", "root": "Pelvis",
    "leftupleg": "L_Hip", "lefthip": "L_Hip", "l_hip": "L_Hip", "leftthigh": "L_Hip", "lfemur": "L_Hip",
    "rightupleg": "R_Hip", "righthip": "R_Hip", "r_hip": "R_Hip", "rightthigh": "R_Hip", "rfemur": "R_Hip",
    "leftleg": "L_Knee", "leftknee": "L_Knee", "l_knee": "L_Knee", "leftshin": "L_Knee", "ltibia": "L_Knee",
    "rightleg": "R_Knee", "rightknee": "R_Knee", "r_knee": "R_Knee", "rightshin": "R_Knee", "rtibia": "R_Knee",
    "leftfoot": "L_Ankle", "leftankle": "L_Ankle", "l_ankle": "L_Ankle", "lfoot": "L_Ankle",
    "rightfoot": "R_Ankle", "rightankle": "R_Ankle", "r_ankle": "R_Ankle", "rfoot": "R_Ankle",
    "lefttoebase": "L_Toe", "lefttoe": "L_Toe", "l_toe": "L_Toe", "ltoes": "L_Toe",
    "righttoebase": "R_Toe", "righttoe": "R_Toe", "r_toe": "R_Toe", "rtoes": "R_Toe",
    "neck": "Neck", "neck1": "Neck", "head": "Head",
    "leftshoulder": "L_Thorax", "leftcollar": "L_Thorax", "l_collar": "L_Thorax", "l_thorax": "L_Thorax", "lclavicle": "L_Thorax",
    "rightshoulder": "R_Thorax", "rightcollar": "R_Thorax", "r_collar": "R_Thorax", "r_thorax": "R_Thorax", "rclavicle": "R_Thorax",
    "leftarm": "L_Shoulder", "leftupperarm": "L_Shoulder", "l_shoulder": "L_Shoulder", "lhumerus": "L_Shoulder",
    "rightarm": "R_Shoulder", "rightupperarm": "R_Shoulder", "r_shoulder": "R_Shoulder", "rhumerus": "R_Shoulder",
    "leftforearm": "L_Elbow", "leftelbow": "L_Elbow", "l_elbow": "L_Elbow", "lradius": "L_Elbow",
    "rightforearm": "R_Elbow", "rightelbow": "R_Elbow", "r_elbow": "R_Elbow", "rradius": "R_Elbow",
    "lefthand": "L_Wrist", "leftwrist": "L_Wrist", "l_wrist": "L_Wrist", "lwrist": "L_Wrist",
    "righthand": "R_Wrist", "rightwrist": "R_Wrist", "r_wrist": "R_Wrist", "rwrist": "R_Wrist",
    "l_hand": "L_Hand", "r_hand": "R_Hand",
}
_SPINE_ALIASES = ("spine", "spine1", "spine2", "spine3", "lowerback", "upperback", "chest", "torso", "thorax")


# --------------------------------------------------------------------------------------- BVH


def _strip(name: str) -> str:
    return re.sub(r"^.*[:|]", "", name).lower()


def parse_bvh(text: str, source: str = "BVH"):
    """(names, parents, offsets (J,3), channels per joint, frame_time_s, values (F, C))."""
    tokens = text.split()
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    i = 0
    try:
        if tokens[0].upper() != "HIERARCHY":
            raise MotionImportError(f"{source}: not a BVH file (no HIERARCHY)")
        i = 1
        pending_end = False
        while tokens[i].upper() != "MOTION":
            tok = tokens[i].upper()
            if tok in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                offsets.append(None)
                channels.append([])
                i += 2
            elif tok == "END":
                pending_end = True
                i += 2
            elif tok == "{":
                stack.append(-2 if pending_end else len(names) - 1)
                pending_end = False
                i += 1
            elif tok == "}":
                stack.pop()
                i += 1
            elif tok == "OFFSET":
                if stack and stack[-1] >= 0 and offsets[stack[-1]] is None:
                    offsets[stack[-1]] = [float(x) for x in tokens[i + 1:i + 4]]
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                channels[stack[-1]] = [c.lower() for c in tokens[i + 2:i + 2 + n]]
                i += 2 + n
            else:
                raise MotionImportError(f"{source}: unexpected token {tokens[i]!r} in the hierarchy")
        # End sites push -2 on the stack; parents above are the last real joint on it.
        i += 1
        if tokens[i].lower() != "frames:":
            raise MotionImportError(f"{source}: expected 'Frames:' after MOTION")
        num_frames = int(tokens[i + 1])
        if tokens[i + 2].lower() != "frame" or tokens[i + 3].lower() != "time:":
            raise MotionImportError(f"{source}: expected 'Frame Time:'")
        frame_time = float(tokens[i + 4])
        values = np.asarray(tokens[i + 5:], dtype=np.float64)
    except (IndexError, ValueError) as exc:
        raise MotionImportError(f"{source}: malformed BVH ({exc})") from None
    parents = [p if p >= 0 else -1 for p in parents]
    count = sum(len(c) for c in channels)
    if num_frames < 2 or values.size != num_frames * count:
        raise MotionImportError(f"{source}: {values.size} motion values for {num_frames} frames of {count} channels")
    if frame_time <= 0:
        raise MotionImportError(f"{source}: Frame Time must be positive, got {frame_time}")
    return names, parents, np.asarray(offsets, dtype=np.float64), channels, frame_time, values.reshape(num_frames, count)


def _bvh_rotations(channels: list[list[str]], values: np.ndarray):
    """Per joint (F, 3, 3) local rotation matrices and the root's (F, 3) position channels."""
    col = 0
    mats, root_pos = [], None
    for ch in channels:
        rot_axes = "".join(c[0].upper() for c in ch if c.endswith("rotation"))
        pos_idx = {c[0]: col + k for k, c in enumerate(ch) if c.endswith("position")}
        rot_idx = [col + k for k, c in enumerate(ch) if c.endswith("rotation")]
        if pos_idx and root_pos is None:
            root_pos = np.stack([values[:, pos_idx.get(a, col)] if a in pos_idx else np.zeros(len(values)) for a in "xyz"], axis=1)
        if rot_axes:
            mats.append(Rotation.from_euler(rot_axes, values[:, rot_idx], degrees=True).as_matrix())
        else:
            mats.append(np.broadcast_to(np.eye(3), (len(values), 3, 3)))
        col += len(ch)
    return mats, (root_pos if root_pos is not None else np.zeros((len(values), 3)))


def _map_bvh_joints(names: list[str], parents: list[int]) -> dict[int, int]:
    """BVH joint index -> our body index."""
    mapping: dict[int, int] = {}
    for j, n in enumerate(names):
        body = BVH_NAMES.get(_strip(n))
        if body is not None and BODY_INDEX[body] not in mapping.values():
            mapping[j] = BODY_INDEX[body]
    # The spine chain: joints between the pelvis and the neck, in order, fill Torso, Spine, Chest.
    inverse = {b: j for j, b in mapping.items()}
    if BODY_INDEX["Neck"] in inverse:
        chain = []
        j = parents[inverse[BODY_INDEX["Neck"]]]
        while j >= 0 and mapping.get(j) != BODY_INDEX["Pelvis"]:
            chain.append(j)
            j = parents[j]
        chain = [c for c in reversed(chain) if _strip(names[c]) in _SPINE_ALIASES or c not in mapping]
        for j, body in zip(chain, ("Torso", "Spine", "Chest")):
            mapping[j] = BODY_INDEX[body]
    if BODY_INDEX["Pelvis"] not in mapping.values():
        raise MotionImportError("BVH: no hips/pelvis joint; named joints are " + ", ".join(names))
    return mapping


def _at_target_fps(motion: HOIMotion) -> HOIMotion:
    """Resample to 30 fps; a rate within 0.01 % of it (a BVH 'Frame Time: 0.0333333') is 30 fps."""
    if abs(motion.fps - TARGET_FPS) <= 1e-4 * TARGET_FPS:
        return motion.replace(fps=TARGET_FPS)
    return motion.resample(TARGET_FPS)


def _floor(root_pos: np.ndarray, local_rot: np.ndarray) -> np.ndarray:
    joints, _ = forward_kinematics(root_pos, local_rot)
    lowest = joints[:, [7, 8], 2].min()
    out = root_pos.copy()
    out[:, 2] += ANKLE_HEIGHT_M - lowest
    return out


def _from_globals(globals_: dict[int, np.ndarray], num: int) -> np.ndarray:
    """Local rotations (T,24,4) from the global rotations of some bodies (others follow parents)."""
    g = np.empty((num, NUM_BODIES, 4))
    local = rot.identity((num, NUM_BODIES))
    for b in range(NUM_BODIES):
        if b in globals_:
            g[:, b] = globals_[b]
        else:
            g[:, b] = g[:, PARENTS[b]] if b > 0 else rot.identity((num,))
        if b > 0:
            local[:, b] = rot.multiply(rot.conjugate(g[:, PARENTS[b]]), g[:, b])
        else:
            local[:, 0] = g[:, 0]
    return rot.normalize(local)


def load_bvh(path: str | Path, scale: float | None = None) -> HOIMotion:
    """Import a BVH file (see module doc). ``scale`` (file units -> metres) defaults to the ratio
    of our leg length to the file's."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MotionImportError(f"{path}: cannot read ({exc.strerror})") from None
    names, parents, offsets, channels, frame_time, values = parse_bvh(text, str(path))
    mapping = _map_bvh_joints(names, parents)
    inverse = {b: j for j, b in mapping.items()}
    mats, root_raw = _bvh_rotations(channels, values)
    num = len(values)
    glob_m = [None] * len(names)
    for j in range(len(names)):
        glob_m[j] = mats[j] if parents[j] < 0 else glob_m[parents[j]] @ mats[j]
    # Rest position of every joint in the file (all channels zero), our axes.
    rest = np.zeros((len(names), 3))
    for j in range(len(names)):
        rest[j] = (rest[parents[j]] if parents[j] >= 0 else 0.0) + C @ offsets[j]
    if scale is None:
        legs = [b for b in ("L_Hip", "L_Ankle") if BODY_INDEX[b] in inverse]
        if len(legs) == 2:
            ours = np.linalg.norm(REST_OFFSETS[4] + REST_OFFSETS[7])
            theirs = np.linalg.norm(rest[inverse[BODY_INDEX["L_Ankle"]]] - rest[inverse[BODY_INDEX["L_Hip"]]])
            scale = ours / theirs if theirs > 1e-9 else 1.0
        else:
            scale = 1.0
    globals_: dict[int, np.ndarray] = {}
    for j, b in mapping.items():
        q_file = rot.from_matrix(C @ glob_m[j] @ C.T)
        # Rest correction: our rest bone (to the first mapped child) onto the file's rest bone.
        child = next((c for c in range(NUM_BODIES) if PARENTS[c] == b and c in inverse), None)
        corr = rot.identity()
        if child is not None:
            file_bone = rest[inverse[child]] - rest[j]
            if np.linalg.norm(file_bone) > 1e-9:
                corr = rot.between_vectors(REST_OFFSETS[child], file_bone)
        globals_[b] = rot.normalize(rot.multiply(q_file, np.broadcast_to(corr, (num, 4))))
    local = _from_globals(globals_, num)
    root = (root_raw @ C.T) * scale
    root_pos = _floor(root, local)
    motion = HOIMotion(fps=1.0 / frame_time, root_pos=root_pos, local_rot=local,
                       meta={"source": path.name, "format": "bvh", "scale": float(scale)})
    return _at_target_fps(motion)


# ------------------------------------------------------------------------------------- AMASS


def load_amass(path: str | Path) -> HOIMotion:
    """Import an AMASS-style npz (see module doc)."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise MotionImportError(f"{path}: not a readable npz ({exc})") from None
    for key in ("poses", "trans"):
        if key not in data:
            raise MotionImportError(f"{path}: missing array {key!r} (AMASS npz needs poses, trans, mocap_framerate)")
    poses = np.asarray(data["poses"], dtype=np.float64)
    trans = np.asarray(data["trans"], dtype=np.float64)
    fps_key = next((k for k in ("mocap_framerate", "mocap_frame_rate", "fps") if k in data), None)
    if fps_key is None:
        raise MotionImportError(f"{path}: missing the frame rate (mocap_framerate)")
    fps = float(data[fps_key])
    if poses.ndim != 2 or poses.shape[1] < 66 or trans.shape != (len(poses), 3) or len(poses) < 2:
        raise MotionImportError(f"{path}: poses must be (T, >=66) and trans (T, 3) with T >= 2, got {poses.shape} and {trans.shape}")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(trans)) and fps > 0):
        raise MotionImportError(f"{path}: poses, trans or the frame rate are not finite and positive")
    num = len(poses)
    aa = poses[:, :66].reshape(num, 22, 3)
    q = rot.from_axis_angle(aa)
    local = rot.identity((num, NUM_BODIES))
    qc = np.broadcast_to(_QC, (num, 4))
    for b in range(1, 22):
        local[:, b] = rot.multiply(rot.multiply(qc, q[:, b]), rot.conjugate(qc))
    local[:, 0] = rot.multiply(q[:, 0], rot.conjugate(qc))
    local = rot.normalize(local)
    motion = HOIMotion(fps=fps, root_pos=_floor(trans, local), local_rot=local, meta={"source": path.name, "format": "amass"})
    return _at_target_fps(motion)


# ---------------------------------------------------------------------------------- HumanML3D


def fit_rotations_to_joints(joints: np.ndarray, iterations: int = 250, lr: float = 0.05) -> np.ndarray:
    """Local rotations (T,24,4) whose bones point along the given joints' bones ((T, J, 3), our
    axes, SMPL order, J = 22 or 24); twist is kept minimal by a small pull towards zero."""
    import torch

    from reference_builder.pose_uplift import axis_angle_to_matrix

    joints = np.asarray(joints, dtype=np.float64)
    num, count = joints.shape[:2]
    bones = [b for b in range(1, count) if PARENTS[b] >= 0]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        target = torch.as_tensor(joints)
        tdir = target[:, bones] - target[:, [int(PARENTS[b]) for b in bones]]
        tdir = tdir / tdir.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        offsets = torch.as_tensor(REST_OFFSETS)
        aa = torch.zeros((num, NUM_BODIES, 3), dtype=torch.float64, requires_grad=True)
        opt = torch.optim.Adam([aa], lr=lr)
        for _ in range(iterations):
            opt.zero_grad()
            mats = axis_angle_to_matrix(aa)
            glob = [mats[:, 0]]
            for b in range(1, NUM_BODIES):
                glob.append(glob[int(PARENTS[b])] @ mats[:, b])
            dirs = torch.stack([glob[int(PARENTS[b])] @ offsets[b] for b in bones], dim=1)
            dirs = dirs / dirs.norm(dim=-1, keepdim=True)
            loss = ((dirs - tdir) ** 2).sum() + 1e-4 * (aa**2).sum()
            loss.backward()
            opt.step()
        local = rot.from_axis_angle(aa.detach().numpy())
    finally:
        torch.set_num_threads(threads)
    return rot.normalize(local)


def load_humanml3d(path: str | Path, fps: float = 20.0, iterations: int = 250) -> HOIMotion:
    """Import HumanML3D joints (.npy, (T, 22, 3), y up, 20 fps) by fitting rotations."""
    path = Path(path)
    try:
        joints = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise MotionImportError(f"{path}: not a readable .npy array ({exc})") from None
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1] not in (22, 24) or joints.shape[2] != 3 or len(joints) < 2:
        raise MotionImportError(f"{path}: HumanML3D joints must be (T, 22, 3) with T >= 2, got {joints.shape}")
    if not np.all(np.isfinite(joints)):
        raise MotionImportError(f"{path}: joints contain NaN or inf")
    ours = joints @ C.T
    local = fit_rotations_to_joints(ours, iterations=iterations)
    motion = HOIMotion(fps=fps, root_pos=_floor(ours[:, 0], local), local_rot=local,
                       meta={"source": path.name, "format": "humanml3d"})
    return _at_target_fps(motion)


FORMATS = ("bvh", "amass", "humanml3d")


def guess_format(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix == ".npz":
        return "amass"
    if suffix == ".npy":
        return "humanml3d"
    raise MotionImportError(f"{path}: cannot tell the motion format from the suffix; give --motion-format {'|'.join(FORMATS)}")


def load_motion_file(path: str | Path, fmt: str | None = None, scale: float | None = None) -> HOIMotion:
    """Import a motion file in ``fmt`` (guessed from the suffix when None)."""
    path = Path(path)
    if not path.is_file():
        raise MotionImportError(f"--motion {path}: no such file")
    fmt = fmt or guess_format(path)
    if fmt == "bvh":
        return load_bvh(path, scale=scale)
    if fmt == "amass":
        return load_amass(path)
    if fmt == "humanml3d":
        return load_humanml3d(path)
    raise MotionImportError(f"unknown motion format {fmt!r}; choose {', '.join(FORMATS)}")
