"""The default Rerun blueprint of a B1 + Z1 manipulation recording: the 3D scene beside the
object's tracking, K, the error model and the nodes' compute times."""

from __future__ import annotations


def manipulation_blueprint(plant: str, mpc: str, nodes: list[str], n_object_q: int):
    """A blueprint: the 3D view (/scene, /plans) on the left; on the right the object's true
    and measured position with the MPC's reference (`plant`'s and `mpc`'s scalars), K per
    component (/learning/k), the error model's prediction with its +-2 std band against the
    measured error (/learning/error), and every node's compute time."""
    import rerun.blueprint as rrb

    tracking = []
    for i in range(n_object_q):
        tracking += [f"/nodes/{plant}/scalars/object_{i}", f"/nodes/{mpc}/scalars/object_q_{i}",
                     f"/nodes/{mpc}/scalars/object_ref_{i}"]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene (truth grey, estimate orange, plans)", origin="/",
                              contents=["/scene/**", "/plans/**"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="object: true, measured, reference", origin="/", contents=tracking),
                rrb.TimeSeriesView(name="K", origin="/learning/k"),
                rrb.TimeSeriesView(name="error model: measured, predicted +-2 std", origin="/learning/error"),
                rrb.TimeSeriesView(name="compute [ms]", origin="/",
                                   contents=[f"/nodes/{n}/timing/compute_ms" for n in nodes]),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )
