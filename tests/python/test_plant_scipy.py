"""The nonlinear plant of `balancebot sim` against an independent scipy integration of eq. 1-2.

The reference model below is written from the paper (eq. 1-2, Table 1) in the paper's own
coordinates -- angle theta_p from the hanging position, upright at pi -- with the two corrections
of docs/model.md (voltage term of eq. 2 without 1/r; 1/alpha on the theta_p^2 term of eq. 1).
Only the output is mapped to the project convention (theta = pi - theta_p), so the test also
checks that mapping. Each zero-order-hold interval of the input is integrated with DOP853 at
rtol = atol = 1e-12; the simulator's fixed-step RK4 (1 ms) must agree to 1e-6 on every state.
"""
import csv
import math

import numpy as np
from scipy.integrate import solve_ivp

# Table 1
KM, KE = 0.3674, 0.7661  # N*m/A, V*s/rad
MP, MW = 1.5, 0.2  # kg
RA, R, L, G = 14.0, 0.06, 0.05, 9.81  # ohm, m, m, m/s^2
IW, IP = 0.00036, 0.003278  # kg*m^2
ALPHA = 2 * MW + 2 * IW / R**2 + MP
BETA = MP * L**2 + IP

DT_S = 0.001
DURATION_S = 0.46
INITIAL_TILT_RAD = 0.01  # forward lean, project convention
TOLERANCE = 1e-6


def paper_rhs(_t, y, va):
    """Eq. 1-2 (consistent form) in the paper's coordinates y = (x, x_dot, theta_p, theta_p_dot).

    Eq. 1: x_dd = -2KmKe/(Ra r^2 alpha) x_d - MpL/alpha th_dd cos th + 2Km/(Ra r alpha) Va
                  + MpL/alpha th_d^2 sin th
    Eq. 2: th_dd = 2KmKe/(Ra r beta) x_d - MpL/beta x_dd cos th - 2Km/(Ra beta) Va
                  - MpgL/beta sin th
    Both are linear in (x_dd, th_dd); solve the 2x2 system.
    """
    _x, xd, th, thd = y
    c, s = math.cos(th), math.sin(th)
    mass = np.array([[1.0, MP * L / ALPHA * c], [MP * L / BETA * c, 1.0]])
    rhs = np.array(
        [
            -2 * KM * KE / (RA * R**2 * ALPHA) * xd
            + 2 * KM / (RA * R * ALPHA) * va
            + MP * L / ALPHA * thd**2 * s,
            2 * KM * KE / (RA * R * BETA) * xd
            - 2 * KM / (RA * BETA) * va
            - MP * G * L / BETA * s,
        ]
    )
    xdd, thdd = np.linalg.solve(mass, rhs)
    return [xd, xdd, thd, thdd]


def to_paper(x, xd, theta, theta_d):
    return [x, xd, math.pi - theta, -theta_d]


def from_paper(y):
    return [y[0], y[1], math.pi - y[2], -y[3]]


def voltage_profile(t):
    """A few volts: a backward step that reverses the initial forward lean, a forward step, then
    a sine. Open loop the upright plant diverges (pole at +13.8 rad/s), so the span is short:
    the body leans forward, is pulled back through upright, and ends near -0.8 rad."""
    if t < 0.05:
        return 0.0
    if t < 0.15:
        return -2.0
    if t < 0.25:
        return 1.0
    return 0.8 * math.sin(2 * math.pi * 4.0 * (t - 0.25))


def reference_trajectory(times, voltages, initial):
    y = to_paper(*initial)
    states = [from_paper(y)]
    for k in range(len(times) - 1):
        sol = solve_ivp(
            paper_rhs,
            (times[k], times[k + 1]),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            args=(voltages[k],),
        )
        assert sol.success, sol.message
        y = sol.y[:, -1]
        states.append(from_paper(y))
    return np.array(states)


def test_reference_model_is_consistent_with_model_notes():
    """The numpy model's Jacobian at upright is docs/model.md's A, B with the tilt flipped (paper tilt phi)."""
    up = np.array([0.0, 0.0, math.pi, 0.0])
    f0 = np.array(paper_rhs(0, up, 0.0))
    a = np.zeros((4, 4))
    for j in range(4):
        h = np.zeros(4)
        h[j] = 1e-6
        a[:, j] = (np.array(paper_rhs(0, up + h, 0.0)) - np.array(paper_rhs(0, up - h, 0.0))) / 2e-6
    b = (np.array(paper_rhs(0, up, 1e-6)) - np.array(paper_rhs(0, up, -1e-6))) / 2e-6
    assert np.allclose(f0, 0.0, atol=1e-12)
    assert np.allclose(a[1], [0, -3.09136, 6.04143, 0], atol=1e-4)
    assert np.allclose(a[3], [0, 62.36526, 169.16015, 0], atol=1e-4)
    assert np.allclose(b, [0, 0.24211, 0, -4.88437], atol=1e-4)
    eig = np.sort(np.linalg.eigvals(a).real)
    assert np.allclose(eig, sorted([0, -11.03238, -5.89442, 13.83544]), atol=1e-4)


def test_nonlinear_plant_matches_scipy(balancebot, tmp_path):
    n = int(round(DURATION_S / DT_S))
    times = [k * DT_S for k in range(n + 1)]
    voltages = [voltage_profile(t) for t in times]
    input_csv = tmp_path / "input.csv"
    output_csv = tmp_path / "output.csv"
    with input_csv.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "voltage"])
        for t, v in zip(times, voltages):
            w.writerow([repr(t), repr(v)])

    balancebot(
        "sim",
        "--controller", "open-loop",
        "--plant", "nonlinear",
        "--input-csv", input_csv,
        "--output-csv", output_csv,
        # pin what the comparison assumes, whatever the preset says; no disturbance
        "--scenario", "quiet",
        "--param", f"plant_sim.initial_state.tilt_rad:={INITIAL_TILT_RAD!r}",
        "--param", "plant_sim.integration_step_s:=0.001",
        "--param", "plant_sim.voltage_saturation:=false",
        "--param", "plant_sim.viscous_friction_n_s_per_m:=0.0",
    )

    with output_csv.open(newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames[:6] == ["t", "x", "x_dot", "theta", "theta_dot", "voltage"], reader.fieldnames
        rows = list(reader)
    assert len(rows) == len(times), (len(rows), len(times))
    got_t = np.array([float(r["t"]) for r in rows])
    got = np.array([[float(r[k]) for k in ("x", "x_dot", "theta", "theta_dot")] for r in rows])
    got_v = np.array([float(r["voltage"]) for r in rows])
    assert np.allclose(got_t, times, atol=1e-9)
    # the voltage column is the one applied during [t, t + dt); the last row's is never applied
    assert np.allclose(got_v[:-1], voltages[:-1], atol=1e-12)

    want = reference_trajectory(times, voltages, (0.0, 0.0, INITIAL_TILT_RAD, 0.0))
    # the run must be nonlinear enough to matter, lean both ways, and stay on the upper half
    peak_tilt = np.max(np.abs(want[:, 2]))
    assert 0.5 < peak_tilt < math.pi / 2, peak_tilt
    assert np.max(want[:, 2]) > 0.0 > np.min(want[:, 2])
    assert np.all(np.isfinite(got))
    diff = np.max(np.abs(got - want), axis=0)
    assert np.all(diff < TOLERANCE), f"max |difference| per state (x, x_dot, theta, theta_dot): {diff}"
