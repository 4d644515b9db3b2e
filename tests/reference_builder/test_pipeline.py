"""End to end: ``zerohoi build`` of one prompt (small K, small images), its bundle, byte identity
on a rebuild, the task commands, and one-line errors for bad inputs."""

import json

import numpy as np
import pytest
import trimesh

from reference_builder.pipeline import STAGES, BuildConfig, build
from zerohoi_env import cli
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import forward_kinematics
from zerohoi_env.tasks import TaskBundle

PROMPT = "a man is holding a volleyball in his right hand"
SMALL = ["--milestones", "3", "--image-size", "96", "--uplift-iterations", "60", "--max-edge", "0.04", "--pose6d", "gt", "--quiet"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("build")
    out = root / "a" / "Ball"
    rc = cli.main(["build", PROMPT, "--out", str(out), "--preview", str(root / "preview.png"), *SMALL])
    assert rc == 0
    return root, out


def test_bundle_loads_with_provenance_of_every_stage(built):
    root, out = built
    b = TaskBundle.load(out)
    assert b.name == "Ball" and b.object_category == "volleyball"
    assert b.reference.fps == 30.0 and b.reference.num_frames == 90 and len(b.milestone_frames) == 3
    assert b.hand_contact == {"left": False, "right": True} and "R_Wrist" in b.contact
    for stage in ("prompt", "contacts", "object", "motion", "milestones", "pose_uplift", "pose6d", "interpolation", "checks"):
        assert stage in b.provenance
    assert "self-consistency" in b.provenance["note"]
    assert b.provenance["pose6d"]["backend"].startswith("ground-truth")
    match = b.provenance["prompt"]["action_match"]  # what was chosen for the action, and how near
    assert match["action"] == "hold" and match["primitive"] == b.provenance["motion"]["primitive"] == "stand_hold"
    assert match["method"] == "lexicon" and match["similarity"] == 1.0
    log = json.loads((out / "build_log.json").read_text())
    assert set(log["timings_s"]) == set(STAGES)
    assert (root / "preview.png").stat().st_size > 0
    # The reference passes through the milestones (upper body; foot locking may touch the legs),
    # except the holding right arm, which IK puts back on the prior's grasp of the object.
    ref_j = b.reference.joints[b.milestone_frames]
    ms_j = forward_kinematics(b.milestones.root_pos, b.milestones.local_rot)[0]
    right_arm = [17, 19, 21, 23]
    rest = [i for i in range(12, 24) if i not in right_arm]
    assert np.abs(ref_j[:, rest] - ms_j[:, rest]).max() < 1e-6
    assert np.abs(ref_j[:, right_arm] - ms_j[:, right_arm]).max() < 0.1
    assert b.provenance["checks"]["hand_contact_share"]["right"] == 1.0
    assert np.abs(b.reference.object_pos[b.milestone_frames] - b.milestones.object_pos).max() < 1e-6
    assert b.provenance["checks"]["FS"] < 0.1  # a standing hold


def test_same_prompt_and_seed_give_a_byte_identical_bundle(built):
    root, out = built
    again = root / "b" / "Ball"
    build(
        PROMPT, BuildConfig(out=str(again), milestones=3, image_size=96, uplift_iterations=60, max_edge_m=0.04, pose6d="gt", progress=False)
    )
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file() and p.name != "build_log.json")
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file() and p.name != "build_log.json")
    for rel in files:
        assert (out / rel).read_bytes() == (again / rel).read_bytes(), rel


def test_tasks_list_and_show(built, capsys, monkeypatch):
    root, _ = built
    monkeypatch.setenv("ZEROHOI_TASK_PATH", str(root / "a"))
    assert cli.main(["tasks", "list", "--names"]) == 0
    names = capsys.readouterr().out.split()
    assert "Ball" in names and "BoxHold" in names
    assert cli.main(["tasks", "list"]) == 0
    listing = capsys.readouterr().out
    assert PROMPT in listing and "90 fr" in listing
    assert cli.main(["tasks", "show", "Ball"]) == 0
    shown = capsys.readouterr().out
    assert "R_Wrist" in shown and "provenance" in shown and "pose_uplift" in shown


