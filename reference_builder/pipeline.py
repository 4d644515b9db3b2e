"""The whole build: prompt -> TaskBundle, stage by stage, with provenance, timings and checks.

Stages (one module each): parse the prompt; label contacts; make the object template; generate
the motion prior; produce K 2D milestones; uplift each milestone's keypoints to a skeleton pose;
estimate the object's 6-DoF pose per milestone; interpolate to a dense 30 fps reference with foot
locking and hand-attached objects; export the bundle (atomically, by ``TaskBundle.save``).

Honesty note, recorded in ``task.json``: with the offline defaults the milestones are rendered from
the motion prior, so pose uplift and the 6-DoF step recover what the renderer drew; that is a
self-consistency check of the pipeline, not an independent observation. Only image or video input
from a generator gives the paper's full zero-shot path.
"""

from __future__ import annotations

import platform
import re
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from reference_builder import checks as build_checks
from reference_builder import contacts, interpolate, mesh_grasp, milestones2d, motion_prior, pose_uplift, prompt, symmetry, templates
from reference_builder.grasp import power_sides
from reference_builder.hold import hold_hands
from zerohoi_env import objects
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.tasks import Support, TaskBundle

SELF_CONSISTENCY_NOTE = (
    "offline build: the milestones are rendered from the motion prior, so pose uplift and the object "
    "6-DoF step recover what the renderer drew (a self-consistency check of the pipeline, not an "
    "independent observation); only image or video input from a generator gives the paper's full "
    "zero-shot path"
)
STAGES = ("prompt", "contacts", "object", "motion", "milestones", "pose_uplift", "pose6d", "interpolation", "palms", "fingers", "export")


class BuildError(ValueError):
    """A build input that cannot be used; the message is one line that says what to change."""


