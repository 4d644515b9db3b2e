"""Batched open-loop rollouts behind one small interface, so a GPU engine can replace MuJoCo's.

The tracker only ever asks: "from this state, under these per-physics-step controls, which states
and sensor values follow?" (:class:`RolloutEngine`). :class:`MujocoRolloutEngine` answers with
``mujoco.rollout`` (C++ thread pool, one ``MjData`` per thread); a MuJoCo Warp engine with the
same method would batch the candidates on a GPU (the v0 task model loads into ``mujoco_warp``
unchanged, see DESIGN.md).

:func:`tracking_model` compiles the task model with pose sensors added (frame position,
orientation and angular velocity of the 24 bodies and the object, and the humanoid's centre of
mass), because a rollout returns states and sensor values but not ``xpos``/``xquat``; sensors
do not change the dynamics, and they are evaluated where the env reads ``xpos``/``xquat``/``cvel``
(before the last substep's integration), so the cost sees exactly the env's quantities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import mujoco.rollout
import numpy as np

from zerohoi_env.sim.model import SimModel
from zerohoi_env.skeleton import BODY_NAMES, NUM_BODIES

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""What a rollout's initial and output states hold (time, qpos, qvel, act, ...)."""
NUM_ENTITIES = NUM_BODIES + 1  # 24 bodies then the object, the env kernel's convention


class RolloutEngine(Protocol):
    def rollout(
        self, initial_state: np.ndarray, controls: np.ndarray, warmstart: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (N, nstep, nstate) and sensor values (N, nstep, nsensordata) after each physics
        step, from ``initial_state`` (nstate,) ``STATE_SPEC`` under ``controls`` (N, nstep, nu);
        ``warmstart`` (nv,) is the solver's ``qacc_warmstart`` at the initial state."""
        ...


@dataclass(frozen=True)
class SensorLayout:
    """``sensordata`` offsets of the tracker's quantities in a :func:`tracking_model`."""

    object_force: int  # (24, 3) object force on each body, N (the env's contact sensors)
    floor_found: int  # (24,) floor contact flags
    pos: int  # (25, 3) entity frame positions, m
    quat: int  # (25, 4) wxyz
    angvel: int  # (25, 3) world angular velocity, rad/s
    com: int  # (3,) humanoid centre of mass, m

    def split(self, sensordata: np.ndarray) -> dict[str, np.ndarray]:
        """Views of (..., nsensordata) as named arrays with leading dims kept."""
        lead = sensordata.shape[:-1]

        def block(adr: int, *shape: int) -> np.ndarray:
            return sensordata[..., adr : adr + int(np.prod(shape))].reshape(*lead, *shape)

        return {
            "force": block(self.object_force, NUM_BODIES, 3),
            "floor": block(self.floor_found, NUM_BODIES),
            "pos": block(self.pos, NUM_ENTITIES, 3),
            "quat": block(self.quat, NUM_ENTITIES, 4),
            "angvel": block(self.angvel, NUM_ENTITIES, 3),
            "com": block(self.com, 3),
        }


def tracking_model(sim: SimModel) -> tuple[mujoco.MjModel, SensorLayout]:
    """The task model of ``sim`` plus pose sensors (appended, so the env's sensor offsets, body
    ids and qpos addresses stay valid)."""
    spec = mujoco.MjSpec.from_string(sim.xml, assets=sim.assets)
    names = list(BODY_NAMES) + ["object"]
    xbody = mujoco.mjtObj.mjOBJ_XBODY
    for kind, tag in (
        (mujoco.mjtSensor.mjSENS_FRAMEPOS, "pos"),
        (mujoco.mjtSensor.mjSENS_FRAMEQUAT, "quat"),
        (mujoco.mjtSensor.mjSENS_FRAMEANGVEL, "angvel"),
    ):
        for name in names:
            spec.add_sensor(name=f"track_{tag}_{name}", type=kind, objtype=xbody, objname=name)
    spec.add_sensor(name="track_com", type=mujoco.mjtSensor.mjSENS_SUBTREECOM, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=BODY_NAMES[0])
    model = spec.compile()
    adr = lambda name: int(model.sensor_adr[model.sensor(name).id])  # noqa: E731
    layout = SensorLayout(
        object_force=adr(f"object_on_{BODY_NAMES[0]}"),
        floor_found=adr(f"floor_{BODY_NAMES[0]}"),
        pos=adr(f"track_pos_{names[0]}"),
        quat=adr(f"track_quat_{names[0]}"),
        angvel=adr(f"track_angvel_{names[0]}"),
        com=adr("track_com"),
    )
    return model, layout


class MujocoRolloutEngine:
    """:class:`RolloutEngine` on ``mujoco.rollout`` with a persistent thread pool.

    Each trajectory is stepped by one thread from its own copy of the initial state, so the
    result does not depend on ``nthread`` or on scheduling (bit-identical across runs).
    """

    def __init__(self, model: mujoco.MjModel, nthread: int = 1):
        self.model = model
        self.nthread = int(nthread)
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread)
        self._datas = [mujoco.MjData(model) for _ in range(max(1, self.nthread))]

    def rollout(self, initial_state, controls, warmstart=None):
        controls = np.ascontiguousarray(controls, dtype=np.float64)
        num = controls.shape[0]
        init = np.ascontiguousarray(np.broadcast_to(initial_state, (num, initial_state.shape[-1])))
        warm = None if warmstart is None else np.ascontiguousarray(np.broadcast_to(warmstart, (num, self.model.nv)))
        return self._pool.rollout([self.model] * num, self._datas, init, controls, initial_warmstart=warm)

    def close(self) -> None:
        self._pool.close()
