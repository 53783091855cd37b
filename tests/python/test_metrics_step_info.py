"""`balancebot metrics --step` gives python-control's `step_info` on the same arrays."""
import csv
import json
import math

import control
import pytest

# python-control's step_info keys, and ours (StepInfo serialised by the CLI)
KEYS = {
    "RiseTime": "rise_time_s",
    "SettlingTime": "settling_time_s",
    "SettlingMin": "settling_min",
    "SettlingMax": "settling_max",
    "Overshoot": "overshoot_percent",
    "Undershoot": "undershoot_percent",
    "Peak": "peak",
    "PeakTime": "peak_time_s",
    "SteadyStateValue": "steady_state_value",
}

SYSTEMS = {
    # python-control's documented step_info example: non-minimum phase, undershoot and overshoot
    "golden": ([-1, 1], [1, 1, 1]),
    "well-damped-2nd-order": ([4], [1, 2.8, 4]),
    "overdamped-3rd-order": ([6], [1, 6, 11, 6]),
    "large-overshoot": ([25], [1, 1, 25]),
    "negative-dc-gain": ([-2], [1, 2, 1]),
}


def step_response(name):
    """The step response on python-control's own default time grid, and the DC gain."""
    num, den = SYSTEMS[name]
    sys = control.tf(num, den)
    t, y = control.step_response(sys)
    return t, y, float(sys.dcgain())


def write_csv(path, t, y):
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["t", "y"])
        for ti, yi in zip(t, y):
            # repr round-trips every float exactly, so both sides see identical arrays
            writer.writerow([repr(float(ti)), repr(float(yi))])


def cli_step_info(balancebot, path, yfinal=None):
    args = ["metrics", "--input-csv", path, "--signal", "y", "--step"]
    if yfinal is not None:
        args += ["--yfinal", repr(yfinal)]
    return json.loads(balancebot(*args).stdout)


def assert_same(ours, theirs):
    assert set(ours) == set(KEYS.values()), ours
    for key, our_key in KEYS.items():
        want = float(theirs[key])
        got = ours[our_key]
        if math.isnan(want):
            assert got is None, f"{our_key}: python-control gives NaN, we give {got}"
        else:
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9), f"{our_key}: {got} vs {want}"


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_step_info_matches_python_control(balancebot, tmp_path, name):
    t, y, dcgain = step_response(name)
    path = tmp_path / f"{name}.csv"
    write_csv(path, t, y)
    ours = cli_step_info(balancebot, path, yfinal=dcgain)
    assert_same(ours, control.step_info(y, t, yfinal=dcgain))


def test_step_info_without_yfinal_uses_the_last_sample(balancebot, tmp_path):
    t, y, _ = step_response("golden")
    path = tmp_path / "golden.csv"
    write_csv(path, t, y)
    assert_same(cli_step_info(balancebot, path), control.step_info(y, t))


def test_golden_numbers_to_the_printed_digits(balancebot, tmp_path):
    t, y, dcgain = step_response("golden")
    path = tmp_path / "golden.csv"
    write_csv(path, t, y)
    ours = cli_step_info(balancebot, path, yfinal=dcgain)
    # python-control's docstring prints these with f"{v:3.4}"
    printed = {
        "rise_time_s": "1.256",
        "settling_time_s": "9.071",
        "overshoot_percent": "20.85",
        "undershoot_percent": "27.88",
        "peak": "1.208",
        "peak_time_s": "4.187",
    }
    for key, digits in printed.items():
        assert f"{ours[key]:3.4}" == digits, f"{key}: {ours[key]}"