@dataclass
class BuildConfig:
    out: str | None = None
    name: str | None = None
    object_mesh: str | None = None
    category: str | None = None
    keep_scale: bool = False
    motion_file: str | None = None
    motion_format: str | None = None
    images: str | None = None
    video: str | None = None
    keypoints: str | None = None
    masks: str | None = None
    llm_url: str | None = None
    llm_model: str = "gpt-4o"
    llm_key_env: str = "OPENAI_API_KEY"
    llm_cache: str | None = None
    milestones: int = 8
    seed: int = 0
    duration_s: float | None = None
    image_size: int = 512
    max_edge_m: float = 0.01
    pose6d: str = "auto"
    """"gt" (the renderer's pose), "fit" (reference_builder.pose6d), "auto": fit when available."""
    pose6d_preset: str = "default"
    pose6d_max_deviation_deg: float = 45.0
    """A fitted milestone rotated further than this from the prior's intended pose is replaced by it."""
    pose6d_max_deviation_m: float = 0.15
    pose6d_min_silhouette_iou: float = 0.85
    """A fitted milestone whose rendered silhouette overlaps the image's object mask less than this
    (intersection over union) is replaced by the prior's pose: the fit's own agreement with the
    image. On the suite's 88 fitted milestones the ones below it are the flag's (0.41-0.77: up to
    15 cm off, two of them within the deviation limits), the mop's (0.40-0.52) and four of the
    umbrella's (0.79-0.83: 6.3-7.3 degrees off); every other one is 0.886 or more and within 4.6
    degrees and 1.1 cm (``benchmarks/README.md``)."""
    uplift_iterations: int = 300
    foot_lock: bool = True
    fingers: bool = True
    """Close the holding hands' fingers onto the object (``hand_rot`` in the reference, ``grip.npz``)."""
    squeeze_depth_m: float = 0.006
    """How far inside the surface the grip targets put each touching finger (finger_grasp.close_hand)."""
    clear_hands: bool = True
    """Show the holding hands ``zerohoi_env.hands.TOUCH_CLEARANCE_M`` off the object (the palms
    stage, :mod:`reference_builder.clearance`, and the fingers' shown pose): a reference that
    touches without entering (IV counts the object's surface voxels, whose centres lie up to 4.3 mm
    outside it, so a palm lying on a face scores about 18 cm^3). The arms as placed, with the palms
    on the surface, and the fingers touching from them, are the bundle's ``drive`` (the body's PD
    targets and the episode's start, ``drive.npz``): cleared palms as targets made worse grips in simulation
    (pd-playback on the built-in suite: 6 of 12 against 8). False shows the palms as placed."""
    finger_keys: str = "middle"
    """Where the fingers are closed: ``"middle"`` once per hand, at its middle holding frame (the
    interpolation keeps each holding wrist fixed relative to the object in the hold window, so one
    closure holds for all of it), or ``"milestones"`` at every milestone that holds (a closure costs
    10-60 s on one core: "a person lifts a box" took 566 s of its 574 s build in this stage)."""
    max_hulls: int = 12
    allow_no_contact: bool = False
    """Keep (with a loud warning) a reference whose labelled holding hand never touches the object."""
    preview: str | None = None
    progress: bool = True

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class BuildResult:
    bundle: TaskBundle
    path: Path | None
    timings_s: dict[str, float]
    checks: dict
    milestones: list = field(default_factory=list)

    def summary(self) -> str:
        b = self.bundle
        lines = [
            f"task      {b.name}  ({b.reference.num_frames} frames, {b.reference.duration_s:.1f} s at 30 fps)",
            f"prompt    {b.prompt}",
            f"object    {b.object_category}  ({len(b.object_mesh.vertices)} vertices, {len(b.collision)} hulls)",
            f"contact   {', '.join(b.contact) or '-'}",
            f"separate  {', '.join(b.separate) or '-'}",
            f"hands     left={b.hand_contact['left']} right={b.hand_contact['right']}",
            f"motion    {b.provenance['motion'].get('primitive', b.provenance['motion'].get('file', ''))} ({b.provenance['motion']['backend']})",
            f"6-DoF     {b.provenance['pose6d']['backend']}",
            f"action    {(b.provenance['prompt'].get('action_match') or {}).get('method', '-')}: {b.provenance['prompt'].get('action')} "
            f"from {(b.provenance['prompt'].get('action_match') or {}).get('matched', '-')!r} "
            f"(similarity {(b.provenance['prompt'].get('action_match') or {}).get('similarity', float('nan')):.2f}) "
            f"-> primitive {(b.provenance['prompt'].get('action_match') or {}).get('primitive', '-')}",
            "checks    " + "  ".join(f"{k}={v}" for k, v in self.checks.items()),
        ]
        m = b.provenance["motion"]
        if m.get("modifiers"):
            ignored = m.get("modifiers_ignored", [])
            lines.append(
                f"modifiers {', '.join(m['modifiers'])}" + (f"  (IGNORED by {m.get('primitive')}: {', '.join(ignored)})" if ignored else "")
            )
        if b.supports:
            lines.append("scene     " + ", ".join(f"{s.name} (top {s.top_m:.2f} m)" for s in b.supports))
        lines += [
            "time      " + "  ".join(f"{k}={v:.1f}s" for k, v in self.timings_s.items()),
        ]
        if self.path is not None:
            lines.append(f"written   {self.path}")
        return "\n".join(lines)


def task_name_from(text: str) -> str:
    """A CamelCase task name from a folder name or prompt ("tasks/barbell" -> "Barbell")."""
    words = re.findall(r"[A-Za-z0-9]+", text)
    name = "".join(w[:1].upper() + w[1:] for w in words)[:48]
    return name or "Task"


def _pose6d_available() -> bool:
    try:
        from reference_builder.pose6d import fit_object_poses  # noqa: F401
    except ImportError:
        return False
    return True


class _Stages:
    """Runs named stages with timings and one tqdm bar over them."""

    def __init__(self, progress: bool):
        from tqdm import tqdm

        self.timings: dict[str, float] = {}
        self.bar = tqdm(total=len(STAGES), desc="build", unit="stage", disable=not progress, leave=False)

    def run(self, name: str, fn, *args, **kwargs):
        self.bar.set_postfix_str(name)
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        self.timings[name] = round(time.perf_counter() - t0, 3)
        self.bar.update(1)
        return out

    def close(self):
        self.bar.close()


