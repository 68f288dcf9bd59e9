"""`robot-stack report` on synthetic records in tmp_path: the bootstrap, the paired wins, the paper's
numbers in their cells, the ratios, the skip lines, the provenance and the PNGs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from robot_stack.cli import main
from robot_stack.experiments import ballbot_table4, load_table2, paper_numbers, report

SETTINGS = {"duration_s": None, "overrides": [], "config_hash": "abc123hash"}
COMMIT = "0123456789abcdef"


def _record(experiment: str, controller: str, task: str, seed: int, **figures) -> dict:
    return {"experiment": experiment, "controller": controller, "task": task, "seed": seed,
            "id": f"{controller}__{task}__seed{seed}", "duration_s": 6.0, "fell": False, **figures,
            "wall_s": 1.0, "settings": SETTINGS, "commit": COMMIT}


def _write(folder: Path, records: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "records.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records), encoding="utf-8")


def _table(text: str, caption: str, nth: int = 0) -> dict[str, list[str]]:
    """The rows (first cell -> the others) of the markdown table following the nth line starting with `caption`."""
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(caption)]
    rows = {}
    for line in lines[starts[nth] + 1:]:
        if line.startswith("|"):
            if not line.startswith("|---"):
                cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
                rows[cells[0]] = cells[1:]
        elif rows:
            break
    return rows


# regrets per seed (three seeds) of the Table II controllers on every task
TABLE2_REGRETS = {"nominal": (0.3, 0.4, 0.5), "offset": (0.2, 0.1, 0.3), "multitask": (0.05, 0.1, 0.3),
                  "singletask@load_constant": (0.0, 0.02, 0.01), "singletask@load_sin_w2": (0.2, 0.2, 0.2),
                  "singletask@load_sin_w6": (0.1, 0.6, 0.2)}


def _table2_records() -> list[dict]:
    records = []
    for task in load_table2.TASKS.values():
        for s in range(3):
            gt = 1.0 + 0.01 * s
            records.append(_record("load-table2", "ground_truth", task, s, closed_loop_cost=gt))
            for c, regrets in TABLE2_REGRETS.items():
                if not c.startswith("singletask@") or c == f"singletask@{task}" or task == "load_sin_w4":
                    records.append(_record("load-table2", c, task, s, closed_loop_cost=gt + regrets[s]))
    return records


def _all_records() -> dict[str, list[dict]]:
    """Synthetic records of every experiment."""
    out = {"load-table2": _table2_records()}
    t3 = []
    for task, ab in (("sin_exp_a6.00_b-8.00", (6.0, -8.0)), ("sin_exp_a1.00_b1.00", (1.0, 1.0))):
        for s in range(5):
            for i, c in enumerate(("ground_truth", "nominal", "multitask6", "multitask9", "nn9", "nn20")):
                t3.append(_record("load-table3", c, task, s, a=ab[0], b=ab[1], closed_loop_cost=1.0 + i * 0.1 + s))
    out["load-table3"] = t3
    ts = []
    for s in range(3):
        ts.append(_record("load-training-seeds", "ground_truth", "load_constant", s, table=2, closed_loop_cost=1.0))
        ts += [_record("load-training-seeds", "multitask", "load_constant", s, table=2, training_seed=k,
                       closed_loop_cost=1.0 + 0.01 * (k + 1)) for k in range(5)]
    out["load-training-seeds"] = ts
    bb = []
    for s in range(4):
        for c, ee, joint in (("ground_truth", 0.01, 0.0), ("nominal", 0.08, 0.3), ("offset", 0.05, 0.2),
                             ("multitask", 0.02, 0.05 + 0.01 * s)):
            bb.append(_record("ballbot-table4", c, "test", s, final_ee_error=ee + 0.001 * s,
                              joint_rmse_vs_ground_truth=joint))
    out["ballbot-table4"] = bb
    door = []
    for task in ("door_free", "door_friction_1p6kg", "door_human"):
        for s in range(3):
            for c, rmse in (("nominal", 3.0), ("multitask", 1.0 + s), ("singletask", 2.0)):
                door.append(_record("door-friction-human", c, task, s, tracking_rmse_deg=rmse,
                                    ee_force_max=50.0 if c == "singletask" else 30.0))
    out["door-friction-human"] = door
    out["door-spring"] = [_record("door-spring", c, "door_spring", s, k_rate_late=rate * (s + 1), k_norm_final=1.0,
                                  tracking_rmse_deg=2.0, late_s=2.0)
                          for c, rate in (("multitask", 0.01), ("offset", 0.5)) for s in range(3)]
    return out


def test_bootstrap_interval_is_the_exact_bootstrap_distributions_quantiles():
    # the median of n (odd) draws with replacement from x_(1) < ... < x_(n) is <= x_(k) iff at least
    # (n + 1) / 2 draws are among the k smallest: P = P(Binomial(n, k / n) >= (n + 1) / 2)
    x = np.array([0.3, -1.2, 4.0, 2.5, 0.9, 7.1, 1.4])
    n = x.size
    cdf = stats.binom.sf((n + 1) // 2 - 1, n, np.arange(1, n + 1) / n)
    xs = np.sort(x)
    exact_low, exact_high = xs[np.argmax(cdf >= 0.025)], xs[np.argmax(cdf >= 0.975)]
    ci = report.bootstrap_median(x)
    assert ci.median == pytest.approx(np.median(x)) and ci.n == n
    assert (ci.low, ci.high) == (exact_low, exact_high)
    assert (exact_low, exact_high) == (xs[1], xs[5])       # and not the sample's range


def test_bootstrap_interval_agrees_with_scipy():
    x = np.linspace(0.0, 1.0, 15) ** 2
    ours = report.bootstrap_median(x)
    ref = stats.bootstrap((x,), np.median, n_resamples=2000, method="percentile", confidence_level=0.95,
                          random_state=np.random.default_rng(7)).confidence_interval
    spacing = np.max(np.diff(np.sort(x)))      # the two RNG streams may land one order statistic apart
    assert abs(ours.low - ref.low) <= spacing and abs(ours.high - ref.high) <= spacing
    assert ours.low < ours.median < ours.high


def test_bootstrap_is_reproducible_and_ignores_missing_values():
    a = report.bootstrap_median([1.0, 5.0, 2.0, None, float("nan"), 9.0, 3.0])
    assert a == report.bootstrap_median([1.0, 5.0, 2.0, 9.0, 3.0]) and a.n == 5
    assert report.bootstrap_median([2.0] * 4) == report.Interval(2.0, 2.0, 2.0, 4)
    assert report.bootstrap_median([]).text() == "-"


def test_paired_wins_counted_by_hand(tmp_path):
    mine, theirs = (1.0, 2.0, 3.0, 4.0, 5.0, 1.0), (2.0, 1.0, 4.0, 4.0, 6.0)   # seed 5: no baseline run
    records = [_record("load-table2", "multitask", "load_sin_w2", s, closed_loop_cost=v) for s, v in enumerate(mine)]
    records += [_record("load-table2", "nominal", "load_sin_w2", s, closed_loop_cost=v) for s, v in enumerate(theirs)]
    records += [_record("load-table2", "ground_truth", "load_sin_w2", s, closed_loop_cost=0.5) for s in range(6)]
    # seeds 0, 2, 4 won, 1 lost, 3 tied
    assert report.paired_wins(records, "multitask", "nominal", "closed_loop_cost") == report.Pairs(3, 1, 5)
    assert report.Pairs(3, 1, 5).text() == "3 of 5 (1 tied)"
    _write(tmp_path / "load-table2", records)
    text = report.write(tmp_path)[0].read_text()
    wins = _table(text, "Multi-task's closed-loop cost lower")
    assert wins["multi-task vs nominal"] == ["3 of 5 (1 tied)", "3 of 5 (1 tied)"]


def test_table2_paper_numbers_beside_ours_and_the_ratios(tmp_path):
    _write(tmp_path / "load-table2", _table2_records())
    text = report.write(tmp_path)[0].read_text()
    values = _table(text, "Median closed-loop cost regret")
    # columns: Task 1 ours, Task 1 paper, Task 2 ours, Task 2 paper, ... Task 4 paper
    assert values["nominal"][1::2] == ["0.3029", "0.2341", "0.3730", "0.5517"]
    assert values["single-task (1)"][1::2] == ["0.0049", "-", "-", "0.1477"]
    assert values["single-task (2)"][1::2] == ["-", "0.1100", "-", "0.1681"]
    assert values["single-task (3)"][1::2] == ["-", "-", "0.2412", "0.1956"]
    assert values["offset"][1::2] == ["0.0049", "0.1013", "0.4328", "0.1476"]
    assert values["multi-task"][1::2] == ["0.0047", "0.0401", "0.3313", "0.1546"]
    assert values["nominal"][0].startswith("0.4000 [") and values["nominal"][0].endswith("] (3)")
    assert values["single-task (1)"][2] == "-"           # it runs on Task 1 and 4 only
    ratios = _table(text, "Regret over nominal's")
    assert "nominal" not in ratios
    # ours: median regret 0.1 / nominal's 0.4; the paper's: 0.0047 / 0.3029
    assert ratios["multi-task"][0] == f"{0.1 / 0.4:.3f}" and ratios["multi-task"][1] == f"{0.0047 / 0.3029:.3f}"
    assert ratios["single-task (3)"][4:6] == [f"{0.2 / 0.4:.3f}", f"{0.2412 / 0.3730:.3f}"]
    task4 = _table(text, "Task 4 (unseen)")
    assert task4["multi-task"] == ["[0.0500, 0.3000] (width 0.2500)", "[0.1434, 0.1603] (width 0.0169)"]


def test_table3_and_table4_paper_columns(tmp_path):
    records = _all_records()
    _write(tmp_path / "load-table3", records["load-table3"])
    _write(tmp_path / "ballbot-table4", records["ballbot-table4"])
    text = report.write(tmp_path)[0].read_text()
    t3 = _table(text, "Task `sin_exp_a6.00_b-8.00`")
    assert t3["multi-task (9)"][3:6] == ["0.0212", "0.0189", "0.0240"]
    assert t3["neural network (20)"][3:6] == ["0.1901", "0.1915", "0.1890"]
    assert t3["nominal"][3:6] == ["4.1716", "-", "-"]
    # regret of controller i is 0.1 i on every seed: ratio over nominal's (i = 1) is i
    assert t3["multi-task (9)"][0].startswith("0.3000 [0.3000, 0.3000] (5)")
    assert t3["multi-task (9)"][6:8] == ["3.000", f"{0.0212 / 4.1716:.3f}"]
    other = _table(text, "Task `sin_exp_a1.00_b1.00`")
    assert other["multi-task (9)"][3:6] == ["-", "-", "-"] and other["multi-task (9)"][7] == "-"
    t4 = _table(text, "Median final end-effector error")
    assert [t4[c][1] for c in ("ground truth", "multi-task", "nominal", "offset")] == ["0.0167", "0.0182", "0.0765", "-"]
    assert t4["multi-task"][2] == f"{0.0215 / 0.0815:.3f}" and t4["multi-task"][3] == f"{0.0182 / 0.0765:.3f}"
    assert _table(text, "Multi-task's joint RMSE")["multi-task vs nominal"] == ["4 of 4", "4 of 4"]


def test_missing_experiments_get_the_command_that_produces_them(tmp_path, monkeypatch):
    _write(tmp_path / "load-table2", _table2_records())
    text = report.write(tmp_path)[0].read_text()
    assert "## Table II" in text and "## Fig. 8" not in text
    assert (f"- `door-spring`: no records in `{tmp_path / 'door-spring'}`; "
            f"`robot-stack experiment door-spring --out {tmp_path / 'door-spring'}` produces them") in text
    assert "- `load-table2`: no records" not in text
    monkeypatch.chdir(tmp_path)                       # the default folder: the plain command
    _write(Path("docs/results/load-table2"), _table2_records())
    assert main(["report"]) == 0
    text = Path("docs/results/report.md").read_text()
    assert "- `ballbot-table4`: no records in `docs/results/ballbot-table4`; " \
           "`robot-stack experiment ballbot-table4` produces them" in text


def test_every_section_its_pngs_and_provenance(tmp_path):
    results = tmp_path / "results"
    for name, records in _all_records().items():
        _write(results / name, records)
    (results / "load-table2" / "load-table2.md").write_text(
        "# load-table2\n\n| table |\n\n- records: `records.jsonl` (1 runs)\n"
        "- command: `robot-stack experiment load-table2 --seeds 3`\n- date: D UTC\n"
        "- machine: some cpu | 2 cores\n- commit: 0123456789abcdef\n", encoding="utf-8")
    out = tmp_path / "elsewhere" / "r.md"
    assert main(["report", str(results), "--out", str(out)]) == 0
    text = out.read_text()
    pngs = sorted(p.name for p in out.parent.glob("*.png"))
    assert pngs == ["report_ballbot-table4_joint_rmse.png", "report_door-friction-human_tracking_rmse.png",
                    "report_load-table2_regret.png", "report_load-table3_regret.png"]
    for name in pngs:
        assert (out.parent / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({name})" in text
    assert not list(results.glob("*.png")) and not (results / "report.md").exists()
    for title in ("## Table II", "## Table III", "## Tables II and III over training seeds", "## Table IV",
                  "## Figs. 5-7", "## Fig. 8"):
        assert title in text
    assert "Not in this report" in text and "- `ballbot-sigma-q`: no records" in text
    assert "- command: `robot-stack experiment load-table2 --seeds 3`" in text
    assert "- date: D UTC" in text and "- machine: some cpu | 2 cores" in text
    assert text.count("- config hash: `abc123hash`") == 6 and text.count(f"- commit: `{COMMIT}`") == 6
    # the other sweeps have no .md yet
    assert text.count("- command, date, machine: unknown (not in `") == 5
    door = _table(text, "Door-angle tracking RMSE")
    assert door["multi-task"][0] == "2.00 [1.00, 3.00] (3)"
    assert _table(text, "Multi-task's tracking RMSE")["multi-task vs nominal"] == [*["2 of 3 (1 tied)"] * 3,
                                                                                     "6 of 9 (3 tied)"]
    spring = _table(text, "Rate of change")
    assert spring["offset"][1] == f"{0.5 / 0.01:.3f}"
    seeds = _table(text, "Per training seed")
    # training seed k's regret is 0.01 (k + 1): median 0.03, range [0.01, 0.05]; the paper's 0.0047
    assert seeds["multi-task (E = 3), Table II"][:4] == ["load_constant", "0.0047", "0.0300 [0.0100, 0.0500]", "5"]
    assert seeds["multi-task (E = 3), Table II"][5] == f"{0.03 / 0.4:.3f}"   # load-table2's nominal: 0.4


def test_paper_numbers_match_the_experiment_modules():
    assert paper_numbers.TABLE4_FINAL_EE_M == ballbot_table4.PAPER_FINAL_EE_M
    assert paper_numbers.TABLE2_TASKS == load_table2.TASKS
    assert set(paper_numbers.TABLE2) <= set(load_table2.CONTROLLERS)


def test_report_of_a_missing_folder_is_an_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "is not a folder" in capsys.readouterr().err
