"""Our LQR design (`balancebot model --json`) against python-control's `lqr`, on both plants."""
import json

import numpy as np
import pytest

control = pytest.importorskip("control")


def model_json(balancebot, plant, *params):
    args = ["model", "--plant", plant, "--json"]
    for p in params:
        args += ["--param", p]
    return json.loads(balancebot(*args).stdout)


def check_against_python_control(data):
    a = np.array(data["a"], dtype=float)
    b = np.array(data["b"], dtype=float).reshape(4, 1)
    lqr = data["lqr"]
    q = np.array(lqr["q"], dtype=float)
    r = float(lqr["r"])
    k_ours = np.array(lqr["k"], dtype=float)

    k_ref, _, eig_ref = control.lqr(a, b, q, r)
    k_ref = np.asarray(k_ref).ravel()
    np.testing.assert_allclose(k_ours, k_ref, rtol=1e-6, atol=1e-9)

    assert lqr["riccati_residual"] < 1e-8 * max(1.0, np.abs(q).sum())

    ours = np.array([complex(e["re"], e["im"]) for e in lqr["closed_loop_eigenvalues"]])
    # the same closed loop, whichever order the two sides list the poles in
    np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(np.asarray(eig_ref)), rtol=1e-6, atol=1e-9)
    assert np.all(ours.real < 0)
    return k_ours


@pytest.mark.parametrize("plant", ["nonlinear", "paper-linear"])
def test_lqr_gain_matches_python_control(balancebot, plant):
    data = model_json(balancebot, plant)
    check_against_python_control(data)


def test_known_gains_for_table3_weights(balancebot):
    """Q = diag(0.10, 0.38, 15, 1), R = 1 (Table 3 read as weights), project sign convention."""
    weights = "controller.lqr.q_diagonal:=[0.10,0.38,15.0,1.0]"
    k = check_against_python_control(model_json(balancebot, "paper-linear", weights, "controller.lqr.r:=1.0"))
    np.testing.assert_allclose(k, [-0.31623, -0.61569, 5.22348, 1.06010], rtol=1e-5)
    k = check_against_python_control(model_json(balancebot, "nonlinear", weights, "controller.lqr.r:=1.0"))
    np.testing.assert_allclose(k, [-0.31623, -25.65718, 96.49324, 7.03467], rtol=1e-5)


@pytest.mark.parametrize("q_diagonal, r", [("[1.0,2.0,3.0,4.0]", "0.5"), ("[1000.0,1.0,15.0,1.0]", "1.0")])
def test_overridden_weights_match_python_control(balancebot, q_diagonal, r):
    for plant in ["nonlinear", "paper-linear"]:
        data = model_json(
            balancebot, plant, f"controller.lqr.q_diagonal:={q_diagonal}", f"controller.lqr.r:={r}"
        )
        np.testing.assert_allclose(np.diag(data["lqr"]["q"]), json.loads(q_diagonal))
        assert data["lqr"]["r"] == pytest.approx(float(r))
        check_against_python_control(data)
