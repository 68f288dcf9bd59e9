"""The reference paper's published numbers (its results section), as data, keyed like our records.

Controller and task names are those of the experiment modules (load_table2, load_table3,
ballbot_table4), so that a paper cell sits beside the record cells it compares with. A value
missing from a mapping is a '-' in the paper. The paper gives no numbers for its door figures
(Figs. 5-8, hardware experiments) nor for the ballbot box plot (Fig. 4): only claims, listed in
CLAIMS.
"""

from __future__ import annotations

#: noise realisations behind each of the paper's tables and the ballbot box plot
PAPER_SEEDS = 100

# -- Table II: load, sinusoidal disturbance; median closed-loop cost regret vs ground truth -------
#: the paper's task number -> our task name (Task 4 is unseen in training)
TABLE2_TASKS: dict[str, str] = {"1": "load_constant", "2": "load_sin_w2", "3": "load_sin_w6", "4": "load_sin_w4"}
TABLE2: dict[str, dict[str, float]] = {
    "nominal": {"load_constant": 0.3029, "load_sin_w2": 0.2341, "load_sin_w6": 0.3730, "load_sin_w4": 0.5517},
    "singletask@load_constant": {"load_constant": 0.0049, "load_sin_w4": 0.1477},
    "singletask@load_sin_w2": {"load_sin_w2": 0.1100, "load_sin_w4": 0.1681},
    "singletask@load_sin_w6": {"load_sin_w6": 0.2412, "load_sin_w4": 0.1956},
    "offset": {"load_constant": 0.0049, "load_sin_w2": 0.1013, "load_sin_w6": 0.4328, "load_sin_w4": 0.1476},
    "multitask": {"load_constant": 0.0047, "load_sin_w2": 0.0401, "load_sin_w6": 0.3313, "load_sin_w4": 0.1546},
}
#: Sec. IV-A text on Task 4: the range [min, max] of the regret over the noise realisations
#: ("both single-task MPC (1) and offset compensation belong to [0.1397, 0.3443]")
TABLE2_TASK4_RANGE: dict[str, tuple[float, float]] = {
    "singletask@load_constant": (0.1397, 0.3443),
    "offset": (0.1397, 0.3443),
    "multitask": (0.1434, 0.1603),
}

# -- Table III: load, sin + exp disturbance, test task (a, b) = (6, -8) --------------------------
TABLE3_TEST_AB: tuple[float, float] = (6.0, -8.0)
#: controller -> (median, 75 % quantile, 25 % quantile) of the regret; None: '-' in the paper.
#: As printed: multi-task (9) has its 75 % quantile below its median and its 25 % above.
TABLE3: dict[str, tuple[float, float | None, float | None]] = {
    "nominal": (4.1716, None, None),
    "multitask6": (0.6951, 0.7281, 0.3620),
    "multitask9": (0.0212, 0.0189, 0.0240),
    "nn9": (0.1974, 0.1981, 0.1969),
    "nn20": (0.1901, 0.1915, 0.1890),
}

# -- Table IV: ballbot, median final end-effector tracking error [m] -----------------------------
TABLE4_FINAL_EE_M: dict[str, float] = {"ground_truth": 0.0167, "multitask": 0.0182, "nominal": 0.0765}

#: experiment -> what the paper claims from its table or figure (one line each)
CLAIMS: dict[str, str] = {
    "load-table2": "Task 1: every method beats nominal; Task 2: multi-task best; Task 3: single-task (3) best; "
                   "Task 4: multi-task's regret range narrower than single-task (1)'s and offset's.",
    "load-table3": "With the same number of features multi-task and neural network perform comparably; "
                   "multi-task (9) has the lowest regret; 20 network features do not improve on 9.",
    "load-training-seeds": "(our extension: the paper trains each model once and reports one number per row)",
    "door-friction-human": "Figs. 5, 6: the multi-task tracking error is consistently lower than nominal's on every "
                           "friction task, and it rejects the human pushes; Fig. 7: single-task is more aggressive "
                           "(larger end-effector force) than multi-task.",
    "door-spring": "Fig. 8: on the unseen spring door the multi-task K settles while the offset's bias diverges.",
    "ballbot-table4": "Fig. 4: multi-task has the smallest joint RMSE vs ground truth; Table IV: its final "
                      "end-effector error is close to ground truth's, nominal's is large.",
    "ballbot-sigma-q": "(our tuning sweep on training trajectories: no counterpart in the paper)",
}
