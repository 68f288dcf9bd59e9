"""Recorded inputs and outputs of the estimation objects, to prove a faster form gives the same numbers.

`tests/estimation/data/estimation_reference.npz` holds B1 + Z1 plant readings (task
`load_sin_w2` under the standing joint PD, 1 kHz, a few readings dropped and one repeated so
the step length varies) and, for those inputs, every output of

- `FloatingBaseEstimator.step` with contact rule "all" (the default config), "input" (a stance
  mask with swing feet and a tick with every foot up) and "height" (low-passed rates);
- `ConstantAccelerationFilter.update`: the load's 3 channels with velocity, and 1 channel
  position-only with a NaN reading skipped;
- `ErrorMeasurement.measure` with the PointMassLoad CasADi Function.

Regenerate (only when a change of the numbers is intended):

    python tests/estimation/estimation_reference.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "estimation_reference.npz"
N_READINGS = 250
SENSOR_KEYS = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")
BASE_KEYS = ("stamp", "q", "v", "base_pos_world", "base_vel_world", "foot_pos_world", "stance",
             "base_pos_std", "base_vel_std")
# the base estimator's variants: (name, config overrides)
BASE_CASES = (("all", []),
              ("input", ["base_estimator.contact.rule='input'"]),
              ("height", ["base_estimator.contact.rule='height'", "base_estimator.contact.height_threshold=0.0005",
                          "base_estimator.lowpass.joint_v_cutoff_hz=40.0",
                          "base_estimator.lowpass.gyro_cutoff_hz=25.0"]))


def record_inputs() -> dict[str, np.ndarray]:
    """Plant readings at varying steps: (N,) stamps and (N, k) per sensor, object q, v and a force."""
    from sim_bridge.plant import Plant
    from sim_bridge.standing_pd import standing_pd

    plant = Plant("load_sin_w2")
    control = standing_pd(plant)
    out = plant.step(0.0)
    rows: dict[str, list] = {k: [] for k in ("stamp", *SENSOR_KEYS, "object_q", "object_v")}
    k = 0
    while len(rows["stamp"]) < N_READINGS:
        s = out["sensors"]
        dropped = k % 11 == 5 or k % 37 == 20 or k in (150, 151, 152, 153)
        if not dropped:
            for key in rows:
                rows[key].append(np.array(s[key], dtype=float))
            if k == 61:   # the same reading again (a zero step)
                for key in rows:
                    rows[key].append(rows[key][-1].copy())
        k += 1
        out = plant.step(k * plant.dt, {"tau": control(s)})
    a = {key: np.array(v[:N_READINGS]) for key, v in rows.items()}
    n = N_READINGS
    mask = np.ones((n, 4), dtype=bool)
    for i in range(n):
        if (i // 15) % 3 == 1:
            mask[i, (i // 45) % 4] = False
    mask[200:203] = False          # every foot up
    mask[220:230, 0:2] = False     # two feet up
    a["stance_mask"] = mask
    a["u"] = np.stack([np.array([0.1 * np.sin(0.02 * i), -0.2, 9.81 + np.cos(0.03 * i)]) for i in range(n)])
    return a


def run_base(inputs: dict[str, np.ndarray], overrides: list[str]) -> dict[str, np.ndarray]:
    """Every output of FloatingBaseEstimator.step over the readings (rows = ticks; of q and v the
    base part, and whether the joint part is the input's), the diagonal of the covariance per
    tick and the final state and covariance."""
    from robot_stack.config import Config, repo_configs_dir
    from robot_stack.estimation import FloatingBaseEstimator

    cfg = Config.load(repo_configs_dir() / "estimation" / "b1_z1_base.toml").with_overrides(overrides)
    est = FloatingBaseEstimator.from_config(cfg)
    filtered = est.settings.joint_v_cutoff_hz > 0.0
    rows: dict[str, list] = {k: [] for k in (*BASE_KEYS, "cov_diag", "joints_passed")}
    for i, t in enumerate(inputs["stamp"]):
        s = {k: inputs[k][i] for k in SENSOR_KEYS}
        s["stance_mask"] = inputs["stance_mask"][i]
        out = est.step(float(t), s)
        for key in BASE_KEYS:
            rows[key].append(np.array(out[key], dtype=float))
        # the joint angles (and unfiltered rates) pass through: stored as a check, not as numbers
        rows["joints_passed"].append(np.array_equal(out["q"][7:], s["joint_q"])
                                     and (filtered or np.array_equal(out["v"][6:], s["joint_v"])))
        rows["q"][-1] = rows["q"][-1][:7]
        if not filtered:
            rows["v"][-1] = rows["v"][-1][:6]
        rows["cov_diag"].append(np.diag(est.covariance).copy())
    res = {k: np.array(v) for k, v in rows.items()}
    res["final_state"] = est.state.copy()
    res["final_covariance"] = est.covariance.copy()
    return res


def run_filters(inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The acceleration filters' estimates and covariances per tick, and the error measurement's z, y."""
    from robot_stack.config import Config, repo_configs_dir
    from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
    from robot_stack.models import robot
    from robot_stack.models.object_models import PointMassLoad

    load_cfg = Config.load(repo_configs_dir() / "estimation" / "load_acceleration.toml")
    load = ConstantAccelerationFilter.from_config(load_cfg.table("filter"))
    single = ConstantAccelerationFilter(1, 2.0, 4e-6, None, 1.0, 10.0, on_invalid="skip")
    meas = ErrorMeasurement.from_config(load_cfg.table("error_measurement"),
                                        PointMassLoad(1.0, robot("b1_z1").gravity.linear).function("dynamics"),
                                        locations=lambda x, u: x[2:3], output_rows=(5,))
    rows: dict[str, list] = {k: [] for k in ("load_est", "load_cov", "single_est", "single_cov", "z", "y")}
    for i, t in enumerate(inputs["stamp"]):
        t = float(t)
        e = load.update(t, inputs["object_q"][i], inputs["object_v"][i])
        rows["load_est"].append(np.stack([e.position, e.velocity, e.acceleration, e.acceleration_var]))
        rows["load_cov"].append(load.covariance.copy())
        angle = inputs["object_q"][i][2:3] if i % 53 != 40 else np.array([np.nan])
        e1 = single.update(t, angle)
        rows["single_est"].append(np.stack([e1.position, e1.velocity, e1.acceleration, e1.acceleration_var]))
        rows["single_cov"].append(single.covariance.copy())
        sample = meas.measure(t, e.acceleration[2:3], np.concatenate([e.position, e.velocity]), inputs["u"][i])
        rows["z"].append(sample.z)
        rows["y"].append(sample.y)
    res = {k: np.array(v) for k, v in rows.items()}
    res["single_rejected"] = np.array(single.rejected)
    return res


def run_all(inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Outputs of every case, keys prefixed by the case ('base_all/q', 'filters/y', ...)."""
    out = {}
    for name, overrides in BASE_CASES:
        out.update({f"base_{name}/{k}": v for k, v in run_base(inputs, overrides).items()})
    out.update({f"filters/{k}": v for k, v in run_filters(inputs).items()})
    return out


def load() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(inputs, outputs) as recorded."""
    with np.load(DATA) as f:
        inputs = {k[len("in/"):]: f[k] for k in f.files if k.startswith("in/")}
        outputs = {k[len("out/"):]: f[k] for k in f.files if k.startswith("out/")}
    return inputs, outputs


def main() -> None:
    inputs = record_inputs()
    outputs = run_all(inputs)
    DATA.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(DATA, **{f"in/{k}": v for k, v in inputs.items()},
                        **{f"out/{k}": v for k, v in outputs.items()})
    print(f"wrote {DATA} ({DATA.stat().st_size / 1024:.0f} KiB, {len(inputs['stamp'])} ticks)")


if __name__ == "__main__":
    main()