def _template(cfg: BuildConfig, parsed: prompt.ParsedPrompt):
    if cfg.object_mesh is not None:
        mesh = templates.load_user_template(cfg.object_mesh, category=parsed.category, keep_scale=cfg.keep_scale, max_edge_m=cfg.max_edge_m)
        mesh.metadata["category"] = parsed.category
        prov = {
            "backend": "mesh-file",
            "file": Path(cfg.object_mesh).name,
            "keep_scale": cfg.keep_scale,
            "remesh_max_edge_m": cfg.max_edge_m,
            "appearance": mesh.metadata.get("appearance"),
            "mesh_hash": objects.mesh_hash(mesh),
        }
    else:
        mesh = templates.make_template(parsed.category, max_edge_m=cfg.max_edge_m)
        prov = {
            "backend": "procedural",
            "category": parsed.category,
            "remesh_max_edge_m": cfg.max_edge_m,
            "size_m": [round(x, 4) for x in mesh.metadata["size_m"]],
        }
    return mesh, prov


def _milestone_source(cfg: BuildConfig):
    if cfg.images is not None or cfg.video is not None:
        return milestones2d.make_milestone_source(
            "images" if cfg.images else "video", images=cfg.images, video=cfg.video, keypoints=cfg.keypoints, masks=cfg.masks
        )
    return milestones2d.make_milestone_source("render", image_size=cfg.image_size)


def _uplift(ms, prior: HOIMotion, frames, cfg: BuildConfig):
    kp = np.stack([m.keypoints for m in ms])
    conf = np.stack([m.keypoint_conf for m in ms])
    ucfg = pose_uplift.UpliftConfig(iterations=cfg.uplift_iterations, seed=cfg.seed)
    res = pose_uplift.uplift(kp, conf, [m.camera for m in ms], prior.root_pos[frames], prior.local_rot[frames], ucfg)
    prov = {
        "backend": "optimisation",
        "config": ucfg.as_dict(),
        "keypoints": "smpl24 (rendered)" if ms[0].object_pose_gt is not None else "import",
        "reprojection_px_mean": round(float(np.mean(res.reprojection_px)), 3),
    }
    return res, prov