@pytest.mark.parametrize(
    "args, message",
    [
        (["   "], "prompt is empty"),
        (["a man rides a unicycle"], "known categories"),
        (["a man holds a box", "--object", "MISSING.obj"], "no such file"),
        (["a man holds a box", "--object", "GARBAGE.obj"], "GARBAGE.obj"),
        (["a man holds a box", "--images", "EMPTY"], "no images"),
    ],
)
def test_bad_inputs_give_one_line_errors(tmp_path, capsys, args, message):
    (tmp_path / "GARBAGE.obj").write_text("v 0 0 0\nf 1 1 1\nthis is not a mesh\n")
    (tmp_path / "EMPTY").mkdir()
    args = [str(tmp_path / a) if a in ("MISSING.obj", "GARBAGE.obj", "EMPTY") else a for a in args]
    rc = cli.main(["build", *args, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_user_mesh_is_scaled_to_the_category(tmp_path):
    mesh_path = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2, radius=3.0).export(mesh_path)
    res = build(
        PROMPT,
        BuildConfig(
            object_mesh=str(mesh_path), milestones=2, image_size=64, uplift_iterations=5, max_edge_m=0.05, pose6d="gt", progress=False
        ),
    )
    assert max(res.bundle.object_mesh.extents) == pytest.approx(0.21, abs=0.005)
    assert res.bundle.provenance["object"]["backend"] == "mesh-file"


def test_user_mesh_texture_travels_into_the_bundle(tmp_path):
    from tests.reference_builder import texture_helpers as th
    from zerohoi_env import objects

    cfg = BuildConfig(
        object_mesh=str(th.write_textured_cube(tmp_path / "src")),
        milestones=2,
        image_size=64,
        uplift_iterations=5,
        max_edge_m=0.05,
        pose6d="gt",
        progress=False,
    )
    res = build("a person holds a box", cfg)
    loaded = TaskBundle.load(res.bundle.save(tmp_path / "Cube"))
    assert (tmp_path / "Cube" / "texture.png").is_file()
    np.testing.assert_array_equal(objects.mesh_texture(loaded.object_mesh).image, th.atlas())


def test_hold_weight_is_one_in_the_window_and_ramps_outside_it():
    from reference_builder.pipeline import HOLD_BLEND_FRAMES, hold_weight

    w = hold_weight([1.0, 2.0], 90, 30.0)
    assert np.all(w[30:61] == 1.0) and np.all(w[: 30 - HOLD_BLEND_FRAMES] == 0.0) and np.all(w[61 + HOLD_BLEND_FRAMES :] == 0.0)
    assert w[27] == pytest.approx(1.0 - 3 / HOLD_BLEND_FRAMES) and w[63] == pytest.approx(1.0 - 3 / HOLD_BLEND_FRAMES)
    assert np.all(hold_weight(None, 10, 30.0) == 1.0)


SMALL_CFG = dict(milestones=3, image_size=96, uplift_iterations=40, max_edge_m=0.04, pose6d="gt", progress=False, fingers=False)


def test_floor_pick_up_builds_a_crouch_with_the_hands_on_the_box():
    b = build("a man picks up a box from the floor", BuildConfig(**SMALL_CFG)).bundle
    ref = b.reference
    low = ref.object_vertices(np.asarray(b.object_mesh.vertices))[:, :, 2].min(axis=1)
    assert abs(low[0]) <= 0.03 and low[-1] - low[0] >= 0.5
    assert ref.root_pos[:, 2].min() <= ref.root_pos[0, 2] - 0.25
    assert b.provenance["motion"]["primitive"] == "lift_from_floor" and b.provenance["motion"]["hold_s"][0] > 0
    assert min(b.provenance["checks"]["hand_contact_share"].values()) >= 0.9  # over the held frames


def test_thrown_ball_leaves_the_hands_of_the_reference():
    from metrics.cp import hand_vertex_distance

    b = build("a man throws a ball", BuildConfig(**SMALL_CFG)).bundle
    ref = b.reference
    verts = ref.object_vertices(np.asarray(b.object_mesh.vertices))
    d = hand_vertex_distance(ref.joints, verts)
    release = int(round(b.provenance["motion"]["hold_s"][1] * 30.0))
    assert (d[:release] < 0.05).all() and d[-1].min() > 1.0
    assert ref.object_pos[-1, 0] - ref.object_pos[0, 0] > 2.0


def test_rest_on_floor_rests_floor_objects_on_it_and_lifts_those_below_it():
    from reference_builder.pipeline import rest_on_floor

    # A 0.2 m cube (half-height 0.1 m), identity rotation: its lowest point is z - 0.1.
    verts = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    prior = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])  # on the floor, held, held
    fitted = np.array([[0.3, 0.2, 0.18], [0.0, 0.0, 0.05], [0.1, 0.0, 0.9]])  # 8 cm up, 5 cm under, fine
    out, q, snapped = rest_on_floor(fitted, quat, prior, quat, verts)
    # By hand: the resting one comes down to z = 0.1 (x, y kept), the sunken one up to 0.1, the third stays.
    np.testing.assert_allclose(out, [[0.3, 0.2, 0.1], [0.0, 0.0, 0.1], [0.1, 0.0, 0.9]], atol=1e-12)
    np.testing.assert_allclose(q, quat, atol=1e-12)
    assert snapped == [0, 1]


