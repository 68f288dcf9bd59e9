"""Write the paper's regression tasks (Sec. IV-A) as task-data files.

    python tools/paper_task_files.py [OUT_DIR] [--problem sinusoid|sin_exp] [--seed N]

Writes one `.npz` per training task (format: docs/task-data-format.md), so that
`robot-stack train configs/learning/paper_sinusoid.toml` has data before any
robot has collected its own.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from robot_stack.learning import paper_problems as pp


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/tasks/paper_sinusoid")
    parser.add_argument("--problem", choices=["sinusoid", "sin_exp"], default="sinusoid")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = (0.35, 0.65)
    if args.problem == "sinusoid":
        tasks, _ = pp.sinusoid_tasks(domain, args.seed)
    else:
        tasks, _ = pp.sin_exp_tasks(pp.sin_exp_parameters(15, args.seed), domain, args.seed)
    for i, t in enumerate(tasks):
        path = out / f"{i:02d}_{t.name.split('(')[0]}.npz"
        t.save(path)
        print(f"wrote {path} ({t.n_samples} samples, z = {t.input_names}, y = {t.output_names})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
