import time, numpy as np
from robot_stack.scenarios.b1_z1_load.closed_loop import scenario_config, run_loop
from robot_stack.learning import ConstantFeatures, ComponentModel, ErrorModel
cfg = scenario_config(["closed_loop.height_reference=[[0.0,0.0],[0.5,0.1]]"])
em = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[0.1])], input_names=["load_z"], output_names=["load_acc_z"], method="nominal")
t0=time.time()
r = run_loop(cfg, "load_sin_w2", em, np.zeros(1), False, 2.0, progress=print)
print("wall", time.time()-t0)
print("load z", r.load_pos[::10,2].round(3))
print("ref", r.load_ref[::10,2].round(3))
print("base dz max", np.abs(r.base_height-r.base_height0).max(), "fallbacks", r.wbc_fallbacks, set(r.statuses))
print("rti ms median", np.median(r.rti_ms), np.percentile(r.rti_ms,99))
print("fee", r.f_ee[::10].round(2))
print("base z", r.base_height[::5].round(3))
print("plan z", r.base_plan_height[::5].round(3))
