"""Grip of the articulated hand: a welded wrist closes onto a 3 cm-radius, 0.3 kg cylinder across the
palm (reference_builder.finger_grasp) and PD-tracks either the contact pose or the squeeze targets
for 3 s in MuJoCo (the task model's physics settings). Prints the object's drift per case and ends
with one RESULT line (drift in millimetres)."""

from __future__ import annotations

import time

import numpy as np
import trimesh

from reference_builder.finger_grasp import close_hand
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.sim.hands import simulate_hold

WRIST_POS = np.array([0.0, 0.0, 1.0])
ORIENTATIONS = {"vertical": rot.from_axis_angle(np.array([0.0, -np.pi / 2, 0.0])), "horizontal": rot.identity()}


def cylinder(wrist_rot: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=32)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    transform = np.eye(4)
    transform[:3, :3] = rot.to_matrix(wrist_rot)
    transform[:3, 3] = WRIST_POS + rot.rotate(wrist_rot, np.array([-0.02, 0.075, -hands.PALM_FACE_DEPTH_M - 0.0305]))
    return mesh.apply_transform(transform)


def main() -> None:
    result = {}
    for name, wrist_rot in ORIENTATIONS.items():
        mesh = cylinder(wrist_rot)
        for depth_mm in (3, 6, 8):
            start = time.perf_counter()
            grasp = close_hand(mesh, WRIST_POS, wrist_rot, "L", squeeze_depth_m=depth_mm / 1000.0)
            build_s = time.perf_counter() - start
            for label, target in (("contact", grasp.angles), (f"squeeze{depth_mm}", grasp.squeeze_angles)):
                if label == "contact" and depth_mm != 6:
                    continue
                path = simulate_hold("L", WRIST_POS, wrist_rot, mesh, 0.3, grasp.angles, target, 3.0)
                drift_mm = 1000.0 * float(np.linalg.norm(path[-1] - path[0]))
                result[f"{name}_{label}_drift_mm"] = round(drift_mm, 2)
                print(
                    f"{name:10s} {label:9s} fingertips touching {int(grasp.in_contact.sum())}/5  "
                    f"closure {build_s:.2f} s  drift after 3 s {drift_mm:.2f} mm"
                )
    print("RESULT " + " ".join(f"{k}={v}" for k, v in result.items()))


if __name__ == "__main__":
    main()
