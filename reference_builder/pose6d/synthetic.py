"""Synthetic HOI cases with hidden ground truth for the 6-DoF fit, and symmetry-aware pose errors.

Each case is an image drawn by the project's numpy rasteriser with the paper's 512 px camera
(focal 700): the project body reaching forward and an object in front of the hands at a uniformly
random orientation, fully inside the image, with metric depth. ``split="exact"`` draws the template
itself; ``"perturbed"`` a variant the estimator never sees: non-uniform scale 0.8 to 1.2 per axis, a
taper and a smooth bulge of the surface, and a different procedural texture. The accuracy benchmark
(``benchmarks/pose6d_accuracy.py``) and the tests use this module; the estimator never does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from reference_builder import symmetry as sym_mod
from reference_builder import templates
from reference_builder.pose6d.config import ObjectObservation
from reference_builder.raster import Camera, RenderMesh, render
from zerohoi_env import body, skeleton
from zerohoi_env import rotations as rot


@dataclass
class Case:
    category: str
    split: str
    observation: ObjectObservation
    joints: np.ndarray  # (24,3)
    global_rot: np.ndarray  # (24,4)
    gt_pos: np.ndarray
    gt_rot: np.ndarray  # wxyz
    hand_contact: tuple[bool, bool] = (False, False)  # hands touching the object (``contact=True`` cases)


def reaching_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(24,3) joints and (24,4) global rotations of the body with both arms reaching forward-down."""
    local = rot.identity((1, 24))
    yaw = np.deg2rad(rng.uniform(60.0, 80.0))
    pitch = np.deg2rad(rng.uniform(15.0, 35.0))
    for name, sign in (("L_Shoulder", -1.0), ("R_Shoulder", 1.0)):
        swing = rot.from_axis_angle(np.array([0.0, 0.0, sign * yaw]))  # arm from sideways to forward
        tilt = rot.from_axis_angle(np.array([0.0, pitch, 0.0]))  # then down (about the body's y)
        local[0, skeleton.BODY_INDEX[name]] = rot.multiply(tilt, swing)
    joints, grot = skeleton.forward_kinematics(np.array([[0.0, 0.0, skeleton.STANDING_ROOT_HEIGHT_M]]), local)
    return joints[0], grot[0]


def perturb(mesh: trimesh.Trimesh, rng: np.random.Generator) -> trimesh.Trimesh:
    """A shape and texture variant of a template (same local frame)."""
    v = np.asarray(mesh.vertices, np.float64).copy()
    ext = np.ptp(v, axis=0)
    v *= rng.uniform(0.8, 1.2, size=3)
    a = int(np.argmax(ext))
    others = [i for i in range(3) if i != a]
    v[:, others] *= 1.0 + rng.uniform(-0.15, 0.15) * v[:, a : a + 1] / max(ext[a], 1e-9)
    size = float(ext.max())
    k = rng.normal(size=3) * (2 * np.pi / size)
    bump = np.sin(v @ k + rng.uniform(0, 2 * np.pi))
    # the bulge scales with the thinnest extent, so that thin parts (poles, necks) stay solid
    v += np.asarray(mesh.vertex_normals) * (0.03 * float(ext.min()) * bump)[:, None]
    out = trimesh.Trimesh(v, np.asarray(mesh.faces), process=False)
    base = tuple(int(c) for c in rng.integers(40, 230, size=3))
    out.visual.vertex_colors = templates.procedural_colours(v, base, seed=int(rng.integers(1 << 30)))
    return out


def _push_to_hand(
    drawn: trimesh.Trimesh, q: np.ndarray, pos: np.ndarray, joints: np.ndarray, grot: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, tuple[bool, bool]]:
    """Slide the object from ``pos`` straight towards one hand's palm (drawn at random) until it
    touches the body (3 mm off either surface, by bisection); the hands whose palm points are then
    within ``CONTACT_M`` of its surface are in contact."""
    palms = body.palm_points(joints, grot)[0]  # (2,P,3)
    target = palms[int(rng.integers(2))].mean(0)
    R = rot.to_matrix(q)
    v = np.asarray(drawn.vertices) @ R.T
    body_pts = np.asarray(body.body_mesh(joints, grot).vertices)
    reach = float(np.linalg.norm(v, axis=1).max()) + 0.05
    # the object's surface, densely, with outward normals: the sign of a point's offset from its
    # nearest sample tells inside from outside
    surf, face = trimesh.sample.sample_surface(drawn, 40000, seed=int(rng.integers(1 << 30)))
    normals = np.asarray(drawn.face_normals)[face]
    tree = cKDTree(surf)
    step = target - pos

    def clear(p: np.ndarray) -> bool:
        # the object's vertices off the body, and the body's surface (its mesh vertices near the
        # object) outside the object: a hand's corner cannot poke into a face between vertices
        if body.body_signed_distance(v + p, joints, grot).min() <= 0.003:
            return False
        near = (body_pts[np.linalg.norm(body_pts - p, axis=1) < reach] - p) @ R
        if len(near) == 0:
            return True
        dist, idx = tree.query(near)
        inside = (np.einsum("ni,ni->n", near - surf[idx], normals[idx]) < 0.0) & (dist < 0.1)  # far points: the sign means little
        return not bool(np.any(inside) or np.any(dist < 0.003))

    lo, hi = 0.0, 1.0
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if clear(pos + mid * step):
            lo = mid
        else:
            hi = mid
    pos = pos + lo * step
    tree = cKDTree(v + pos)
    contact = tuple(bool(tree.query(palms[i])[0].min() < CONTACT_M) for i in (0, 1))
    return pos, contact


CONTACT_M = 0.015