def test_rest_on_floor_keeps_a_resting_fits_turn_but_not_its_tilt():
    from reference_builder.pipeline import rest_on_floor

    verts = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])
    yaw30 = rot.from_axis_angle(np.array([0.0, 0.0, np.radians(30.0)]))
    tilt20 = rot.from_axis_angle(np.array([np.radians(20.0), 0.0, 0.0]))
    tilt60 = rot.from_axis_angle(np.array([np.radians(60.0), 0.0, 0.0]))
    prior_q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    prior_p = np.array([[0.0, 0.0, 0.1]] * 3)  # resting on its bottom face
    # turned 30 deg then tilted 20 deg; tilted 60 deg (another face, nearly); held high above the floor
    fit_q = np.stack([rot.multiply(tilt20, yaw30), tilt60, yaw30])
    fit_p = np.array([[0.0, 0.0, 0.25], [0.0, 0.0, 0.25], [0.0, 0.0, 0.25]])
    out, q, changed = rest_on_floor(fit_p, fit_q, prior_p, prior_q, verts)
    # The tilt about x goes, the 30 deg turn about z stays: the cube lies flat, its bottom at z = 0.
    assert np.degrees(rot.angle_between(q[0], yaw30)) < 1e-6
    np.testing.assert_allclose(out[0], [0.0, 0.0, 0.1], atol=1e-12)
    # Past 45 deg the fit's own rotation stays; its lowest corner (0.1 cos 60 + 0.1 sin 60 below the centre) goes to 0.
    np.testing.assert_allclose(q[1], tilt60, atol=1e-12)
    np.testing.assert_allclose(out[1, 2], 0.1 * (np.cos(np.radians(60)) + np.sin(np.radians(60))), atol=1e-12)
    np.testing.assert_allclose(q[2], yaw30, atol=1e-12)
    assert changed == [0, 1, 2]


def test_keep_above_floor_lifts_only_the_frames_that_dip_into_it():
    from reference_builder.pipeline import keep_above_floor

    # A 0.2 m cube tilted 45 deg about x: its lowest edge is 0.1 * sqrt(2) below its centre.
    verts = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])
    tilt = [np.cos(np.pi / 8), np.sin(np.pi / 8), 0.0, 0.0]
    quat = np.array([tilt, tilt, [1.0, 0.0, 0.0, 0.0]])
    pos = np.array([[0.5, 0.1, 0.1], [0.0, 0.0, 0.3], [0.2, 0.0, 0.05]])  # 4.1 cm under, above, 5 cm under
    out, lifted = keep_above_floor(pos, quat, verts)
    np.testing.assert_allclose(out, [[0.5, 0.1, 0.1 * np.sqrt(2)], [0.0, 0.0, 0.3], [0.2, 0.0, 0.1]], atol=1e-12)
    assert lifted == 2