def _pose6d(ms, mesh, uplifted_root, uplifted_rot, labels, prior_pos_k, prior_rot_k, cfg: BuildConfig):
    mode = cfg.pose6d
    if mode == "auto":
        mode = "fit" if _pose6d_available() else "gt"
    if mode == "gt":
        if any(m.object_pose_gt is None for m in ms):
            raise BuildError("--pose6d gt needs rendered milestones; generator images need --pose6d fit")
        pos = np.stack([m.object_pose_gt[0] for m in ms])
        q = np.stack([m.object_pose_gt[1] for m in ms])
        return pos, q, {"backend": "ground-truth (the renderer's object pose)"}
    if mode != "fit":
        raise BuildError(f"--pose6d must be gt, fit or auto, got {cfg.pose6d!r}")
    if not _pose6d_available():
        raise BuildError("--pose6d fit needs reference_builder.pose6d, which is not installed in this checkout")
    from reference_builder.pose6d import ObjectObservation, Pose6DConfig, fit_object_poses
    from zerohoi_env.skeleton import forward_kinematics

    joints, grot = forward_kinematics(uplifted_root, uplifted_rot)
    obs = [
        ObjectObservation(rgb=m.rgb, human_mask=m.human_mask | m.object_mask, object_mask=m.object_mask, depth=m.depth, camera=m.camera)
        for m in ms
    ]
    p6 = Pose6DConfig.named(cfg.pose6d_preset)
    fits = fit_object_poses(obs, mesh, joints, grot, hand_contact=(labels.left_hand, labels.right_hand), config=p6)
    pos = np.stack([f.object_pos for f in fits])
    sym = mesh.metadata.get("symmetry", {"type": "none"})
    # Of the symmetric equivalents the image cannot tell apart, keep the one nearest the prior's
    # intended pose, so interpolation never spins the object through its symmetry.
    q = symmetry.canonicalize(np.stack([f.object_rot for f in fits]), prior_rot_k, sym)
    prov = {
        "backend": "fit",
        "preset": cfg.pose6d_preset,
        "features": p6.features,
        "ok": [bool(f.ok) for f in fits],
        "silhouette_iou": [round(float(f.silhouette_iou), 3) for f in fits],
        "scale": [round(float(f.scale), 3) for f in fits],
    }
    if ms[0].object_pose_gt is not None:
        gt_pos = np.stack([m.object_pose_gt[0] for m in ms])
        gt_rot = np.stack([m.object_pose_gt[1] for m in ms])
        prov["error_vs_render_cm"] = [round(float(x), 2) for x in 100 * np.linalg.norm(pos - gt_pos, axis=-1)]
        prov["error_vs_render_deg"] = [round(float(x), 2) for x in np.degrees(symmetry.symmetric_angle(q, gt_rot, sym))]
    # A frame the fit flags as failed, or whose pose is implausibly far from the motion prior's
    # intended one (the object cannot leave the hands or flip between neighbouring milestones),
    # takes the prior's pose instead, recorded as such.
    dev_deg = np.degrees(symmetry.symmetric_angle(q, prior_rot_k, sym))
    dev_m = np.linalg.norm(pos - prior_pos_k, axis=-1)
    bad = untrusted_fits([f.ok for f in fits], [f.silhouette_iou for f in fits], dev_deg, dev_m, cfg)
    if bad:
        pos[bad], q[bad] = prior_pos_k[bad], prior_rot_k[bad]
        prov["replaced_by_prior"] = bad
    pos, q, snapped = rest_on_floor(pos, q, prior_pos_k, prior_rot_k, np.asarray(mesh.vertices))
    if snapped:
        prov["floor_snapped"] = snapped
    return pos, q, prov


def untrusted_fits(ok, silhouette_iou, deviation_deg, deviation_m, cfg: BuildConfig) -> list[int]:
    """Indices of the fitted milestones that take the prior's pose instead: the fit failed, its
    silhouette agrees with the image's object mask less than ``cfg.pose6d_min_silhouette_iou``, or
    it lies further than ``cfg.pose6d_max_deviation_deg`` / ``_m`` from the prior's intended pose."""
    return [
        i
        for i, (good, iou, deg, m) in enumerate(zip(ok, silhouette_iou, deviation_deg, deviation_m))
        if not good or iou < cfg.pose6d_min_silhouette_iou or deg > cfg.pose6d_max_deviation_deg or m > cfg.pose6d_max_deviation_m
    ]


FLOOR_REST_M = 0.03
"""A milestone's object rests on the floor when the prior puts its lowest point this close to it."""


