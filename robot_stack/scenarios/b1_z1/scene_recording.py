"""The 3D scene of a B1 + Z1 manipulation recording, logged by the recorder from the nodes'
display frames (display_nodes.py), off every control loop.

Entity paths (world frame, z up, m; timelines sim_time and wall_time):

    /scene/ground                              the floor (static)
    /scene/robot/truth/<link>                  each URDF link's pose from the plant's state
    /scene/robot/truth/<link>/visual_<i>       its meshes (example-robot-data's, converted to GLB
                                               by robot_stack.models.visual_meshes) or, if a mesh
                                               cannot be converted, the link's collision primitives
    /scene/robot/estimate/<link>[/visual_<i>]  the same from the estimator's state (orange, translucent)
    /scene/objects/<body>                      the object's bodies (door, door_box; the load) posed
                                               from the plant's state
    /scene/objects/<body>/<geom>               their geoms (door panel, handle bar; the load sphere)
    /scene/objects/<body>/<joint>              a hinge joint's axis
    /scene/objects/<body>/<joint>/angle_rad    its angle (the door's: the plant's hinge angle, float64)
    /scene/forces/feet                         the ground's contact force on each foot (arrows)
    /scene/forces/ee                           the grasp's force on the object at the tool point
    /scene/contacts/feet                       the feet, green when in contact, red otherwise
    /scene/contacts/<foot>                     1 = in contact (scalar)
    /plans/mpc/base                            the MPC's planned base path over its horizon, every MPC tick
    /plans/mpc/object                          the planned object path (the door handle's arc from
                                               the planned door angle; the load's centre)
    /plans/wbc/base_target, /plans/wbc/ee_target   the WBC's task targets (points)
    /plans/wbc/foot_forces                     the contact forces the WBC is asked for, at the feet
    /learning/k/k_<i>                          K per component, every MPC tick
    /learning/error/{measured, predicted, upper_2std, lower_2std}
                                               the error y against e(z; K) +- 2 std of the adapter's
                                               covariance of K
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np

from robot_stack.config import Config
from robot_stack.models.b1_z1_description import example_robot_data_dir, robot_config
from robot_stack.models.visual_meshes import Geometry, converted_mesh, urdf_geometry
from robot_stack.runtime.node import load_node_class
from robot_stack.runtime.telemetry import DisplayFrame
from robot_stack.scenarios.mujoco_geoms import log_geom
from robot_stack.scenarios.mujoco_geoms import rgba8 as _rgba8
from robot_stack.scenarios.mujoco_geoms import xyzw as _xyzw

TRUTH_RGBA = (0.72, 0.72, 0.75, 1.0)
ESTIMATE_RGBA = (1.0, 0.55, 0.1, 0.45)
FOOT_FORCE_M_PER_N = 0.002      # arrow length per newton
EE_FORCE_M_PER_N = 0.01
FOOT_NAMES = ("FR", "FL", "RR", "RL")


def _rotation_xyzw(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).reshape(-1))
    return _xyzw(q)


class ManipulationScene:
    """The scene logger of a B1 + Z1 manipulation node set (see robot_stack.runtime.recording)."""

    def __init__(self, spec: dict) -> None:
        from robot_stack.scenarios.b1_z1.nodes import (
            ManipulationEstimatorNode,
            ManipulationMpcNode,
            ManipulationPlantNode,
            ManipulationWbcNode,
        )

        roles = {}
        for ns in spec["nodes"]:
            cls = load_node_class(ns["class_path"])
            for role, base in (("plant", ManipulationPlantNode), ("estimator", ManipulationEstimatorNode),
                               ("mpc", ManipulationMpcNode), ("wbc", ManipulationWbcNode)):
                if issubclass(cls, base):
                    roles[ns["name"]] = role
                    if role == "plant":
                        plant_spec = ns
        self.roles = roles
        self.node_names = [ns["name"] for ns in spec["nodes"]]
        # The plant as the node builds it: the same scene (object, its posture overrides) and model.
        node = load_node_class(plant_spec["class_path"])(Config.from_dict(plant_spec["params"]),
                                                         np.random.default_rng(0), plant_spec["rate_hz"])
        self.plant_name = plant_spec["name"]
        self.n_object_q = int(node.step(0.0, {})["sensors"]["object_q"].size)
        self.model = node.plant.model
        self.map = node.plant.map
        self.data = mujoco.MjData(self.model)
        self.scratch = mujoco.MjData(self.model)
        robots = example_robot_data_dir()
        urdf = robots / robot_config("b1_z1").string("urdf")
        self.visuals = urdf_geometry(urdf, robots, "visual")
        self.collisions = urdf_geometry(urdf, robots, "collision")
        m = self.model
        names = [m.body(i).name for i in range(m.nbody)]
        self.links = [link for link in self.visuals if link in names]
        self.link_ids = np.array([names.index(link) for link in self.links])
        robot = set(self.visuals)
        self.object_bodies = [i for i in range(1, m.nbody) if names[i] not in robot and np.any(m.geom_bodyid == i)]
        hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                  and m.jnt_bodyid[j] in self.object_bodies]
        self.object_hinge = hinges[0] if hinges else None
        self.hinges = [(f"/scene/objects/{m.body(m.jnt_bodyid[j]).name}/{m.joint(j).name}/angle_rad",
                        int(m.jnt_qposadr[j])) for j in hinges]
        sites = [s for s in range(m.nsite) if m.site_bodyid[s] in self.object_bodies]
        self.object_site = sites[0] if sites else None
        self.frames: dict[str, list[DisplayFrame]] = defaultdict(list)
        self.last_truth_qpos = m.qpos0.copy()
        self.recent_truth: list[DisplayFrame] = []   # the previous flush's plant frames (feet for the WBC's forces)
        self.mesh_fallbacks: list[str] = []   # links drawn with their collision primitives

    # -- static ---------------------------------------------------------------------------
    def blueprint(self):
        from robot_stack.scenarios.b1_z1.scene_blueprint import manipulation_blueprint

        mpc = next((n for n, r in self.roles.items() if r == "mpc"), "mpc")
        return manipulation_blueprint(self.plant_name, mpc, self.node_names, self.n_object_q)

    def log_static(self, rec) -> None:
        import rerun as rr

        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("/scene/ground", rr.Boxes3D(half_sizes=[[2.5, 2.5, 0.001]], centers=[[0.0, 0.0, -0.001]],
                                             colors=[[90, 90, 90, 255]], fill_mode="solid"), static=True)
        blobs: dict[Path, bytes] = {}
        for copy, rgba in (("truth", TRUTH_RGBA), ("estimate", ESTIMATE_RGBA)):
            for link in self.links:
                self._log_link(rec, f"/scene/robot/{copy}/{link}", link, _rgba8(rgba), blobs)
        m = self.model
        for b in self.object_bodies:
            base = f"/scene/objects/{m.body(b).name}"
            for g in np.flatnonzero(m.geom_bodyid == b):
                log_geom(rec, f"{base}/{m.geom(g).name or f'geom_{g}'}", m, int(g))
            for j in np.flatnonzero(m.jnt_bodyid == b):
                if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                    axis, pos = m.jnt_axis[j], m.jnt_pos[j]
                    ends = np.array([pos - 0.1 * axis, pos + 2.2 * axis])
                    if ends[:, 2].min() < 0.0:
                        ends = np.array([pos + 0.1 * axis, pos - 2.2 * axis])
                    rec.log(f"{base}/{m.joint(j).name}", rr.LineStrips3D([ends], radii=0.01,
                                                                              colors=[[40, 40, 200, 255]]), static=True)
        rec.log("/plans/mpc/base", rr.LineStrips3D.from_fields(colors=[[30, 160, 255, 255]], radii=0.006), static=True)
        rec.log("/plans/mpc/object", rr.LineStrips3D.from_fields(colors=[[255, 60, 200, 255]], radii=0.006),
                static=True)
        rec.log("/plans/wbc/base_target", rr.Points3D.from_fields(colors=[[30, 160, 255, 255]], radii=0.02), static=True)
        rec.log("/plans/wbc/ee_target", rr.Points3D.from_fields(colors=[[255, 60, 200, 255]], radii=0.02), static=True)
        rec.log("/plans/wbc/foot_forces", rr.Arrows3D.from_fields(colors=[[30, 160, 255, 160]], radii=0.006),
                static=True)
        rec.log("/scene/forces/feet", rr.Arrows3D.from_fields(colors=[[230, 40, 40, 255]], radii=0.01), static=True)
        rec.log("/scene/forces/ee", rr.Arrows3D.from_fields(colors=[[250, 200, 0, 255]], radii=0.01), static=True)
        for name, rgb in (("measured", [200, 60, 60]), ("predicted", [30, 120, 220]), ("upper_2std", [140, 170, 220]),
                          ("lower_2std", [140, 170, 220])):
            rec.log(f"/learning/error/{name}", rr.SeriesLines(colors=[rgb], names=[name]), static=True)

    def _log_link(self, rec, path: str, link: str, rgba: list[int], blobs: dict[Path, bytes]) -> None:
        import rerun as rr

        items: list[Geometry] = []
        for geom in self.visuals[link]:
            if geom.kind != "mesh":
                items.append(geom)
                continue
            try:
                glb = converted_mesh(geom.mesh)
                if glb not in blobs:
                    blobs[glb] = glb.read_bytes()
            except Exception:  # noqa: BLE001 (any failure to read or convert: the primitives instead)
                if link not in self.mesh_fallbacks:
                    self.mesh_fallbacks.append(link)
                items += [c for c in self.collisions.get(link, []) if c.kind != "mesh"]
                continue
            items.append(Geometry("mesh", geom.translation, geom.rotation, mesh=glb, scale=geom.scale))
        for i, geom in enumerate(items):
            p = f"{path}/visual_{i}"
            rec.log(p, rr.Transform3D(translation=geom.translation, quaternion=_rotation_xyzw(geom.rotation),
                                      scale=geom.scale if geom.kind == "mesh" else None), static=True)
            if geom.kind == "mesh":
                rec.log(p, rr.Asset3D(contents=blobs[geom.mesh], media_type="model/gltf-binary", albedo_factor=rgba),
                        static=True)
            elif geom.kind == "box":
                rec.log(p, rr.Boxes3D(half_sizes=[geom.size / 2], colors=[rgba], fill_mode="solid"), static=True)
            elif geom.kind == "cylinder":
                rec.log(p, rr.Cylinders3D(lengths=[geom.length], radii=[geom.radius], colors=[rgba],
                                          fill_mode="solid"), static=True)
            elif geom.kind == "sphere":
                rec.log(p, rr.Ellipsoids3D(half_sizes=[[geom.radius] * 3], colors=[rgba], fill_mode="solid"),
                        static=True)

    # -- frames ---------------------------------------------------------------------------
    def add(self, node: str, frames: list[DisplayFrame]) -> None:
        role = self.roles.get(node)
        if role is not None:
            self.frames[role].extend(frames)

    def flush(self, rec) -> None:
        frames, self.frames = self.frames, defaultdict(list)
        truth = frames.get("plant", [])
        if truth:
            self._log_truth(rec, truth)
            self.recent_truth = truth
        if frames.get("estimator"):
            self._log_estimate(rec, frames["estimator"])
        if frames.get("mpc"):
            self._log_plans(rec, frames["mpc"])
        if frames.get("wbc"):
            self._log_wbc(rec, frames["wbc"], truth)

    @staticmethod
    def _times(frames: list[DisplayFrame], mask: np.ndarray | None = None) -> list:
        import rerun as rr

        t = np.array([f.t_s for f in frames])
        wall = np.array([max(f.wall_s, 0.0) for f in frames])
        if mask is not None:
            t, wall = t[mask], wall[mask]
        return [rr.TimeColumn("sim_time", duration=t), rr.TimeColumn("wall_time", duration=wall)]

    def _poses(self, qpos: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        return d.xpos[ids].copy(), _xyzw(d.xquat[ids])

    def _send_poses(self, rec, base: str, names: list[str], qpos: list[np.ndarray], ids: np.ndarray,
                    times: list) -> None:
        import rerun as rr

        poses = [self._poses(q, ids) for q in qpos]
        pos = np.stack([p for p, _ in poses])      # (n_frames, n_bodies, 3)
        quat = np.stack([q for _, q in poses])
        for j, name in enumerate(names):
            rec.send_columns(f"{base}/{name}", indexes=times,
                             columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat[:, j]))

    def _log_truth(self, rec, frames: list[DisplayFrame]) -> None:
        import rerun as rr

        times = self._times(frames)
        qpos = [f.fields["qpos"] for f in frames]
        self.last_truth_qpos = qpos[-1].copy()
        self._send_poses(rec, "/scene/robot/truth", self.links, qpos, self.link_ids, times)
        m = self.model
        if self.object_bodies:
            self._send_poses(rec, "/scene/objects", [m.body(b).name for b in self.object_bodies], qpos,
                             np.array(self.object_bodies), times)
        for path, adr in self.hinges:
            rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=np.array([q[adr] for q in qpos])))
        n = len(frames)
        feet = np.concatenate([f.fields["foot_pos"] for f in frames])
        force = np.concatenate([f.fields["foot_force"] for f in frames])
        contact = np.concatenate([f.fields["foot_contact"] for f in frames]) > 0.5
        rec.send_columns("/scene/forces/feet", indexes=times,
                         columns=rr.Arrows3D.columns(origins=feet, vectors=FOOT_FORCE_M_PER_N * force).partition([4] * n))
        colors = np.where(contact[:, None], [[40, 200, 40, 255]], [[220, 40, 40, 255]]).astype(np.uint8)
        rec.send_columns("/scene/contacts/feet", indexes=times,
                         columns=rr.Points3D.columns(positions=feet, colors=colors, radii=np.full(4 * n, 0.045))
                         .partition([4] * n))
        for i, name in enumerate(FOOT_NAMES):
            rec.send_columns(f"/scene/contacts/{name}", indexes=times,
                             columns=rr.Scalars.columns(scalars=contact.reshape(n, 4)[:, i].astype(float)))
        ee = np.stack([f.fields["ee_pos"] for f in frames])
        ee_force = np.stack([f.fields["ee_force"] for f in frames])
        rec.send_columns("/scene/forces/ee", indexes=times,
                         columns=rr.Arrows3D.columns(origins=ee, vectors=EE_FORCE_M_PER_N * ee_force).partition([1] * n))

    def _log_estimate(self, rec, frames: list[DisplayFrame]) -> None:
        qpos = []
        for f in frames:
            q = self.last_truth_qpos.copy()
            self.map.write_mj(f.fields["q"], None, q, np.zeros(self.model.nv))
            qpos.append(q)
        self._send_poses(rec, "/scene/robot/estimate", self.links, qpos, self.link_ids, self._times(frames))

    def _object_path(self, x: np.ndarray, n_q: int) -> np.ndarray:
        """The planned object's key point per knot: the door handle for a hinge, else the position."""
        if n_q == 1 and self.object_hinge is not None and self.object_site is not None:
            m, d = self.model, self.scratch
            d.qpos[:] = self.last_truth_qpos
            adr = m.jnt_qposadr[self.object_hinge]
            out = np.empty((x.shape[0], 3))
            for i, angle in enumerate(x[:, 12]):
                d.qpos[adr] = angle
                mujoco.mj_kinematics(m, d)
                out[i] = d.site_xpos[self.object_site]
            return out
        return x[:, 12:15] if n_q >= 3 else np.zeros((0, 3))

    def _log_plans(self, rec, frames: list[DisplayFrame]) -> None:
        import rerun as rr

        times = self._times(frames)
        base = [f.fields["plan_x"][:, 0:3] for f in frames]
        rec.send_columns("/plans/mpc/base", indexes=times, columns=rr.LineStrips3D.columns(strips=base))
        objects = [self._object_path(f.fields["plan_x"], int(f.fields["n_object_q"][0])) for f in frames]
        if all(o.shape[0] for o in objects):
            rec.send_columns("/plans/mpc/object", indexes=times, columns=rr.LineStrips3D.columns(strips=objects))
        k = np.stack([f.fields["k"] for f in frames])
        for i in range(k.shape[1]):
            rec.send_columns(f"/learning/k/k_{i}", indexes=times, columns=rr.Scalars.columns(scalars=k[:, i]))
        e = np.array([f.fields["e_pred"][0] for f in frames])
        std = np.array([f.fields["e_std"][0] for f in frames])
        y = np.array([f.fields["y"][0] for f in frames])
        for name, values in (("measured", y), ("predicted", e), ("upper_2std", e + 2 * std),
                             ("lower_2std", e - 2 * std)):
            ok = np.isfinite(values)
            if ok.any():
                rec.send_columns(f"/learning/error/{name}", indexes=self._times(frames, ok),
                                 columns=rr.Scalars.columns(scalars=values[ok]))

    def _log_wbc(self, rec, frames: list[DisplayFrame], truth: list[DisplayFrame]) -> None:
        import rerun as rr

        times = self._times(frames)
        n = len(frames)
        rec.send_columns("/plans/wbc/base_target", indexes=times,
                         columns=rr.Points3D.columns(positions=np.stack([f.fields["base_pos"] for f in frames]))
                         .partition([1] * n))
        rec.send_columns("/plans/wbc/ee_target", indexes=times,
                         columns=rr.Points3D.columns(positions=np.stack([f.fields["ee_pos"] for f in frames]))
                         .partition([1] * n))
        truth = truth or self.recent_truth
        if truth:
            t_truth = np.array([f.t_s for f in truth])
            at = np.clip(np.searchsorted(t_truth, [f.t_s for f in frames], side="right") - 1, 0, len(truth) - 1)
            feet = np.concatenate([truth[i].fields["foot_pos"] for i in at])
            force = np.concatenate([f.fields["foot_force"] for f in frames])
            rec.send_columns("/plans/wbc/foot_forces", indexes=times,
                             columns=rr.Arrows3D.columns(origins=feet, vectors=FOOT_FORCE_M_PER_N * force)
                             .partition([4] * n))
