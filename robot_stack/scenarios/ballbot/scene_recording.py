"""The 3D scene of a ballbot recording, from its own MuJoCo model (built from
configs/scenes/ballbot.toml by sim_bridge.scenes), logged by the recorder from the display
frames of display_nodes.py, off every control loop.

Entity paths (world frame, z up, m; timelines sim_time and wall_time):

    /scene/ground                   the floor (static)
    /scene/robot/truth/<body>       each body's pose (ball, base, arm links) from the plant's state
    /scene/robot/truth/<body>/<geom>    its geoms (static)
    /plans/mpc/ball                 the MPC's planned ball path on the floor, every MPC tick
    /plans/mpc/ee                   the end-effector path of the planned states, every MPC tick
"""

from __future__ import annotations

import mujoco
import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.node import load_node_class
from robot_stack.runtime.telemetry import DisplayFrame
from robot_stack.scenarios.mujoco_geoms import log_geom, xyzw


class BallbotScene:
    """The scene logger of a ballbot node set (see robot_stack.runtime.recording)."""

    def __init__(self, spec: dict) -> None:
        from robot_stack.scenarios.ballbot.nodes import BallbotMpcNode
        from sim_bridge.ballbot_plant_node import BallbotPlantNode

        self.roles: dict[str, str] = {}
        plant_spec = None
        for ns in spec["nodes"]:
            cls = load_node_class(ns["class_path"])
            if issubclass(cls, BallbotPlantNode):
                self.roles[ns["name"]], plant_spec = "plant", ns
            elif issubclass(cls, BallbotMpcNode):
                self.roles[ns["name"]] = "mpc"
        node = load_node_class(plant_spec["class_path"])(Config.from_dict(plant_spec["params"]),
                                                         np.random.default_rng(0), plant_spec["rate_hz"])
        self.model, self.map = node.plant.model, node.plant.map
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.bodies = [b for b in range(1, m.nbody) if np.any(m.geom_bodyid == b)]
        self.names = [m.body(b).name for b in self.bodies]
        self.ee_site = m.site("end_effector").id
        self.last_qpos = m.qpos0.copy()
        self.frames: dict[str, list[DisplayFrame]] = {"plant": [], "mpc": []}

    def blueprint(self):
        import rerun.blueprint as rrb

        return rrb.Blueprint(rrb.Horizontal(
            rrb.Spatial3DView(name="ballbot", origin="/", contents=["/scene/**", "/plans/**"]),
            rrb.TimeSeriesView(name="compute [ms]", origin="/", contents=[f"/nodes/{n}/timing/compute_ms"
                                                                         for n in self.roles]),
            column_shares=[3, 2]), rrb.TimePanel(timeline="sim_time"))

    def log_static(self, rec) -> None:
        import rerun as rr

        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("/scene/ground", rr.Boxes3D(half_sizes=[[2.5, 2.5, 0.001]], centers=[[0.0, 0.0, -0.001]],
                                             colors=[[90, 90, 90, 255]], fill_mode="solid"), static=True)
        m = self.model
        for b, name in zip(self.bodies, self.names):
            for g in np.flatnonzero(m.geom_bodyid == b):
                log_geom(rec, f"/scene/robot/truth/{name}/{m.geom(g).name or f'geom_{g}'}", m, int(g))
        rec.log("/plans/mpc/ball", rr.LineStrips3D.from_fields(colors=[[30, 160, 255, 255]], radii=0.006), static=True)
        rec.log("/plans/mpc/ee", rr.LineStrips3D.from_fields(colors=[[255, 60, 200, 255]], radii=0.006), static=True)

    def add(self, node: str, frames: list[DisplayFrame]) -> None:
        role = self.roles.get(node)
        if role is not None:
            self.frames[role].extend(frames)

    @staticmethod
    def _times(frames: list[DisplayFrame]) -> list:
        import rerun as rr

        return [rr.TimeColumn("sim_time", duration=np.array([f.t_s for f in frames])),
                rr.TimeColumn("wall_time", duration=np.array([max(f.wall_s, 0.0) for f in frames]))]

    def flush(self, rec) -> None:
        import rerun as rr

        frames, self.frames = self.frames, {"plant": [], "mpc": []}
        m, d = self.model, self.data
        if frames["plant"]:
            pos, quat = [], []
            for f in frames["plant"]:
                d.qpos[:] = f.fields["qpos"]
                mujoco.mj_kinematics(m, d)
                pos.append(d.xpos[self.bodies].copy())
                quat.append(xyzw(d.xquat[self.bodies]))
            self.last_qpos = frames["plant"][-1].fields["qpos"].copy()
            pos, quat = np.stack(pos), np.stack(quat)
            times = self._times(frames["plant"])
            for j, name in enumerate(self.names):
                rec.send_columns(f"/scene/robot/truth/{name}", indexes=times,
                                 columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat[:, j]))
        if frames["mpc"]:
            balls, ees = [], []
            nq = self.map.nq
            for f in frames["mpc"]:
                x = f.fields["plan_x"]
                path = np.empty((x.shape[0], 3))
                for i, row in enumerate(x):
                    d.qpos[:] = self.last_qpos
                    self.map.write_mj(row[:nq], None, d.qpos, np.zeros(m.nv))
                    mujoco.mj_kinematics(m, d)
                    path[i] = d.site_xpos[self.ee_site]
                ees.append(path)
                balls.append(np.column_stack([x[:, 0:2], np.zeros(x.shape[0])]))
            times = self._times(frames["mpc"])
            rec.send_columns("/plans/mpc/ball", indexes=times, columns=rr.LineStrips3D.columns(strips=balls))
            rec.send_columns("/plans/mpc/ee", indexes=times, columns=rr.LineStrips3D.columns(strips=ees))
