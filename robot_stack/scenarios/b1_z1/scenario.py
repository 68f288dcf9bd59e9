"""A B1 + Z1 manipulation scenario: an object on the core, driven by `robot-stack run` / `collect`.

`ManipulationScenario(object_type, settings_type)` implements the scenario protocol
(robot_stack/scenarios/protocol.py) for any `ManipulatedObject`: the config
(configs/scenarios/<name>.toml, read once into its typed settings), the controllers (controllers.py), the training-data
collection under the nominal MPC, and runs in lockstep (loop.py) or as the node set of
configs/launch/<name>.toml (process_set.py, real time, or lockstep with --record), with the
summary and PNG plots.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.scenarios.b1_z1.controllers import CONTROLLERS, NOISE_META, make_controller, noise_record
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1.loop_log import LoopLog, loop_statistics
from robot_stack.scenarios.b1_z1.object_model import ManipulatedObject
from robot_stack.scenarios.b1_z1.plots import save_plots
from robot_stack.scenarios.b1_z1.settings import B1Z1ScenarioSettings
from robot_stack.scenarios.b1_z1.walking import load_gait
from robot_stack.scenarios.protocol import CollectOptions, RunOptions, RunResult, check_run_options, say_function


GAIT_WINDOW_S = 15.0   # s, a walking run's mean velocity is taken over its last 15 s (or 3/4 of a shorter run)


class ManipulationScenario:
    """The scenario of one object type (see the module docstring)."""

    controllers = CONTROLLERS
    modes = ("lockstep", "realtime")

    def __init__(self, object_type: type[ManipulatedObject], settings_type: type[B1Z1ScenarioSettings]) -> None:
        self.object_type = object_type
        self.settings_type = settings_type
        self.controllers = CONTROLLERS + tuple(object_type.extra_controllers)
        self.name = object_type.name

    # -- config -----------------------------------------------------------------------
    def settings(self, overrides: list[str] | tuple[str, ...] = ()) -> B1Z1ScenarioSettings:
        """configs/scenarios/<name>.toml with `--set` overrides, checked: a ConfigError names an
        unknown key (with the keys it could have meant), a missing or ill-typed value."""
        return self.settings_type.load(list(overrides))[0]

    def config(self, overrides: list[str] | tuple[str, ...] = ()) -> Config:
        """The same file with the overrides as a raw Config (checked as `settings` checks it)."""
        return self.settings_type.load(list(overrides))[1]

    def default_task(self, cfg: Config) -> str:
        """The plant task a run uses unless told otherwise (the config's default_task)."""
        return cfg.string("default_task")

    @property
    def launch_path(self) -> Path:
        return repo_configs_dir() / "launch" / f"{self.name}.toml"

    # -- controllers and training data ------------------------------------------------
    def controller(self, name: str, settings: B1Z1ScenarioSettings, task: str, root: Path, say,
                   obj: ManipulatedObject | None = None) -> Controller:
        """The controller `name` (a learned model trained on first use, its data collected under
        the nominal MPC into the config's tasks_dir below root); `obj` an object of these settings
        if the caller has one."""
        tasks_dir = root / settings.tasks_dir
        return make_controller(name, obj or self.object_type(settings), task, root,
                               lambda names: self.collect_tasks(settings, names, tasks_dir, 0, say), say)

    def collect_tasks(self, settings: B1Z1ScenarioSettings, tasks: list[str], out_dir: Path, seed: int,
                      say) -> list[str]:
        """Run `tasks` under the nominal MPC on the [collect] reference; write <out_dir>/<task>.npz each."""
        from robot_stack.learning import TaskData
        from sim_bridge.tasks import load_task

        os.makedirs(out_dir, exist_ok=True)
        duration = settings.collect.duration_s
        settle_s = settings.closed_loop.settle_s
        files = []
        for name in tasks:
            say(f"collect: {name} under the nominal MPC")
            nominal = self.controller("nominal", settings, name, Path.cwd(), say)
            log = ManipulationLoop(settings, self.object_type, name, nominal, seed=seed,
                                   phase="collect").run(duration, say)
            keep = log.t_s >= settle_s
            data = TaskData(z=log.z[keep], y=log.y[keep], name=name, t=log.t_s[keep],
                            input_names=list(self.object_type.input_names),
                            output_names=list(self.object_type.output_names),
                            meta={"scenario": self.name, "controller": "nominal", "seed": seed,
                                  "task_fingerprint": load_task(name).fingerprint(),
                                  NOISE_META: noise_record(log.y[keep], log.y_true[keep])})
            path = Path(out_dir) / f"{name}.npz"
            data.save(path)
            files.append(str(path))
            say(f"collect: wrote {path} ({data.n_samples} samples)")
        return files

    def collect(self, options: CollectOptions) -> list[str]:
        settings = self.settings(options.overrides)
        out_dir = Path(options.out_dir) if options.out_dir else Path.cwd() / settings.tasks_dir
        tasks = options.tasks or list(settings.training_tasks)
        return self.collect_tasks(settings, tasks, out_dir, options.seed, say_function(options.quiet))

    # -- runs -------------------------------------------------------------------------
    def run(self, options: RunOptions) -> RunResult:
        """One closed-loop run: lockstep in this process, or with --record / realtime the node set
        (process_set.py), the summary and the PNG plots."""
        check_run_options(self, options)
        settings = self.run_settings(options.controller, options.overrides)
        say = say_function(options.quiet)
        task = options.task or settings.default_task
        duration = options.duration_s if options.duration_s is not None else settings.duration_s
        obj = self.object_type(settings)   # for the controller, the summary and the plots
        # (a learned model is trained here, before any node process starts)
        controller = self.controller(options.controller, settings, task, Path.cwd(), say, obj)
        say(f"{self.name}: controller {options.controller}, task {task}, {duration:.1f} s, mode {options.mode}")
        extra = {}
        if options.mode == "realtime" or options.record:
            from robot_stack.scenarios.b1_z1.process_set import run_process_set

            extra, log = run_process_set(self, settings, options, task, duration, say)
        else:
            loop = ManipulationLoop(settings, self.object_type, task, controller, seed=options.seed)
            log = loop.run(duration, say)
            log.caution = loop.planner.caution_log()
        summary = {"scenario": self.name, "controller": options.controller, "task": task, "seed": options.seed,
                   "mode": options.mode, "model_key": controller.error_model.info.get("training_key"),
                   **self.summarise(settings, log, obj), **extra}
        suffix = "" if not extra else f"_{options.mode}_nodes"   # the node set's runs beside the loop's
        if options.save_plots:
            folder = options.plots or os.path.join(settings.plots_dir, f"{options.controller}_{task}{suffix}")
            summary["plots"] = save_plots(obj, log, folder, f"{options.controller} on {task}")
        return RunResult(summary, log)

    def run_settings(self, controller: str, overrides: list[str] | tuple[str, ...] = ()) -> B1Z1ScenarioSettings:
        """The settings of a run of `controller`: the overrides the controller implies
        (`ManipulatedObject.controller_overrides`), then `overrides`; a cautious controller's
        adapter inflation ([mpc.cautious] inflation_level) as adaptation.inflation_level."""
        implied = list(self.object_type.controller_overrides(controller))
        settings = self.settings(implied + list(overrides))
        caution = getattr(getattr(settings, "mpc", None), "cautious", None)
        if implied and caution is not None and caution.inflation_level > 0:
            settings = self.settings(implied + [f"adaptation.inflation_level={caution.inflation_level!r}"]
                                     + list(overrides))
        load_gait(settings.walking, settings.ocp.T_s / settings.ocp.N)   # a bad gait or command: ConfigError now
        return settings

    def summarise(self, settings: B1Z1ScenarioSettings, log: LoopLog, obj: ManipulatedObject | None = None) -> dict:
        """The object's tracking and cost figures, the base height, the fall verdict and the loop
        statistics (`obj` an object of these settings if the caller has one)."""
        dz_base = np.abs(log.base_height_m - log.base_height0_m)
        tol = settings.closed_loop.fall_height_tolerance_m
        walking = {}
        if log.gait is not None:
            from robot_stack.scenarios.b1_z1.gait_log import gait_figures

            duration = float(log.t_s[-1]) if log.t_s.size else 0.0
            walking = gait_figures(log.gait, settings.walking.base_velocity, min(GAIT_WINDOW_S, 0.75 * duration))
        return {**(obj or self.object_type(settings)).summarise(log), "fell": bool(log.fell or dz_base.max() > tol),
                "base_height_error_max": float(dz_base.max()), **loop_statistics(log), **walking}
