"""The machine description printed beside benchmark figures and stored in recordings."""

from robot_stack.machine import _reference_work, machine_info, machine_line, reference_work_us


def test_reference_work_is_the_fixed_workload_and_is_timed():
    # 0.5 * (0 + ... + 199) from the Python loop, plus one per finite check of the numpy part
    assert _reference_work() == 0.5 * 199 * 200 / 2 + 20
    t = reference_work_us(repeats=5)
    assert 1.0 < t < 1e6  # microseconds: a real, bounded measurement


def test_machine_info_and_line_carry_the_reference_time():
    m = machine_info()
    assert m["reference_work_us"] > 0 and m["cores"] >= 1
    line = machine_line()
    assert line.startswith("machine:") and "reference work" in line and " us " in line
