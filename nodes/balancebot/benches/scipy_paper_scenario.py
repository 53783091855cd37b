"""The paper scenario integrated with scipy, side by side with balancebot's in-process runner.

Same scenario as `cargo bench -p balancebot --bench paper_scenario`: the Table-1 nonlinear plant
(eq. 1-2, consistent form), 12 V saturation, the `nonlinear-12v` preset's LQR gain (read from
`balancebot model --json`), 1 kHz control with a zero-order hold, and the paper impulse (1.05 N
forward push on the body for 0.2 s at t = 1 s), 10 s. scipy integrates each 1 ms hold interval
with `solve_ivp` (RK45, rtol 1e-6, atol 1e-9). The script first runs the Rust benchmark, then
times the scipy runs, prints both medians and the ratio, and checks that both give the same
trajectory (max |theta| difference against `balancebot sim --output-csv`).

Run from the repository root:  .venv/bin/python nodes/balancebot/benches/scipy_paper_scenario.py
"""
import argparse
import csv
import json
import math
import pathlib
import re
import statistics
import subprocess
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

REPO = pathlib.Path(__file__).resolve().parents[3]
BIN = REPO / "target" / "release" / "balancebot"

# Table 1
KM, KE, MP, MW, RA, R, L, G, IW, IP = 0.3674, 0.7661, 1.5, 0.2, 14.0, 0.06, 0.05, 9.81, 0.00036, 0.003278
ALPHA = 2 * MW + 2 * IW / R**2 + MP
BETA = MP * L**2 + IP
PERIOD_S, DURATION_S, LIMIT_V = 0.001, 10.0, 12.0
PUSH_N, PUSH_START_S, PUSH_S = 1.05, 1.0, 0.2


def rhs(_t, y, va, force_n):
    """Eq. 1-2 in the paper's coordinates (theta_p from hanging), push F at the centre of mass."""
    _x, xd, th, thd = y
    c, s = math.cos(th), math.sin(th)
    a = MP * L / ALPHA * c
    b = MP * L / BETA * c
    f1 = -2 * KM * KE / (RA * R**2 * ALPHA) * xd + 2 * KM / (RA * R * ALPHA) * va + MP * L / ALPHA * thd**2 * s + force_n / ALPHA
    f2 = 2 * KM * KE / (RA * R * BETA) * xd - 2 * KM / (RA * BETA) * va - MP * G * L / BETA * s + force_n * L * c / BETA
    det = 1.0 - a * b
    return [xd, (f1 - a * f2) / det, thd, (f2 - b * f1) / det]


def scipy_run(gain):
    y = np.array([0.0, 0.0, math.pi, 0.0])
    periods = round(DURATION_S / PERIOD_S)
    tilts = []
    for k in range(periods + 1):
        t = k * PERIOD_S
        state = np.array([y[0], y[1], math.pi - y[2], -y[3]])  # project convention
        tilts.append(state[2])
        if k == periods:
            break
        va = float(np.clip(-gain @ state, -LIMIT_V, LIMIT_V))
        force = PUSH_N if PUSH_START_S - 1e-9 <= t < PUSH_START_S + PUSH_S - 1e-9 else 0.0
        sol = solve_ivp(rhs, (t, t + PERIOD_S), y, method="RK45", rtol=1e-6, atol=1e-9, args=(va, force))
        y = sol.y[:, -1]
    return np.array(tilts)


def rust_lqr_median_ms(runs):
    out = subprocess.run(
        ["cargo", "bench", "-q", "-p", "balancebot", "--bench", "paper_scenario", "--", "--runs", str(runs)],
        cwd=REPO, check=True, capture_output=True, text=True,
    ).stdout
    row = re.search(r"^\| lqr \| ([0-9.]+) \|", out, re.M)
    return float(row.group(1)), out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scipy-runs", type=int, default=3)
    parser.add_argument("--rust-runs", type=int, default=200)
    args = parser.parse_args()
    model = json.loads(subprocess.run([BIN, "model", "--plant", "nonlinear", "--json"], check=True, capture_output=True, text=True).stdout)
    gain = np.array(model["lqr"]["k"])
    rust_ms, table = rust_lqr_median_ms(args.rust_runs)
    print(table.strip())
    times, tilts = [], None
    for _ in range(args.scipy_runs):
        start = time.perf_counter()
        tilts = scipy_run(gain)
        times.append(time.perf_counter() - start)
    scipy_ms = statistics.median(times) * 1e3
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "lqr.csv"
        subprocess.run([BIN, "sim", "--controller", "lqr", "--plant", "nonlinear", "--output-csv", path], check=True, capture_output=True)
        with open(path) as f:
            ours = np.array([float(row["theta"]) for row in csv.DictReader(f)])
    print(f"\nscipy solve_ivp (RK45, rtol 1e-6, atol 1e-9), LQR: median {scipy_ms:.1f} ms/run over {args.scipy_runs} runs "
          f"(min {min(times)*1e3:.1f}, max {max(times)*1e3:.1f})")
    print(f"balancebot in-process, LQR: median {rust_ms:.3f} ms/run over {args.rust_runs} runs")
    print(f"ratio scipy / balancebot: {scipy_ms / rust_ms:.0f}x")
    print(f"same scenario: max |theta_scipy - theta_balancebot| = {np.max(np.abs(tilts - ours)):.2e} rad "
          f"(peak |theta| {np.max(np.abs(ours)):.4f} rad)")


if __name__ == "__main__":
    main()
