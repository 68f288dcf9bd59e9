"""The B1 + Z1 manipulation core: one plant / estimator / RTI MPC / whole-body QP loop for every object.

    object_model.py   the interface an object implements (ManipulatedObject)
    rigid_body.py     the robot's rows of the MPC (single rigid body on four feet)
    joint_limits.py   joint-torque and leg-joint limits as MPC rows
    planner.py        the RTI MPC of an object (ObjectPlanner)
    loop.py           the lockstep closed loop (ManipulationLoop) and the WBC plan
    loop_log.py       a run's per-tick log (LoopLog)
    controllers.py    nominal, ground truth and the learned controllers (trained and cached)
    nodes.py          the loop as runtime nodes; process_set.py runs and reads them back
    scenario.py       the scenario protocol for an object type (ManipulationScenario)

The load (b1_z1_load) and the door (b1_z1_door) are objects on it.
"""
