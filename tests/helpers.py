"""The tests' shared helpers: the checkout, ports and polling, a lab without rate limits, and
the MPC tests' in-place walk. Fixtures live in conftest.py; the independent physics the tests
check against lives in oracles.py (numpy only, no code of app/ or controller/)."""

from __future__ import annotations

import contextlib
import dataclasses
import socket
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from app.lab.config import LabConfig
from controller.cp_mpc import CpMpcConfig, DenseBoxMpc, MpcSolution, selection_matrix
from controller.lipm import discrete_cp_coefficients

# The repository checkout the tests run in (the generator, the committed model, the sources
# the packaging test builds a wheel from).
ROOT = Path(__file__).resolve().parents[1]


# --- processes and servers -------------------------------------------------------------------


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def api_server(lab: Any, port: int | None = None, viser_url: str | None = None) -> Any:
    """uvicorn serving the lab's API (app/lab/api.py) in this process on `port` (a free one
    by default), as `pushlab serve` runs it; yields its base URL, stops it on exit."""
    import uvicorn

    from app.lab.api import create_app

    port = free_port() if port is None else port
    app = create_app(lab) if viser_url is None else create_app(lab, viser_url=viser_url)
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    wait_for(lambda: srv.started, 20)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        srv.should_exit = True
        thread.join(10)


def wait_for(pred, timeout_s: float = 20.0, period_s: float = 0.05):  # noqa: ANN001, ANN201
    """Poll pred() until it returns something truthy (returned) or fail after timeout_s."""
    t0 = time.perf_counter()
    last = None
    while time.perf_counter() - t0 < timeout_s:
        last = pred()
        if last:
            return last
        time.sleep(period_s)
    raise AssertionError(f"condition not met in {timeout_s} s (last: {last!r})")


# --- a Lab driven command by command ---------------------------------------------------------

# Command rate limits a lab may have (LabConfig.max_*_per_s): tests that step a paused lab
# tick by tick send hundreds of commands a second, which is a test harness, not a user.
_RATE_FIELDS = ("max_commands_per_s", "max_pushes_per_s", "max_resets_per_s")


def unlimited(**config: Any) -> LabConfig:
    """A LabConfig with `config`, and no command rate limit if this lab has any."""
    fields = {f.name for f in dataclasses.fields(LabConfig)}
    for name in _RATE_FIELDS:
        if name in fields:
            config.setdefault(name, 1e6)
    return LabConfig(**config)


# --- the balance MPCs' in-place walk (test_cp_mpc.py, test_zmp_mpc.py) -----------------------

_MPC = CpMpcConfig()
_N, _TS = _MPC.n_samples, _MPC.ts_s
STEP_S, DSP_HALF_S, FOOT_Y_M = 0.9, 0.15, 0.1225


class Walk(NamedTuple):
    xi_ref: np.ndarray  # (N+1, 2)
    zmp_ref: np.ndarray  # (N, 2)
    lb: np.ndarray
    ub: np.ndarray
    s_f: np.ndarray
    df_lb: np.ndarray
    df_ub: np.ndarray


def _zmp_reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In-place walking, 0.9 s steps (0.15 DSP | 0.6 SSP | 0.15 DSP), even steps left support."""
    step = np.floor(t / STEP_S).astype(int)
    tau = t - step * STEP_S
    support_y = np.where(step % 2 == 0, FOOT_Y_M, -FOOT_Y_M)
    y = support_y.copy()
    y = np.where(tau < DSP_HALF_S, support_y * tau / DSP_HALF_S, y)  # from the mid-point
    late = tau > STEP_S - DSP_HALF_S
    y = np.where(late, support_y * (STEP_S - tau) / DSP_HALF_S, y)  # back to the mid-point
    in_ssp = (tau >= DSP_HALF_S) & (tau < STEP_S - DSP_HALF_S)
    return np.stack([np.zeros_like(t), y], axis=1), step, in_ssp


def walking_instance(t0_s: float) -> Walk:
    """References of an undisturbed in-place walk seen from time t0_s (step k starts at 0.9 k),
    for the default CpMpcConfig's horizon (N samples of Ts)."""
    extra = 200  # the CP reference is the stable backward solution of eq. 4 over a long tail
    t = t0_s + _TS * np.arange(_N + extra)
    zmp, step, in_ssp = _zmp_reference(t)
    a, b = discrete_cp_coefficients(_MPC.omega_per_s, _TS)
    xi = np.empty((_N + extra + 1, 2))
    xi[-1] = zmp[-1]
    for k in range(_N + extra - 1, -1, -1):
        xi[k] = (xi[k + 1] - b * zmp[k]) / a
    half = np.array([0.10, 0.07])
    s_f = selection_matrix(step[:_N], in_ssp[:_N], int(step[0]), 1, 12)
    df_b = np.array([[0.15, 0.08], [0.15, 0.08]])
    return Walk(xi[: _N + 1], zmp[:_N], zmp[:_N] - half, zmp[:_N] + half, s_f, -df_b, df_b)


def solve_walk(
    mpc: DenseBoxMpc, w: Walk, xi0: np.ndarray, zmp_prev: np.ndarray | None = None
) -> MpcSolution:
    """`mpc.solve` (a CpMpc or a ZmpMpc: the same interface) on the walk `w` from CP xi0; the
    previous ZMP is the reference's first unless given."""
    prev = w.zmp_ref[0] if zmp_prev is None else zmp_prev
    return mpc.solve(xi0, w.xi_ref, w.lb, w.ub, w.s_f, prev, w.df_lb, w.df_ub)
