"""`balancebot margins --json` against python-control: the loop broken at the plant input, its
frequency response (`freqresp`), every gain and phase crossover and the headline margins
(`stability_margins`), the closed-loop poles, and the delay margin against Padé-approximated
delays."""
import json

import numpy as np
import pytest

control = pytest.importorskip("control")

RTOL = 1e-6


def margins_json(balancebot, *args):
    return json.loads(balancebot("margins", "--json", *args).stdout)


CASES = {
    # the shipped tuned preset on the Table-1 plant: all five controllers
    "nonlinear-12v": [],
    # a PD with an integral term (a controller state, a double integrator in the loop)
    "pd-with-integral": ["--controllers", "pd,smc", "-p", "controller.pd.ki:=40.0"],
    # other LQR weights, and the discrete LQR
    "lqr-weights": ["--controllers", "lqr", "-p", "controller.lqr.q_diagonal:=[10.0,1.0,50.0,2.0]", "-p", "controller.lqr.r:=0.3"],
    "lqr-discrete": ["--controllers", "lqr,mpc", "-p", "controller.lqr.discrete:=true"],
    # the paper's eq. 5 plant: the controllers whose closed loop is strictly stable there
    "paper-linear": ["--plant", "paper-linear", "--controllers", "lqr,mpc"],
}


def loop_of(c):
    a = np.array(c["loop_a"], dtype=float)
    b = np.array(c["loop_b"], dtype=float).reshape(-1, 1)
    cc = np.array(c["loop_c"], dtype=float).reshape(1, -1)
    return control.ss(a, b, cc, 0.0)


def controllers(balancebot, case):
    data = margins_json(balancebot, *CASES[case])
    assert data["controllers"]
    return data, data["controllers"]


@pytest.mark.parametrize("case", sorted(CASES))
def test_frequency_response_matches_freqresp(balancebot, case):
    _, cs = controllers(balancebot, case)
    for c in cs:
        points = c["frequency_response"]
        omega = np.array([p["omega_rad_s"] for p in points])
        ours = np.array([complex(p["re"], p["im"]) for p in points])
        response = control.frequency_response(loop_of(c), omega)
        theirs = np.asarray(response.complex).ravel()
        np.testing.assert_allclose(ours, theirs, rtol=RTOL, atol=0, err_msg=c["controller"])


def test_static_loops_are_gain_times_plant(balancebot):
    """For a static law, the loop we build is K·(sI − A)⁻¹·B of the linearised plant."""
    data, cs = controllers(balancebot, "nonlinear-12v")
    a = np.array(data["plant_a"])
    b = np.array(data["plant_b"]).reshape(4, 1)
    for c in cs:
        if c["k"] is None:
            continue
        reference = control.ss(a, b, np.array(c["k"]).reshape(1, 4), 0.0)
        omega = np.logspace(-2, 3, 50)
        ours = np.asarray(control.frequency_response(loop_of(c), omega).complex).ravel()
        theirs = np.asarray(control.frequency_response(reference, omega).complex).ravel()
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, err_msg=c["controller"])


@pytest.mark.parametrize("case", sorted(CASES))
def test_margins_match_stability_margins(balancebot, case):
    _, cs = controllers(balancebot, case)
    for c in cs:
        name = c["controller"]
        m = c["margins"]
        loop = loop_of(c)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
        assert m["gain_margin"] == pytest.approx(gm, rel=RTOL), name
        assert m["gain_margin_omega_rad_s"] == pytest.approx(wpc, rel=RTOL), name
        assert m["phase_margin_deg"] == pytest.approx(pm, rel=RTOL), name
        assert m["phase_margin_omega_rad_s"] == pytest.approx(wgc, rel=RTOL), name

        gms, pms, _, w180, wc, _ = control.stability_margins(loop, returnall=True)
        # every phase crossover with a finite gain margin (ω = 0 counts when L(0) is finite);
        # python-control's polynomial roots also find the phase approaching −180° where |L| is
        # at the rounding level (|L| < 1e-6, e.g. at 3e9 rad/s for the SMC): not a crossing
        keep = np.isfinite(gms) & (gms > 0) & (gms < 1e6)
        theirs = sorted(zip(np.asarray(w180)[keep], np.asarray(gms)[keep]))
        ours = sorted((p["omega_rad_s"], p["gain_margin"]) for p in m["phase_crossovers"] if p["gain_margin"] < 1e6)
        assert len(ours) == len(theirs), (name, ours, theirs)
        for (w_ours, g_ours), (w_theirs, g_theirs) in zip(ours, theirs):
            assert w_ours == pytest.approx(w_theirs, rel=RTOL, abs=1e-9), name
            assert g_ours == pytest.approx(g_theirs, rel=RTOL), name
        theirs = sorted(zip(np.asarray(wc), np.asarray(pms)))
        ours = sorted((g["omega_rad_s"], g["phase_margin_deg"]) for g in m["gain_crossovers"])
        assert len(ours) == len(theirs), (name, ours, theirs)
        for (w_ours, p_ours), (w_theirs, p_theirs) in zip(ours, theirs):
            assert w_ours == pytest.approx(w_theirs, rel=RTOL), name
            assert p_ours == pytest.approx(p_theirs, rel=RTOL), name

        # the delay margin from python-control's crossovers: min over them of (PM mod 360°)/ω
        delays = np.mod(np.asarray(pms), 360.0) * np.pi / 180.0 / np.asarray(wc)
        assert m["delay_margin_s"] == pytest.approx(delays.min(), rel=RTOL), name


@pytest.mark.parametrize("case", sorted(CASES))
def test_closed_loop_poles_match_feedback(balancebot, case):
    _, cs = controllers(balancebot, case)
    for c in cs:
        ours = np.array([complex(p["re"], p["im"]) for p in c["closed_loop_poles"]])
        theirs = np.asarray(control.feedback(loop_of(c), 1).poles())
        np.testing.assert_allclose(
            np.sort_complex(ours), np.sort_complex(theirs), rtol=RTOL, atol=1e-9, err_msg=c["controller"]
        )
        assert c["margins"]["closed_loop_stable"] == bool(np.all(theirs.real < 0))


def test_delay_margin_is_where_a_pade_delay_destabilises(balancebot):
    """An independent reading of the delay margin: the loop with a (9th-order Padé) delay of
    0.99 × the margin is stable, with 1.01 × it is not."""
    _, cs = controllers(balancebot, "nonlinear-12v")
    for c in cs:
        tau = c["margins"]["delay_margin_s"]
        loop = loop_of(c)
        for factor, stable in [(0.99, True), (1.01, False)]:
            num, den = control.pade(factor * tau, 9)
            delayed = control.series(control.tf(num, den), loop)
            poles = control.feedback(delayed, 1).poles()
            assert bool(np.all(np.real(poles) < 0)) == stable, (c["controller"], factor)
