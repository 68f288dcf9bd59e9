"""Self-collision avoidance of the arm against trunk and legs: minimum-distance rows.

Geometry: Pinocchio's `GeometryModel` of the robot's collision shapes, read from the
same generated MJCF the model comes from (all primitives: boxes, cylinders, spheres;
the gripper's STL meshes are already bounding boxes there). Candidate pairs are
(arm link geometry, body link geometry) minus the pairs the SRDF disables.

Each tick: coal signed distances of all candidate pairs (Pinocchio's computeDistances,
in C++), witness points p1 (on the arm geometry) and p2 (on the body geometry), the
normal n from p1 to p2 and d = n . (p2 - p1). The `max_rows` closest pairs below
`d_influence` get a row (fixed count; unused rows are inactive), a velocity damper at
the acceleration level:

    d_dot + T d_ddot >= -xi (d - d_s) / (d_i - d_s),
    d_dot = n^T (J_p2 - J_p1) v,   d_ddot ~= n^T (J_p2 - J_p1) a + n^T (J̇_p2 v - J̇_p1 v)

(the normal's rate is neglected), i.e. the approach speed goes linearly from xi at the
influence distance d_i to 0 at the safety distance d_s, reached within the horizon T.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_stack.wbc.configuration import WbcConfiguration
from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def srdf_disabled_pairs(srdf_path: str | Path) -> set[frozenset[str]]:
    """Link pairs an SRDF lists under <disable_collisions>."""
    root = ET.parse(str(srdf_path)).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


@dataclass
class CollisionPair:
    """One candidate pair: geometry indices, their links and parent joints."""

    geom_arm: int
    geom_body: int
    link_arm: str
    link_body: str
    joint_arm: int
    joint_body: int


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (np.cross costs ~15 us a call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (m, 3) arrays: with each row repeated (a, a), the components
    i+1 and i+2 are the slices 1:4 and 2:5 (~3x cheaper than np.cross or per-column ufuncs)."""
    a2, b2 = np.concatenate((a, a), axis=1), np.concatenate((b, b), axis=1)
    return a2[:, 1:4] * b2[:, 2:5] - a2[:, 2:5] * b2[:, 1:4]


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class SelfCollisionRows:
    """`max_rows` minimum-distance inequality rows (on the accelerations) for the QP."""

    def __init__(self, model: pin.Model, geometry: pin.GeometryModel, arm_links: list[str], body_links: list[str],
                 disabled: set[frozenset[str]], layout: QpLayout, max_rows: int, d_influence: float, d_safe: float,
                 max_approach_speed: float, horizon: float, C: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        if not 0.0 <= d_safe < d_influence:
            raise ValueError(f"self-collision needs 0 <= d_safe < d_influence, got {d_safe}, {d_influence}")
        if max_approach_speed <= 0.0 or horizon <= 0.0 or max_rows < 1:
            raise ValueError("self-collision needs max_approach_speed > 0, horizon > 0, max_rows >= 1")
        self.model, self.layout = model, layout
        self.d_influence, self.d_safe = d_influence, d_safe
        self.max_approach_speed, self.horizon = max_approach_speed, horizon
        self.C, self.l, self.u = C, l, u
        self.n_rows = max_rows
        gm = pin.GeometryModel()
        link_of = {}
        for go in geometry.geometryObjects:
            link = model.frames[go.parentFrame].name
            if link in arm_links or link in body_links:
                link_of[gm.addGeometryObject(go)] = link
        missing = (set(arm_links) | set(body_links)) - set(link_of.values())
        if missing:
            raise ValueError(f"no collision geometry on links {sorted(missing)}")
        self.pairs: list[CollisionPair] = []
        for ia, la in link_of.items():
            if la not in arm_links:
                continue
            for ib, lb in link_of.items():
                if lb in body_links and frozenset((la, lb)) not in disabled:
                    gm.addCollisionPair(pin.CollisionPair(ia, ib))
                    self.pairs.append(CollisionPair(ia, ib, la, lb, gm.geometryObjects[ia].parentJoint,
                                                    gm.geometryObjects[ib].parentJoint))
        if not self.pairs:
            raise ValueError("self-collision: no candidate pairs left")
        self.geometry_model = gm
        self.geometry_data = pin.GeometryData(gm)
        self._reference_data = model.createData()
        # references into geometry_data's result vector (fixed size, written in place by
        # computeDistances): reading through them is 4x cheaper than indexing it each tick
        self._results = list(self.geometry_data.distanceResults)
        self.distances = np.zeros(len(self.pairs))
        self._joint_arm = np.array([p.joint_arm for p in self.pairs])
        self._joint_body = np.array([p.joint_body for p in self.pairs])
        # _support[j, k] = 1 where dof k moves joint j's body (its chain to the root)
        self._support = np.zeros((model.njoints, model.nv))
        for j in range(1, model.njoints):
            for i in model.supports[j][1:]:
                self._support[j, model.joints[i].idx_v:model.joints[i].idx_v + model.joints[i].nv] = 1.0

        self.active_pairs = np.full(max_rows, -1)   # pair index per row, -1 = inactive
        self.row_distance = np.full(max_rows, np.inf)
        self.row_distance_rate = np.zeros(max_rows)
        self.C[:, :] = 0.0
        self.l[:] = -QP_INFINITY
        self.u[:] = QP_INFINITY

    def compute_distances(self, cfg: WbcConfiguration) -> np.ndarray:
        """Signed distances (m) of all candidate pairs at cfg's state (placements from cfg.data:
        call after cfg.update, or cfg.update_placements after the QP function's call)."""
        pin.updateGeometryPlacements(self.model, cfg.data, self.geometry_model, self.geometry_data)
        pin.computeDistances(self.geometry_model, self.geometry_data)
        self.distances[:] = [r.min_distance for r in self._results]
        return self.distances

    def witness(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_arm, p_body, n) of pair k, world: witness points and unit normal from p_arm to p_body."""
        res = self._results[int(k)]
        p1, p2 = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
        n = np.array(res.normal)
        return p1, p2, n

    def point_jacobian(self, cfg: WbcConfiguration, joint: int, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J (3, nv), J̇ v (3,)) of the world velocity of point p_world fixed to joint's body at
        cfg's (q, v), from Pinocchio on a Data of its own (a reference for projected_rows)."""
        d = self._reference_data
        pin.forwardKinematics(self.model, d, cfg.q, cfg.v, np.zeros(self.model.nv))
        pin.computeJointJacobians(self.model, d, cfg.q)
        oMi = d.oMi[joint]
        r_world = p_world - oMi.translation
        J6 = pin.getJointJacobian(self.model, d, joint, _LWA)
        J = J6[0:3] - _skew(r_world) @ J6[3:6]
        R = oMi.rotation
        r_local = R.T @ r_world
        v, a = d.v[joint], d.a[joint]  # local spatial velocity / acceleration at zero joint acceleration
        w = v.angular
        acc_local = a.linear + _cross(a.angular, r_local) + _cross(w, v.linear + _cross(w, r_local))
        return J, R @ acc_local

    def projected_rows(self, cfg: WbcConfiguration, joints: np.ndarray, points: np.ndarray,
                       normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n_i^T J_p_i (m, nv), n_i . J̇_p_i v (m,)) for m world points p_i fixed to the bodies of
        `joints` (m,), projected on unit normals n_i (points, normals (m, 3), world): the
        point_jacobian rows of all points at once, from the world Jacobian (a point's velocity
        v_o + w x p: n . v_p = [n, p x n] . [v_o, w]) and the joints' affine point-acceleration
        maps of cfg."""
        J = cfg.J_world   # (6, nv) WORLD: column k moves the body point at the world origin
        rows = (normals @ J[0:3] + _cross_rows(points, normals) @ J[3:6]) * self._support[joints]
        # classical acceleration of each point: offset + gain p (WbcConfiguration)
        acc = cfg.joint_point_acc_offset[joints] + (cfg.joint_point_acc_gain[joints] @ points[:, :, None])[:, :, 0]
        return rows, (normals * acc).sum(axis=1)

    def update(self, cfg: WbcConfiguration) -> None:
        """Refill the rows for the closest pairs within d_influence (rows 0.. in order of
        distance); the others inactive."""
        dist = self.compute_distances(cfg)
        order = np.argsort(dist)[: self.n_rows]
        d_order = dist[order]
        m = int(np.searchsorted(d_order, self.d_influence))   # rows closer than d_influence (sorted)
        near = order[:m]
        self.active_pairs[:] = -1
        self.active_pairs[:m] = near
        self.row_distance[order.size:] = np.inf
        self.row_distance[:order.size] = d_order
        self.row_distance_rate[m:] = 0.0
        self.C[m:, :] = 0.0
        self.l[m:] = -QP_INFINITY
        if m == 0:
            return
        # witness points and normal of each row: (m, 3, 3) = (p_arm, p_body, n) per row
        w = np.array([(r.getNearestPoint1(), r.getNearestPoint2(), r.normal)
                      for r in (self._results[k] for k in near.tolist())])
        normals = w[:, 2]
        rows, jdv = self.projected_rows(cfg, np.concatenate((self._joint_arm[near], self._joint_body[near])),
                                        np.concatenate((w[:, 0], w[:, 1])), np.concatenate((normals, normals)))
        c = rows[m:] - rows[:m]          # n^T (J_p2 - J_p1)
        d_dot = c @ cfg.v
        bound = -self.max_approach_speed * (d_order[:m] - self.d_safe) / (self.d_influence - self.d_safe)
        self.C[:m, self.layout.a] = c
        self.l[:m] = (bound - d_dot) / self.horizon - (jdv[m:] - jdv[:m])
        self.row_distance_rate[:m] = d_dot

    def minimum_distance(self) -> float:
        """Smallest candidate-pair distance at the last update (m)."""
        return float(self.distances.min())
