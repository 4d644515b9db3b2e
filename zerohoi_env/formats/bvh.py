"""BVH files to ``HOIMotion`` (the motion-prior stage's ``--motion FILE.bvh``).

BVH is y up with the character facing +z and its left along +x (the frame of
:data:`~zerohoi_env.formats.common.Y_UP_TO_Z_UP`). Joints are matched by name (Mixamo, CMU and our
own names, table :data:`BVH_NAMES`); the spine chain between the hips and the neck fills
Torso/Spine/Chest in order; unmatched bodies keep their parent's orientation. The file's rest pose
(all channels zero) is respected: each body is given the rotation that takes our rest bone onto
the file's rest bone, so a T-pose file and an A-pose file both come out right. Lengths are scaled
to our leg length, the motion is put on the floor and resampled to 30 fps.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import Y_UP_TO_Z_UP as C
from zerohoi_env.formats.common import MotionImportError, at_reference_fps, on_floor
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import BODY_INDEX, NUM_BODIES, PARENTS, REST_OFFSETS, local_from_global

BVH_NAMES: dict[str, str] = {
    "hips": "Pelvis",
    "pelvis": "Pelvis",
    "hip": "Pelvis",
    "root": "Pelvis",
    "leftupleg": "L_Hip",
    "lefthip": "L_Hip",
    "l_hip": "L_Hip",
    "leftthigh": "L_Hip",
    "lfemur": "L_Hip",
    "rightupleg": "R_Hip",
    "righthip": "R_Hip",
    "r_hip": "R_Hip",
    "rightthigh": "R_Hip",
    "rfemur": "R_Hip",
    "leftleg": "L_Knee",
    "leftknee": "L_Knee",
    "l_knee": "L_Knee",
    "leftshin": "L_Knee",
    "ltibia": "L_Knee",
    "rightleg": "R_Knee",
    "rightknee": "R_Knee",
    "r_knee": "R_Knee",
    "rightshin": "R_Knee",
    "rtibia": "R_Knee",
    "leftfoot": "L_Ankle",
    "leftankle": "L_Ankle",
    "l_ankle": "L_Ankle",
    "lfoot": "L_Ankle",
    "rightfoot": "R_Ankle",
    "rightankle": "R_Ankle",
    "r_ankle": "R_Ankle",
    "rfoot": "R_Ankle",
    "lefttoebase": "L_Toe",
    "lefttoe": "L_Toe",
    "l_toe": "L_Toe",
    "ltoes": "L_Toe",
    "righttoebase": "R_Toe",
    "righttoe": "R_Toe",
    "r_toe": "R_Toe",
    "rtoes": "R_Toe",
    "neck": "Neck",
    "neck1": "Neck",
    "head": "Head",
    "leftshoulder": "L_Thorax",
    "leftcollar": "L_Thorax",
    "l_collar": "L_Thorax",
    "l_thorax": "L_Thorax",
    "lclavicle": "L_Thorax",
    "rightshoulder": "R_Thorax",
    "rightcollar": "R_Thorax",
    "r_collar": "R_Thorax",
    "r_thorax": "R_Thorax",
    "rclavicle": "R_Thorax",
    "leftarm": "L_Shoulder",
    "leftupperarm": "L_Shoulder",
    "l_shoulder": "L_Shoulder",
    "lhumerus": "L_Shoulder",
    "rightarm": "R_Shoulder",
    "rightupperarm": "R_Shoulder",
    "r_shoulder": "R_Shoulder",
    "rhumerus": "R_Shoulder",
    "leftforearm": "L_Elbow",
    "leftelbow": "L_Elbow",
    "l_elbow": "L_Elbow",
    "lradius": "L_Elbow",
    "rightforearm": "R_Elbow",
    "rightelbow": "R_Elbow",
    "r_elbow": "R_Elbow",
    "rradius": "R_Elbow",
    "lefthand": "L_Wrist",
    "leftwrist": "L_Wrist",
    "l_wrist": "L_Wrist",
    "lwrist": "L_Wrist",
    "righthand": "R_Wrist",
    "rightwrist": "R_Wrist",
    "r_wrist": "R_Wrist",
    "rwrist": "R_Wrist",
    "l_hand": "L_Hand",
    "r_hand": "R_Hand",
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
                    offsets[stack[-1]] = [float(x) for x in tokens[i + 1 : i + 4]]
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                channels[stack[-1]] = [c.lower() for c in tokens[i + 2 : i + 2 + n]]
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
        values = np.asarray(tokens[i + 5 :], dtype=np.float64)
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


def _locals_from_some_globals(globals_: dict[int, np.ndarray], num: int) -> np.ndarray:
    """Local rotations (T,24,4) from the global rotations of some bodies; the others follow their parents."""
    g = np.empty((num, NUM_BODIES, 4))
    for b in range(NUM_BODIES):
        if b in globals_:
            g[:, b] = globals_[b]
        else:
            g[:, b] = g[:, PARENTS[b]] if b > 0 else rot.identity((num,))
    return rot.normalize(local_from_global(g))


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
    local = _locals_from_some_globals(globals_, num)
    root = (root_raw @ C.T) * scale
    root_pos = on_floor(root, local)
    motion = HOIMotion(
        fps=1.0 / frame_time, root_pos=root_pos, local_rot=local, meta={"source": path.name, "format": "bvh", "scale": float(scale)}
    )
    return at_reference_fps(motion)