def make_case(
    template: trimesh.Trimesh,
    category: str,
    split: str,
    rng: np.random.Generator,
    size_px: int = 512,
    min_pixels: int = 300,
    contact: bool = False,
) -> Case:
    """One case; the camera is re-drawn until the object is inside the image and visible enough.

    ``contact=True``: the object is then slid towards one hand until it touches the body, and
    drawn again until a hand's palm is within ``CONTACT_M`` of it (the hands' labels of the case).
    The default cases (and their random stream) are unchanged by the option.
    """
    joints, grot = reaching_pose(rng)
    drawn = template if split == "exact" else perturb(template, rng)
    radius = float(np.linalg.norm(np.asarray(template.vertices), axis=1).max())
    hand_contact = (False, False)
    for _ in range(50):
        q = rot.from_scipy(Rotation.random(random_state=int(rng.integers(1 << 30))))
        hands = joints[[skeleton.L_HAND, skeleton.R_HAND]].mean(0)
        pos = hands + np.array([0.05 + 0.5 * radius + rng.uniform(0.0, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.15, 0.1)])
        world = np.asarray(drawn.vertices) @ rot.to_matrix(q).T + pos
        sample = world[rng.choice(len(world), size=min(2000, len(world)), replace=False)]
        if body.body_signed_distance(sample, joints, grot).min() > 0.0 and world[:, 2].min() > 0.05:
            if not contact:
                break
            pos, hand_contact = _push_to_hand(drawn, q, pos, joints, grot, rng)
            if any(hand_contact) and (np.asarray(drawn.vertices) @ rot.to_matrix(q).T + pos)[:, 2].min() > 0.05:
                break
    world = np.asarray(drawn.vertices) @ rot.to_matrix(q).T + pos  # where the contact slide left it
    bm = body.body_mesh(joints, grot)
    colours = np.asarray(drawn.visual.vertex_colors)[:, :3].astype(np.uint8)
    for _ in range(50):
        az = np.deg2rad(rng.uniform(-40.0, 40.0))
        eye = np.array([2.8 * np.cos(az), 2.8 * np.sin(az), rng.uniform(1.0, 1.5)])
        cam = Camera.look_at(eye, 0.5 * pos + np.array([0.15, 0.0, 0.55])).scaled(size_px)
        out = render(
            [
                RenderMesh(np.asarray(bm.vertices), np.asarray(bm.faces), label=1, two_sided=False),
                RenderMesh(world, np.asarray(drawn.faces), colours, label=2, two_sided=False),
            ],
            cam,
        )
        obj = out.label == 2
        border = obj[0].any() or obj[-1].any() or obj[:, 0].any() or obj[:, -1].any()
        if not border and obj.sum() >= min_pixels:
            break
    obs = ObjectObservation(rgb=out.rgb, human_mask=out.label == 1, object_mask=out.label == 2, depth=out.depth, camera=cam)
    return Case(category, split, obs, joints, grot, pos, q, hand_contact)


def rotation_error_deg(q_est: np.ndarray, q_gt: np.ndarray, symmetry: dict) -> float:
    R_e, R_g = rot.to_matrix(q_est), rot.to_matrix(q_gt)
    kind = symmetry.get("type", symmetry.get("kind", "none"))  # the template library's key is "type"
    if kind == "spherical":
        return 0.0
    group = [rot.to_matrix(np.asarray(g, float)) for g in symmetry.get("rotations", [[1, 0, 0, 0]])]
    if kind == "axial":
        a = np.asarray(symmetry["axis"], float)
        return min(float(np.degrees(np.arccos(np.clip((R_e @ a) @ (R_g @ G @ a), -1, 1)))) for G in group)
    return min(float(np.degrees(np.arccos(np.clip((np.trace(R_e.T @ R_g @ G) - 1) / 2, -1, 1)))) for G in group)


def with_geometric_symmetry(symmetry: dict, mesh: trimesh.Trimesh) -> dict:
    """The metadata's symmetry plus the near-symmetries of the shape (``symmetry.with_geometric``;
    the templates' metadata already holds them, so this changes only older or hand-made dicts)."""
    return sym_mod.with_geometric(symmetry, np.asarray(mesh.vertices), np.asarray(mesh.faces))


def add_s_cm(template: trimesh.Trimesh, pos_e, q_e, s_e, pos_g, q_g, n: int = 800) -> float:
    v = np.asarray(template.vertices)
    v = v[np.random.default_rng(0).choice(len(v), size=min(n, len(v)), replace=False)]
    est = (s_e * v) @ rot.to_matrix(q_e).T + pos_e
    gt = v @ rot.to_matrix(q_g).T + pos_g
    return float(cKDTree(gt).query(est)[0].mean() * 100.0)


def evaluate(case: Case, template: trimesh.Trimesh, fit, use_coarse: bool, symmetry: dict | None = None) -> dict:
    """Errors of a fit against the case's hidden pose; ``symmetry`` defaults to the template's metadata."""
    sym = symmetry if symmetry is not None else template.metadata.get("symmetry", {"type": "none"})
    pos, q, s = (fit.coarse_pos, fit.coarse_rot, fit.coarse_scale) if use_coarse else (fit.object_pos, fit.object_rot, fit.scale)
    r = rotation_error_deg(q, case.gt_rot, sym)
    t = float(np.linalg.norm(pos - case.gt_pos) * 100.0)
    return {
        "rot_deg": r,
        "trans_cm": t,
        "adds_cm": add_s_cm(template, pos, q, s, case.gt_pos, case.gt_rot),
        "within": r <= 10.0 and t <= 5.0,
        "seconds": fit.seconds,
    }
