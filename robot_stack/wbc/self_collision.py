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


def _cross_list(a: list[float], b: list[float]) -> list[float]:
    """Cross product of two 3-lists of floats (no numpy overhead)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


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
        # references into geometry_data's result vector (fixed size, written in place by
        # computeDistances): reading through them is 4x cheaper than indexing it each tick
        self._results = list(self.geometry_data.distanceResults)
        self.distances = np.zeros(len(self.pairs))
        self._joint_cache: dict[int, tuple] = {}

        self.active_pairs = np.full(max_rows, -1)   # pair index per row, -1 = inactive
        self.row_distance = np.full(max_rows, np.inf)
        self.row_distance_rate = np.zeros(max_rows)
        self.C[:, :] = 0.0
        self.l[:] = -QP_INFINITY
        self.u[:] = QP_INFINITY

    def compute_distances(self, cfg: WbcConfiguration) -> np.ndarray:
        """Signed distances (m) of all candidate pairs at cfg's state (placements from cfg.data).
        Call after every cfg.update: it also resets the per-state joint cache."""
        self._joint_cache.clear()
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
        """(J (3, nv), J̇ v (3,)) of the world velocity of point p_world fixed to joint's body."""
        d = cfg.data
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

    def _joint_terms(self, cfg: WbcConfiguration, joint: int) -> tuple:
        """(origin, J_lin, J_ang, a_origin, alpha, omega) of a joint's body, world axes, at zero
        joint acceleration (cached per update: most rows share the trunk or the gripper)."""
        cached = self._joint_cache.get(joint)
        if cached is not None:
            return cached
        d = cfg.data
        oMi = d.oMi[joint]
        J6 = pin.getJointJacobian(self.model, d, joint, _LWA)
        R = oMi.rotation
        v, a = d.v[joint], d.a[joint]
        w_l = v.angular
        a_o = R @ (a.linear + np.asarray(_cross_list(w_l.tolist(), v.linear.tolist())))
        terms = (oMi.translation.copy(), J6[0:3], J6[3:6], a_o.tolist(), (R @ a.angular).tolist(), (R @ w_l).tolist())
        self._joint_cache[joint] = terms
        return terms

    def projected_point_terms(self, cfg: WbcConfiguration, joint: int, p_world: np.ndarray,
                              n_world: np.ndarray) -> tuple[np.ndarray, float]:
        """(n^T J_p (nv,), n . J̇_p v) for point p_world fixed to joint's body: point_jacobian
        projected on n, with 3-vector algebra only (the hot path of update)."""
        origin, J_lin, J_ang, a_o, alpha, w = self._joint_terms(cfg, joint)
        r = (p_world - origin).tolist()
        n = n_world.tolist()
        row = n_world @ J_lin - np.asarray(_cross_list(n, r)) @ J_ang   # v_p = v_o - r x omega
        # classical acceleration of p: a_o + alpha x r + omega x (omega x r)
        axr = _cross_list(alpha, r)
        wxwxr = _cross_list(w, _cross_list(w, r))
        jdv_n = sum(n[i] * (a_o[i] + axr[i] + wxwxr[i]) for i in range(3))
        return row, jdv_n

    def update(self, cfg: WbcConfiguration) -> None:
        """Refill the rows for the closest pairs within d_influence; others inactive."""
        dist = self.compute_distances(cfg)
        order = np.argsort(dist)[: self.n_rows]
        L = self.layout
        for row in range(self.n_rows):
            k = int(order[row]) if row < len(order) else -1
            if k < 0 or dist[k] >= self.d_influence:
                self.active_pairs[row] = -1
                self.row_distance[row] = np.inf if k < 0 else dist[k]
                self.row_distance_rate[row] = 0.0
                self.C[row, :] = 0.0
                self.l[row] = -QP_INFINITY
                continue
            pair = self.pairs[k]
            p1, p2, n = self.witness(k)
            c1, jdv1 = self.projected_point_terms(cfg, pair.joint_arm, p1, n)
            c2, jdv2 = self.projected_point_terms(cfg, pair.joint_body, p2, n)
            c = c2 - c1
            d_dot = float(c @ cfg.v)
            bound = -self.max_approach_speed * (dist[k] - self.d_safe) / (self.d_influence - self.d_safe)
            self.C[row, :] = 0.0
            self.C[row, L.a] = c
            self.l[row] = (bound - d_dot) / self.horizon - (jdv2 - jdv1)
            self.active_pairs[row] = k
            self.row_distance[row] = dist[k]
            self.row_distance_rate[row] = d_dot

    def minimum_distance(self) -> float:
        """Smallest candidate-pair distance at the last update (m)."""
        return float(self.distances.min())