def test_still_runs_by_hand():
    from reference_builder.pipeline import still_runs

    x = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.2, 0.3, 0.3, 0.3])
    pos = np.stack([x, np.zeros(9), np.zeros(9)], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (9, 1))
    quat[8] = rot.from_axis_angle(np.array([0.0, 0.0, 0.01]))  # the last frame turns
    # still 0-2, moves to 3 and 4, still 4-5, moves to 6, still 6-7, turns at 8
    assert still_runs(pos, quat) == [(0, 2), (4, 5), (6, 7)]


def test_an_object_the_prior_keeps_still_stays_still_and_other_milestones_are_kept():
    from reference_builder.pipeline import _object_path
    from zerohoi_env.motion import HOIMotion

    num = 91
    x = np.where(np.arange(num) < 60, 0.0, 0.02 * (np.arange(num) - 59))  # still until frame 59, then rolls
    prior_pos = np.stack([x, np.zeros(num), np.full(num, 0.1)], axis=1)
    prior = HOIMotion(
        fps=30.0,
        root_pos=np.zeros((num, 3)),
        local_rot=rot.identity((num, 24)),
        object_pos=prior_pos,
        object_rot=rot.identity((num,)),
    )
    frames = np.array([0, 30, 90])
    fitted = prior_pos[frames] + np.array([[0.01, 0.0, 0.0], [0.03, 0.0, 0.0], [0.0, 0.02, 0.0]])
    pos, q = _object_path(frames, fitted, rot.identity((3,)), prior)
    # By hand: frames 0-59 keep frame 0's 1 cm residual (frame 30's 3 cm gives way); frame 90 is exact;
    # from 59 on the residual leaves (0.01, 0, 0) without a jump (the prior rolls 2 cm a frame).
    np.testing.assert_allclose(pos[:60], prior_pos[:60] + [0.01, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(pos[90], fitted[2])
    assert np.linalg.norm(pos[60] - prior_pos[60] - [0.01, 0.0, 0.0]) < 0.002
    assert rot.angle_between(q, rot.identity((num,))).max() < 1e-12


def test_a_fit_is_untrusted_when_it_failed_disagrees_with_the_image_or_strays_from_the_prior():
    from reference_builder.pipeline import untrusted_fits

    cfg = BuildConfig()
    ok = [True, False, True, True, True, True]
    iou = [0.95, 0.95, 0.849, 0.85, 0.95, 0.95]  # milestone 2 just under the threshold, 3 on it
    deg = [1.0, 1.0, 1.0, 1.0, 45.1, 1.0]
    dev_m = [0.01, 0.01, 0.01, 0.01, 0.01, 0.151]
    assert untrusted_fits(ok, iou, deg, dev_m, cfg) == [1, 2, 4, 5]
    assert untrusted_fits(ok, iou, deg, dev_m, BuildConfig(pose6d_min_silhouette_iou=0.0)) == [1, 4, 5]


def test_the_suites_untrusted_fits_are_the_flag_mop_and_umbrella_milestones_with_poor_silhouettes():
    # The shipped bundles record each fitted milestone's silhouette IoU and its error against the
    # rendered truth: every milestone under the IoU threshold is one of the thin objects', and every
    # milestone kept is within 5 degrees of the truth (the flag's kept ones were 14-15 cm off).
    from reference_builder.pipeline import untrusted_fits
    from reference_builder.suite import SUITE

    cfg = BuildConfig()
    for name in SUITE:
        p = TaskBundle.load(name).provenance["pose6d"]
        if p["backend"] != "fit":
            continue
        n = len(p["ok"])
        kept = set(range(n)) - set(p.get("replaced_by_prior", []))
        assert all(p["silhouette_iou"][i] >= cfg.pose6d_min_silhouette_iou for i in kept), name
        assert all(p["error_vs_render_deg"][i] <= 5.0 for i in kept), (name, p["error_vs_render_deg"])
        low = untrusted_fits([True] * n, p["silhouette_iou"], [0.0] * n, [0.0] * n, cfg)
        assert not low or name in ("FlagWave", "MopFloor", "UmbrellaWalk"), name
