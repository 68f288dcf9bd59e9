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

Split in two: `update(cfg)` (Python, each tick, after the joint placements) runs the
distance queries, picks the rows' pairs and writes their witness points, normals,
distances and joints (one-hot over the pairs' joints) into `inputs`; `terms(sym)` writes
the rows symbolically on those inputs and the model terms (a point's velocity
`[n, p x n] . J_world` over the joint's support, its acceleration `offset + gain p`), so that
the QP's one generated function (robot_stack.wbc.qp_data) computes them with the rest.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.models.casadi_spatial import cross
from robot_stack.wbc.configuration import WbcConfiguration
from robot_stack.wbc.constraints import InequalityTerms
from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout
from robot_stack.wbc.qp_symbols import QpSymbols

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def srdf_disabled_pairs(srdf_path: str | Path) -> set[frozenset[str]]:
    """Link pairs an SRDF lists under <disable_collisions>."""
    root = ET.parse(str(srdf_path)).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


# slot names of the rows' inputs and extra output in the QP's generated function
INPUT_NAME = "self_collision"
OUTPUT_NAME = "row_distance_rate"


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


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class SelfCollisionRows:
    """`max_rows` minimum-distance inequality rows (on the accelerations) for the QP: the
    distance queries and the rows' inputs here (`update`), the rows themselves in the QP's
    generated function (`terms`). `C`, `l`, `u` are views of the QP's rows (read only here)."""

    N_ROW_INPUTS = 11   # per row: p_arm (3), p_body (3), n (3), d, active; then the joints' one-hot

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
        # _support[j, k] = 1 where dof k moves joint j's body (its chain to the root)
        self._support = np.zeros((model.njoints, model.nv))
        for j in range(1, model.njoints):
            for i in model.supports[j][1:]:
                self._support[j, model.joints[i].idx_v:model.joints[i].idx_v + model.joints[i].nv] = 1.0
        # the joints the pairs' geometries hang on, and each pair's one-hot over them
        self.arm_joints = sorted({p.joint_arm for p in self.pairs})
        self.body_joints = sorted({p.joint_body for p in self.pairs})
        na = len(self.arm_joints)
        self._pair_select = np.zeros((len(self.pairs), na + len(self.body_joints)))
        for k, p in enumerate(self.pairs):
            self._pair_select[k, self.arm_joints.index(p.joint_arm)] = 1.0
            self._pair_select[k, na + self.body_joints.index(p.joint_body)] = 1.0
        #: the rows' per-tick inputs (max_rows, N_ROW_INPUTS + joints): inactive rows all zero
        self.inputs = np.zeros((max_rows, self.N_ROW_INPUTS + self._pair_select.shape[1]))
        self._n_active = 0
        self._minimum = float("inf")
        self.active_pairs = np.full(max_rows, -1)   # pair index per row, -1 = inactive
        self.row_distance = np.full(max_rows, np.inf)
        self.row_distance_rate = np.zeros(max_rows)   # d_dot of the active rows (m/s), written by the QP function

    def compute_distances(self, cfg: WbcConfiguration) -> np.ndarray:
        """Signed distances (m) of all candidate pairs at cfg's state (placements from cfg.data:
        call after cfg.update, or cfg.update_placements after new cfg.q)."""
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
        cfg's (q, v), from Pinocchio on a Data of its own (a reference for the rows)."""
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

    def update(self, cfg: WbcConfiguration) -> None:
        """Distances at cfg's placements; the closest pairs within d_influence get the rows 0..
        in order of distance (set_rows), the others are inactive."""
        dist = self.compute_distances(cfg)
        order = dist.argsort()[: self.n_rows]
        d_order = dist[order]
        m = int(d_order.searchsorted(self.d_influence))      # rows closer than d_influence (sorted)
        self.row_distance[:order.size] = d_order
        self._minimum = float(d_order[0])
        self.set_rows(order[:m])

    def set_rows(self, pairs: np.ndarray) -> None:
        """Rows 0..len(pairs)-1 (at most max_rows) for these candidate pairs, with their witness
        points, normals and distances of the last compute_distances; the other rows inactive."""
        m = len(pairs)
        if m > self.n_rows:
            raise ValueError(f"{m} pairs for {self.n_rows} rows")
        inputs, previous = self.inputs, self._n_active
        if m < previous:                                     # rows active before and not now
            inputs[m:previous] = 0.0
            self.active_pairs[m:previous] = -1
        self._n_active = m
        if m == 0:
            return
        self.active_pairs[:m] = pairs
        results = [self._results[k] for k in pairs.tolist()]
        inputs[:m, 0:3] = [r.getNearestPoint1() for r in results]
        inputs[:m, 3:6] = [r.getNearestPoint2() for r in results]
        inputs[:m, 6:9] = [r.normal for r in results]
        inputs[:m, 9] = self.distances[pairs]
        inputs[:m, 10] = 1.0
        inputs[:m, self.N_ROW_INPUTS:] = self._pair_select[pairs]

    def function_inputs(self) -> dict[str, np.ndarray]:
        """The arrays `terms` declares as inputs of the QP's generated function, by slot name."""
        return {INPUT_NAME: self.inputs}

    def function_outputs(self) -> dict[str, np.ndarray]:
        """The arrays `terms` declares as extra outputs, by slot name."""
        return {OUTPUT_NAME: self.row_distance_rate}

    def terms(self, sym: QpSymbols) -> InequalityTerms:
        """The rows on the inputs `update` writes: C row [n^T (J_p2 - J_p1), 0], lower bound
        (bound - d_dot) / T - n^T (J̇_p2 v - J̇_p1 v) (active rows; -inf otherwise), no upper
        bound; d_dot of each row into `row_distance_rate`."""
        L, mt, s = self.layout, sym.model, sym.settings
        X = sym.add_input(INPUT_NAME, self.inputs)                  # column r: row r's inputs
        xi = s.add("self_collision.max_approach_speed", self.max_approach_speed)
        d_s, d_i = s.add("self_collision.d_safe", self.d_safe), s.add("self_collision.d_influence", self.d_influence)
        T = s.add("self_collision.horizon", self.horizon)
        support = {j: np.flatnonzero(self._support[j]) for j in {*self.arm_joints, *self.body_joints}}

        def point(joints, selection, p, n):
            """n^T J_p (1, nv) and n^T J̇_p v of a point p on the selected joint's body."""
            row, acc = ca.SX(1, L.nv), 0.0
            g = ca.vertcat(n, cross(p, n))                           # n . v_p = [n, p x n] . [v_o, w]
            for k, j in enumerate(joints):
                cols = support[j]
                K = ca.SX(6, L.nv)
                K[:, cols] = mt.J_world[:, cols]
                row = row + selection[k] * ca.mtimes(g.T, K)
                acc = acc + selection[k] * ca.dot(n, mt.joint_point_acc_offsets[j]
                                                  + ca.mtimes(mt.joint_point_acc_gains[j], p))
            return row, acc

        na = len(self.arm_joints)
        C, l = ca.SX(self.n_rows, L.n_x), ca.SX(self.n_rows, 1)
        rate = ca.SX(self.n_rows, 1)
        for r in range(self.n_rows):
            x = X[:, r]
            n, d, active = x[6:9], x[9], x[10]
            sel = x[self.N_ROW_INPUTS:]
            row_arm, acc_arm = point(self.arm_joints, sel[0:na], x[0:3], n)
            row_body, acc_body = point(self.body_joints, sel[na:], x[3:6], n)
            c = row_body - row_arm                                    # n^T (J_p2 - J_p1)
            d_dot = ca.mtimes(c, mt.v)
            bound = -xi * (d - d_s) / (d_i - d_s)
            C[r, L.a] = c
            l[r] = ca.if_else(active > 0.5, (bound - d_dot) / T - (acc_body - acc_arm), -QP_INFINITY)
            rate[r] = d_dot
        sym.add_output(OUTPUT_NAME, rate, self.row_distance_rate)
        return InequalityTerms(C, l, ca.SX(np.full((self.n_rows, 1), QP_INFINITY)))

    def minimum_distance(self) -> float:
        """Smallest candidate-pair distance at the last update (m; inf before the first)."""
        return self._minimum
