"""HOI-Diff (neu-vi/HOI-Diff) ``results.npy`` to ``HOIMotion``.

``sample/local_generate_obj.py`` ends with ``np.save(out_path/'results.npy', save_dict)``, a
pickled dict:

- ``motion`` (N, 22, 3, T) float32: HumanML3D joints (``recover_from_ric``), y up, facing +z at
  the origin in frame 0, metres, the lowest joint at height 0 (HumanML3D's floor rule);
- ``motion_obj`` (N, 1, 6, T): per frame the object's axis-angle (3) and translation (3);
- ``text`` (N,) strings, ``lengths`` (N,) ints, ``num_samples``, ``num_repetitions``; sample
  ``n`` of repetition ``r`` is row ``r * num_samples + n``;
- ``obj_name``: the 2024 release stores the batch's ``seq_name`` list, BEHAVE sequence names such
  as ``Date03_Sub04_boxmedium`` (object ``name.split('_')[2]``); the current head stores one list
  per repetition and adds a ``dataset`` key (``behave`` / ``omomo``).

Posing, from ``visualize/vis_utils.py`` (``npy2obj_object.pose2mesh``): ``world = R (v - c) + t``
with ``R`` from the axis-angle. The 2024 release loads ``<mesh_dir>/<simplified_mesh[obj]>``
(``<obj>/<obj>_f1000.ply`` and the like, :data:`SIMPLIFIED_MESH`) with ``trimesh.load`` (which
processes the mesh) and centres it on its vertex mean ``c``; the head loads
``<root>/<dataset>_t2m/object_mesh/<obj>/<obj>.obj`` and leaves ``c = 0`` (its centring is
commented out). We keep the mesh file unchanged and fold ``c`` into the pose
(``world = R v + (t - R c)``), then rotate into our z-up frame and lift by
:data:`~zerohoi_env.formats.common.LOWEST_JOINT_HEIGHT_M` so that the toes stand where ours do.
HOI-Diff has no hand points; they are extrapolated from the forearms
(:func:`~zerohoi_env.formats.common.add_hand_joints`). Each such choice is recorded in ``meta``.

The file is read with a restricted unpickler (:mod:`zerohoi_env.formats.safe_pickle`), never with
plain ``pickle``. Frame rate 20 fps (HumanML3D's) unless told; motions are resampled to 30 fps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import (
    HAND_OFFSET_M,
    LOWEST_JOINT_HEIGHT_M,
    Y_UP_TO_Z_UP,
    MotionImportError,
    add_hand_joints,
    at_reference_fps,
    find_mesh,
    numeric_array,
)
from zerohoi_env.formats.safe_pickle import load_pickled_npy
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import read_mesh

HOIDIFF_FPS = 20.0
HOIDIFF_VERSIONS = ("2024", "head")
REQUIRED_KEYS = ("motion", "lengths")

SIMPLIFIED_MESH: dict[str, str] = {
    "backpack": "backpack/backpack_f1000.ply", "basketball": "basketball/basketball_f1000.ply",
    "boxlarge": "boxlarge/boxlarge_f1000.ply", "boxtiny": "boxtiny/boxtiny_f1000.ply",
    "boxlong": "boxlong/boxlong_f1000.ply", "boxsmall": "boxsmall/boxsmall_f1000.ply",
    "boxmedium": "boxmedium/boxmedium_f1000.ply", "chairblack": "chairblack/chairblack_f2500.ply",
    "chairwood": "chairwood/chairwood_f2500.ply", "monitor": "monitor/monitor_closed_f1000.ply",
    "keyboard": "keyboard/keyboard_f1000.ply", "plasticcontainer": "plasticcontainer/plasticcontainer_f1000.ply",
    "stool": "stool/stool_f1000.ply", "tablesquare": "tablesquare/tablesquare_f2000.ply",
    "toolbox": "toolbox/toolbox_f1000.ply", "suitcase": "suitcase/suitcase_f1000.ply",
    "tablesmall": "tablesmall/tablesmall_f1000.ply", "yogamat": "yogamat/yogamat_f1000.ply",
    "yogaball": "yogaball/yogaball_f1000.ply", "trashbin": "trashbin/trashbin_f1000.ply",
    "clothesstand": "clothesstand_cleaned_simplified.obj", "floorlamp": "floorlamp_cleaned_simplified.obj",
    "tripod": "tripod_cleaned_simplified.obj", "whitechair": "whitechair_cleaned_simplified.obj",
    "woodchair": "woodchair_cleaned_simplified.obj",
}  # fmt: skip
"""HOI-Diff 2024's ``simplified_mesh`` table (``visualize/vis_utils.py``): object -> mesh path
relative to ``dataset/behave_t2m/object_mesh``."""


def object_of(name: str) -> str:
    """The object of an ``obj_name`` entry: ``Date03_Sub04_boxmedium`` -> ``boxmedium`` (BEHAVE
    sequence names, split as ``vis_utils.py`` does), a bare object name as it is."""
    parts = name.split("_")
    return parts[2] if len(parts) > 2 else name


def _strings(value, n: int, name: str, path: Path) -> list[str | None]:
    """``n`` strings (or None) from a per-sample field: a string, a list, or a list of lists
    (one per repetition, the head's ``obj_name``), flattened in row order."""
    if value is None:
        return [None] * n
    if isinstance(value, (str, np.str_)):
        return [str(value)] * n
    if isinstance(value, np.ndarray):
        value = value.reshape(-1).tolist()
    if not isinstance(value, (list, tuple)):
        raise MotionImportError(f"{path}: {name}: expected strings, got {type(value).__name__}")
    flat: list = []
    for item in value:
        if isinstance(item, (list, tuple, np.ndarray)):
            flat.extend(np.asarray(item, dtype=object).reshape(-1).tolist())
        else:
            flat.append(item)
    bad = [type(x).__name__ for x in flat if not isinstance(x, (str, np.str_))]
    if bad:
        raise MotionImportError(f"{path}: {name}: expected strings, found {bad[0]}")
    if len(flat) == 1:
        flat = flat * n
    if len(flat) != n:
        raise MotionImportError(f"{path}: {name}: has {len(flat)} entries for {n} samples")
    return [str(x) for x in flat]


def _count(data: dict, key: str, default: int, path: Path) -> int:
    if key not in data:
        return default
    value = numeric_array(data[key], f"{path}: {key}")
    if value.size != 1 or value.reshape(-1)[0] != int(value.reshape(-1)[0]) or value.reshape(-1)[0] < 1:
        raise MotionImportError(f"{path}: {key}: expected a positive integer, got {data[key]!r}")
    return int(value.reshape(-1)[0])


def guess_version(data: dict) -> str:
    """``"head"`` when the file has the head's ``dataset`` key or per-repetition ``obj_name``
    lists, else ``"2024"``."""
    names = data.get("obj_name")
    nested = isinstance(names, (list, tuple)) and any(isinstance(x, (list, tuple, np.ndarray)) for x in names)
    return "head" if "dataset" in data or nested else "2024"


def mesh_candidates(mesh_dir: Path, obj: str, dataset: str | None, version: str) -> list[Path]:
    """Where each version keeps an object's mesh, in the order tried."""
    if version == "2024":
        return [mesh_dir / SIMPLIFIED_MESH[obj]] if obj in SIMPLIFIED_MESH else []
    roots = ([mesh_dir / f"{dataset}_t2m" / "object_mesh"] if dataset else []) + [mesh_dir / "object_mesh", mesh_dir]
    out = []
    for root in roots:
        out.append(root / obj / f"{obj}.obj")
        if obj in SIMPLIFIED_MESH:
            out.append(root / SIMPLIFIED_MESH[obj])
    return out


def _find_object_mesh(mesh_dir: Path, obj: str, dataset: str | None, version: str) -> Path:
    for candidate in mesh_candidates(mesh_dir, obj, dataset, version):
        if candidate.is_file():
            return candidate
    return find_mesh(mesh_dir, obj)


def object_pose_z_up(motion_obj: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HOI-Diff's (6, T) object track of a mesh it centres on ``centre`` (3,) (zeros: not
    centred) to our ``(object_pos (T, 3), object_rot (T, 4))`` for the uncentred mesh, z up,
    before the floor shift."""
    aa = motion_obj[:3].T
    t = motion_obj[3:].T
    r = rot.to_matrix(rot.from_axis_angle(aa))
    pos_y_up = t - r @ centre
    return pos_y_up @ Y_UP_TO_Z_UP.T, rot.from_matrix(Y_UP_TO_Z_UP @ r)


def vertex_mean(mesh: trimesh.Trimesh | str | os.PathLike) -> np.ndarray:
    """The vertex mean HOI-Diff 2024 centres on: that of ``trimesh.load(path)``, i.e. after
    trimesh's default processing (merged duplicate vertices)."""
    if not isinstance(mesh, trimesh.Trimesh):
        mesh = read_mesh(mesh, MotionImportError, process=True)
    return np.asarray(mesh.vertices, dtype=np.float64).mean(axis=0)


def _read(path: Path) -> dict:
    data = load_pickled_npy(path)
    if not isinstance(data, dict):
        raise MotionImportError(f"{path}: expected a pickled dict (HOI-Diff results), got {type(data).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise MotionImportError(f"{path}: missing keys {missing} (found {sorted(map(str, data))})")
    return data


def load_hoidiff(
    path: str | os.PathLike,
    object_mesh: str | os.PathLike | trimesh.Trimesh | None = None,
    fps: float = HOIDIFF_FPS,
    mesh_dir: str | os.PathLike | None = None,
    hoidiff_version: str | None = None,
) -> list[HOIMotion]:
    """Every row of a HOI-Diff ``results.npy`` as an ``HOIMotion`` at 30 fps, z up, 24 joints.

    Args:
        path: the ``results.npy`` file.
        object_mesh: the object mesh for every sample, a path or a ``trimesh.Trimesh``
            (overrides ``mesh_dir``).
        fps: the file's frame rate (HOI-Diff's 20).
        mesh_dir: the folder HOI-Diff reads meshes from (2024: ``dataset/behave_t2m/object_mesh``;
            head: ``dataset``, holding ``<dataset>_t2m/object_mesh``); each row's mesh is found
            from its ``obj_name`` as that version does (:func:`mesh_candidates`).
        hoidiff_version: ``"2024"`` or ``"head"``: which release wrote the file, deciding the
            ``obj_name`` layout, the mesh lookup and the centring; default :func:`guess_version`.
        Without a mesh the motions carry no object (object metrics say "not available").
    """
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise MotionImportError(f"fps: expected a positive frame rate, got {fps!r}")
    if hoidiff_version not in (None,) + HOIDIFF_VERSIONS:
        raise MotionImportError(f"hoidiff_version: expected one of {HOIDIFF_VERSIONS}, got {hoidiff_version!r}")
    path = Path(path)
    data = _read(path)
    version = hoidiff_version or guess_version(data)
    human = numeric_array(data["motion"], f"{path}: motion")
    if human.ndim != 4 or human.shape[1:3] != (22, 3) or human.shape[0] < 1 or human.shape[3] < 2:
        raise MotionImportError(f"{path}: motion: expected shape (N, 22, 3, T) with N >= 1 and T >= 2, got {human.shape}")
    n, num_frames = human.shape[0], human.shape[3]
    lengths = numeric_array(data["lengths"], f"{path}: lengths").reshape(-1)
    if lengths.shape != (n,) or np.any(lengths != np.round(lengths)) or lengths.min() < 2 or lengths.max() > num_frames:
        raise MotionImportError(f"{path}: lengths: expected {n} integer lengths in 2..{num_frames}, got {lengths.tolist()}")
    lengths = lengths.astype(int)
    track = data.get("motion_obj")
    if track is not None:
        track = numeric_array(track, f"{path}: motion_obj")
        if track.shape != (n, 1, 6, num_frames):
            raise MotionImportError(f"{path}: motion_obj: expected shape ({n}, 1, 6, {num_frames}), got {track.shape}")
    num_samples = _count(data, "num_samples", n, path)
    names = _strings(data.get("obj_name"), n, "obj_name", path)
    texts = _strings(data.get("text"), n, "text", path)
    datasets = _strings(data.get("dataset"), n, "dataset", path)
    if mesh_dir is not None and not Path(mesh_dir).is_dir():
        raise MotionImportError(f"mesh_dir: {mesh_dir} is not a folder")
    centres: dict[str, np.ndarray] = {}
    motions = []
    for i in range(n):
        length = int(lengths[i])
        joints = add_hand_joints(np.transpose(human[i, :, :, :length], (2, 0, 1)) @ Y_UP_TO_Z_UP.T)
        joints[..., 2] += LOWEST_JOINT_HEIGHT_M
        obj = None if names[i] is None else object_of(names[i])
        meta = {
            "method": "hoidiff",
            "source": str(path),
            "row": i,
            "sample": i % num_samples,
            "repetition": i // num_samples,
            "source_fps": float(fps),
            "hoidiff_version": version,
            "text": texts[i],
            "obj_name": names[i],
            "object": obj,
            "dataset": datasets[i],
            "frame": "peer",
            "floor_shift_m": LOWEST_JOINT_HEIGHT_M,
            "hand_points": f"guessed: {HAND_OFFSET_M * 100:.1f} cm beyond each wrist along the forearm (HOI-Diff has none)",
        }
        fields: dict = {}
        mesh = object_mesh
        if mesh is None and mesh_dir is not None and obj is not None:
            mesh = str(_find_object_mesh(Path(mesh_dir), obj, datasets[i], version))
        if track is not None and mesh is not None:
            key = str(id(mesh)) if isinstance(mesh, trimesh.Trimesh) else str(mesh)
            if version == "2024":
                if key not in centres:
                    centres[key] = vertex_mean(mesh)
                centre = centres[key]
            else:
                centre = np.zeros(3)
            pos, quat = object_pose_z_up(track[i, 0, :, :length], centre)
            pos[:, 2] += LOWEST_JOINT_HEIGHT_M
            fields = dict(object_pos=pos, object_rot=quat, object_mesh=mesh if isinstance(mesh, trimesh.Trimesh) else str(mesh))
            meta["object_centred_on_vertex_mean"] = version == "2024"
            meta["object_centre_m"] = [float(c) for c in centre]
        motion = HOIMotion(fps=float(fps), joints=joints, meta=meta, **fields)
        motions.append(at_reference_fps(motion))
    return motions