def lowest_point_m(pos: np.ndarray, quat: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(K,) height in metres of the lowest vertex of the object at poses ``pos`` (K, 3), ``quat`` (K, 4)."""
    return pos[:, 2] + np.min(rot.rotate(quat[:, None], vertices[None])[..., 2], axis=1)


REST_TILT_MAX_DEG = 45.0
"""A fitted object resting on the floor that tilts up to this far off the prior's resting
orientation is turned back onto the prior's face; a larger tilt is read as another face."""


def rest_on_floor(
    pos: np.ndarray, quat: np.ndarray, prior_pos: np.ndarray, prior_quat: np.ndarray, vertices: np.ndarray
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Fitted object poses (K, 3), (K, 4) with the floor as a constraint the image cannot see.

    Where the prior rests the object on the floor (lowest point within :data:`FLOOR_REST_M`), the
    object lies on a face: of the fit's rotation away from the prior's, only the turn about the
    vertical is kept when the rest tilts less than :data:`REST_TILT_MAX_DEG` (more would balance it
    on an edge; "a man pushes a box" was fitted 42 deg off with 0.69 silhouette IoU, and the
    interpolated tilt lifted the box 6 cm off the floor between milestones), and its lowest point
    goes to the prior's height (clipped at 0). Elsewhere an object fitted below the floor is
    raised onto it. A monocular fit trades size against distance along the viewing ray, which left
    "a man picks up a box from the floor" starting 3-10 cm above it. Returns the positions, the
    rotations and the milestone indices changed."""
    prior = lowest_point_m(prior_pos, prior_quat, vertices)
    resting = prior < FLOOR_REST_M
    away = rot.multiply(quat, rot.conjugate(prior_quat))
    turn = rot.twist_about_z(away)
    flat = resting & (np.degrees(rot.angle_between(away, turn)) < REST_TILT_MAX_DEG)
    out_q = quat.copy()
    out_q[flat] = rot.normalize(rot.multiply(turn[flat], prior_quat[flat]))
    fitted = lowest_point_m(pos, out_q, vertices)
    target = np.where(resting, np.maximum(prior, 0.0), np.maximum(fitted, 0.0))
    lift = target - fitted
    moved = np.abs(lift) > 1e-9
    out = pos.copy()
    out[moved, 2] += lift[moved]
    changed = moved | (flat & (rot.angle_between(out_q, quat) > 1e-9))
    return out, out_q, [int(i) for i in np.flatnonzero(changed)]


def keep_above_floor(pos: np.ndarray, quat: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, int]:
    """Dense object positions (T, 3) with every frame's lowest vertex at or above the floor, and the
    number of frames raised. Between milestones the path follows the prior, whose object can dip
    into the floor (MopFloor's tilted head went 5 cm into it, and in simulation the floor pushed
    the pole 4-6 cm up through the hands from the first frame)."""
    low = lowest_point_m(pos, quat, vertices)
    out = pos.copy()
    below = low < 0.0
    out[below, 2] -= low[below]
    return out, int(below.sum())


HOLD_BLEND_FRAMES = 5
"""Frames over which the hands' IK correction blends in before a hold starts and out after it ends."""


def hold_weight(hold_s, num_frames: int, fps: float) -> np.ndarray:
    """(T,) weight of the hands' hold: 1 inside the prior's hold window ``hold_s`` ([start, end]
    seconds; None: the whole motion), ramping to 0 over :data:`HOLD_BLEND_FRAMES` outside it."""
    if hold_s is None:
        return np.ones(num_frames)
    t = np.arange(num_frames) / fps
    ramp_s = HOLD_BLEND_FRAMES / fps
    before = (float(hold_s[0]) - t) / ramp_s
    after = (t - float(hold_s[1])) / ramp_s
    return np.clip(1.0 - np.maximum(before, after), 0.0, 1.0)


STILL_TOLERANCE = 1e-6
"""An object whose pose moves less than this (metres, radians) from one frame to the next is still."""


def still_runs(pos: np.ndarray, quat: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``(first, last)`` of two or more frames over which the object pose (T, 3),
    (T, 4) stays still (:data:`STILL_TOLERANCE`)."""
    moves = (np.linalg.norm(np.diff(pos, axis=0), axis=-1) > STILL_TOLERANCE) | (rot.angle_between(quat[1:], quat[:-1]) > STILL_TOLERANCE)
    edges = np.flatnonzero(np.diff(np.r_[1, moves.astype(int), 1]))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2])]


def _object_path(frames: np.ndarray, pos_keys: np.ndarray, rot_keys: np.ndarray, prior: HOIMotion) -> tuple[np.ndarray, np.ndarray]:
    """Dense object poses: the motion prior's path corrected by the milestones' residuals (offsets by
    cubic spline, rotation residuals by slerp), as ``interpolate_human`` does for the body, so a
    thrown, kicked or pushed object follows its planned path between sparse milestones.

    Where the prior keeps the object still (:func:`still_runs`: a ball before the kick, a box on
    the floor before it is picked up, a chair sat on), it stays still: the residual of the run's
    first milestone holds from the run's first frame to its last (the other milestones in the run
    give way; the fits' few millimetres of jitter otherwise rolled a football 1-2 cm before the
    foot reached it). Every other milestone pose is reproduced exactly."""
    num = prior.num_frames
    d_pos = pos_keys - prior.object_pos[frames]
    d_rot = rot.multiply(rot.normalize(rot_keys), rot.conjugate(prior.object_rot[frames]))
    keys = dict(zip(frames.tolist(), zip(d_pos, d_rot)))
    held = []  # (first, last, residual) of the still runs that hold a milestone
    for first, last in still_runs(prior.object_pos, prior.object_rot):
        inside = [f for f in frames.tolist() if first <= f <= last]
        if inside:
            residual = keys[inside[0]]
            for f in inside:
                del keys[f]
            keys[first] = keys[last] = residual
            held.append((first, last, residual))
    at = np.array(sorted(keys))
    off = interpolate.spline_keys(at, np.stack([keys[f][0] for f in at]), num)
    turn = interpolate.slerp_keys(at, np.stack([keys[f][1] for f in at]), num)
    for first, last, (d_p, d_q) in held:
        off[first : last + 1], turn[first : last + 1] = d_p, d_q
    pos = prior.object_pos + off
    q = rot.normalize(rot.multiply(turn, prior.object_rot))
    moving = [i for i, f in enumerate(frames.tolist()) if not any(first <= f <= last for first, last, _ in held)]
    pos[frames[moving]], q[frames[moving]] = pos_keys[moving], rot.normalize(rot_keys[moving])
    return pos, q


def _hands_on_object(root, local, prior: HOIMotion, obj_pos, obj_rot, sides: tuple[int, ...], weight: np.ndarray) -> np.ndarray:
    """The reference's arms, solved by IK so each holding wrist keeps its pose relative to the object
    that it has in the motion prior (the primitive's grasp) while ``weight`` > 0: arms uplifted
    from small milestone renders are often centimetres off, and the object pose is what the 6-DoF
    stage observed."""
    from reference_builder import ik
    from zerohoi_env.skeleton import L_WRIST, R_WRIST

    inv = rot.conjugate(prior.object_rot)
    for side in sides:
        wrist = (L_WRIST, R_WRIST)[side]
        rel_pos = rot.rotate(inv, prior.joints[:, wrist] - prior.object_pos)
        rel_rot = rot.multiply(inv, prior.global_rot[:, wrist])
        chain = ik.LEFT_ARM if side == 0 else ik.RIGHT_ARM
        local = ik.hold_relative_to_object(root, local, chain, rel_pos, rel_rot, obj_pos, obj_rot, weight)
    return local


def _prompt_record(parsed: prompt.ParsedPrompt, motion_prov: dict) -> dict:
    """The parsed prompt for ``task.json``, its ``action_match`` naming the motion primitive the
    action was turned into (the similarity is the match's), so one record says what was chosen."""
    out = parsed.as_dict()
    if out.get("action_match") is not None and "primitive" in motion_prov:
        out["action_match"] = {**out["action_match"], "primitive": motion_prov["primitive"]}
    return out


def _checks(reference: HOIMotion, mesh) -> dict:
    import metrics

    out = {"FS": round(float(metrics.foot_sliding(reference.joints, reference.fps)), 4)}
    verts = reference.object_vertices(np.asarray(mesh.vertices))
    out["CP_percent"] = round(float(metrics.contact_percentage(reference.joints, verts)), 2)
    return out


def build(text: str, config: BuildConfig | None = None) -> BuildResult:
    """Build a TaskBundle from ``text``; writes it to ``config.out`` when given."""
    cfg = config or BuildConfig()
    if cfg.milestones < 2:
        raise BuildError(f"--milestones must be at least 2, got {cfg.milestones}")
    if cfg.object_mesh is not None and not Path(cfg.object_mesh).is_file():
        raise BuildError(f"--object {cfg.object_mesh}: no such file")
    st = _Stages(cfg.progress)
    try:
        with mesh_grasp.scope():  # issue 16: a mesh grasp registered by this build is removed after it
            return _build(text, cfg, st)
    finally:
        st.close()


def _build(text: str, cfg: BuildConfig, st: _Stages) -> BuildResult:
    source = _milestone_source(cfg)  # fails fast on a bad --images/--video/--keypoints
    parsed = st.run("prompt", prompt.parse_prompt, text, cfg.category, cfg.object_mesh)
    llm = {}
    if cfg.llm_url:
        llm = {
            "url": cfg.llm_url,
            "model": cfg.llm_model,
            "api_key_env": cfg.llm_key_env,
            "cache_dir": cfg.llm_cache or objects.cache_dir() / "llm",
        }
    labeller = contacts.make_labeller("llm" if cfg.llm_url else "rules", **llm)
    labels = st.run("contacts", labeller.labels, parsed)
    mesh, object_prov = st.run("object", _template, cfg, parsed)
    # issue 16: a user mesh whose category has no fitting template grasp gets one from the mesh
    labels, object_prov = mesh_grasp.apply(mesh, parsed, labels, object_prov, user_mesh=cfg.object_mesh is not None)
    prior_backend = (
        motion_prior.make_prior("file", path=cfg.motion_file, fmt=cfg.motion_format) if cfg.motion_file else motion_prior.make_prior()
    )
    duration = cfg.duration_s if cfg.duration_s is not None else parsed.duration_s
    prior_res = st.run("motion", prior_backend.generate, parsed, labels, mesh, duration, cfg.seed)
    prior = prior_res.motion
    frames = milestones2d.milestone_frames(prior.num_frames, cfg.milestones)
    ms = st.run("milestones", source.milestones, prior, mesh, frames)
    up, uplift_prov = st.run("pose_uplift", _uplift, ms, prior, frames, cfg)
    root_keys = prior.root_pos[frames]
    obj_pos_k, obj_rot_k, pose6d_prov = st.run(
        "pose6d", _pose6d, ms, mesh, root_keys, up.local_rot, labels, prior.object_pos[frames], prior.object_rot[frames], cfg
    )

    def dense():
        root, local = interpolate.interpolate_human(frames, root_keys, up.local_rot, prior.num_frames, prior=prior)
        lock = {}
        if cfg.foot_lock:
            local, lock = interpolate.lock_feet(root, local, prior.fps)
        pos, q = _object_path(frames, obj_pos_k, obj_rot_k, prior)
        pos, lifted = keep_above_floor(pos, q, np.asarray(mesh.vertices))
        hold = hold_weight(prior_res.provenance.get("hold_s"), prior.num_frames, prior.fps)
        sides = tuple(s for s, on in ((0, labels.left_hand), (1, labels.right_hand)) if on)
        local = _hands_on_object(root, local, prior, pos, q, sides, hold)
        ref = HOIMotion(
            fps=prior.fps,
            root_pos=root,
            local_rot=local,
            object_pos=pos,
            object_rot=rot.positive_w(q),
            object_mesh="object.obj",
            meta={"kind": "reference", "prompt": parsed.text, "seed": cfg.seed},
        )
        return ref, {
            "backend": "residual-slerp-spline" + ("+foot-lock" if cfg.foot_lock else ""),
            "object": "the prior's path with the milestones' residuals",
            "hands": f"arm IK keeps the prior's grasp of hands {list(sides)} in {int((hold > 0).sum())} frames" if sides else "none",
            "foot_lock": lock,
            "floor_lifted_frames": lifted,
        }

    reference, interp_prov = st.run("interpolation", dense)

    if cfg.finger_keys not in ("middle", "milestones"):
        raise ValueError(f"finger_keys: expected 'middle' or 'milestones', got {cfg.finger_keys!r}")
    holding = tuple(s for s, on in ((0, labels.left_hand), (1, labels.right_hand)) if on)
    held = hold_hands(
        reference,
        mesh,
        holding,
        clear=cfg.clear_hands,
        fingers=cfg.fingers,
        key_frames=frames if cfg.finger_keys == "milestones" else (),
        squeeze_depth_m=cfg.squeeze_depth_m,
        wrap_sides=power_sides(parsed.category, holding),
        stage=st.run,
    )
    reference = held.reference

    def export():
        hulls = objects.convex_decomposition(mesh, max_hulls=cfg.max_hulls)
        k = len(frames)
        span = max(int(frames[-1] - frames[0]), 1)
        milestones = HOIMotion(
            fps=prior.fps * (k - 1) / span,
            root_pos=root_keys,
            local_rot=up.local_rot,
            object_pos=obj_pos_k,
            object_rot=rot.positive_w(obj_rot_k),
            meta={"kind": "milestones"},
        )
        generated = cfg.images is not None or cfg.video is not None
        provenance = {
            "prompt": _prompt_record(parsed, prior_res.provenance),
            "contacts": {"backend": labels.backend, **labels.details},
            "object": object_prov,
            "motion": prior_res.provenance,
            "milestones": {
                "backend": source.name,
                "count": int(k),
                "frames": frames.tolist(),
                "image_size": int(ms[0].rgb.shape[1]),
                "camera": {
                    "focal_px": milestones2d.FOCAL_PX * ms[0].rgb.shape[1] / milestones2d.IMAGE_SIZE,
                    "root_depth_m": milestones2d.ROOT_DEPTH_M,
                    "height_m": milestones2d.CAMERA_HEIGHT_M,
                },
            },
            "pose_uplift": uplift_prov,
            "pose6d": pose6d_prov,
            "interpolation": interp_prov,
            "palms": held.palms,
            "fingers": held.fingers,
            "seed": int(cfg.seed),
            "note": "generator milestones: independent 2D observations" if generated else SELF_CONSISTENCY_NOTE,
        }
        checks = _checks(reference, mesh)
        provenance["checks"] = checks
        name = cfg.name or task_name_from(Path(cfg.out).name if cfg.out else parsed.text)
        bundle = TaskBundle(
            name=name,
            prompt=parsed.text,
            object_category=parsed.category,
            reference=reference,
            milestones=milestones,
            milestone_frames=frames,
            object_mesh=mesh,
            collision=hulls,
            contact=list(labels.contact),
            separate=list(labels.separate),
            hand_contact=labels.hand_contact,
            object_scale=1.0,
            symmetry=mesh.metadata.get("symmetry", {"type": "none"}),
            provenance=provenance,
            grip=held.grip,
            drive=held.drive,
            supports=tuple(Support.from_dict(d) for d in prior_res.provenance.get("supports", ())),
        )
        return bundle, checks

    bundle, checks = st.run("export", export)
    # issue 16: labels that say a hand holds the object need a reference in which it touches it
    hold = hold_weight(prior_res.provenance.get("hold_s"), reference.num_frames, reference.fps) >= 1.0
    contact_check = build_checks.hand_contact(reference, mesh, labels, allow=cfg.allow_no_contact, frames=hold)
    checks.update(contact_check)
    bundle.provenance["checks"].update(contact_check)
    path = None
    if cfg.out is not None:
        log = {
            "timings_s": st.timings,
            "host": platform.node(),
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "versions": _versions(),
            "config": cfg.as_dict(),
        }
        path = bundle.save(cfg.out, build_log=log)
    if cfg.preview is not None:
        outlines = [_object_outline(m, mesh, p, q) for m, p, q in zip(ms, obj_pos_k, obj_rot_k)]
        milestones2d.write_preview(cfg.preview, milestones2d.contact_sheet(ms, outlines))
    return BuildResult(bundle, path, dict(st.timings), checks, ms)


def _object_outline(m, mesh, pos, q) -> np.ndarray:
    from reference_builder.raster import RenderMesh, render

    verts = rot.rotate(q, np.asarray(mesh.vertices)) + pos
    return render([RenderMesh(vertices=verts, faces=np.asarray(mesh.faces), label=2, two_sided=False)], m.camera).mask(2)


def _versions() -> dict:
    import importlib.metadata as md

    out = {}
    for pkg in ("zerohoi", "numpy", "scipy", "torch", "trimesh", "opencv-contrib-python-headless", "coacd"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out
