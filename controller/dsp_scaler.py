"""DSP scaler of eq. 8: shorten the next double support after a late disturbance.

    dS/dt = K_s |F_opt - F_fix| - D_s S      (elementwise; error counted only in the fix window)
    s = ||S||^2 clamped to [0, s_max],       T_dsp_opt = T_dsp (1 - s)

Integrated by explicit Euler at the control period. s_max < 1 keeps T_dsp_opt > 0: a zero or
negative DSP would make the next step start before the swing foot has landed (and the weight
transfer inside the DSP needs time); 0.95 leaves 15 ms of a 0.3 s DSP.

Gains. With s = ||S||^2 the authors' K_s = diag(250, 100), D_s = 50 give S ~ K/D e = 0.1 for a
2 cm error, i.e. s = 0.01 -- nothing like the paper's 0.3 -> 0.14 s DSP (s ~ 0.53, Fig. 4a),
which their code reached by a different law (||S|| in seconds, removed from each DSP half;
``law='coded'``, ``DspScalerConfig.authors_code()``). For the paper's law,
``gain_for_target_scale(0.5333, 0.02, 0.1, 50)`` = 1838 would give s = 0.534 (T_dsp 0.140 s)
for a constant 2 cm x error over the whole 0.1 s fix window.

The error. F^opt moves in the fix window even on an undisturbed step: eq. 7 models the ZMP
at the support foot's centre for the rest of the SSP, while the MPC keeps it a centimetre or
so off to track the CP. Measured in the fix windows (max |F^opt − F^opt_fix| per step, x):
5.4 mm on every in-place step and 8-17 mm walking at 0.2 m/s, against 16.6 mm for Fig. 4(a)'s
push; the paper's law then shortened unpushed double supports to 0.282 s in place and
0.141 s at 0.2 m/s, the coded law to 0.258 s in place. So by default (``error_reference
= 'plan'``) the error is taken against F^opt_fix carried along the drift that the MPC's plan
at the freeze predicts (`StepAdjuster._expected_drift`, controller/walking/step_adjustment.py):
1.8 mm in place, <= 3.8 mm at 0.2 m/s, 29.7 mm for Fig. 4(a); ``'fix'`` is the paper's
F^opt − F^opt_fix as written.

Tuning (the paper's law, plan reference, whole-body layer at 500 Hz): K_x on the simulated
Fig. 4(a) case (225 N x 0.2 s toward −x at 30 % SSP left; nominals latched at the freeze),
DSP after the pushed step, one run each, with the walking controller of 2026-12-17 (swing-leg
L̇ in the contact feed-forward): 1600 -> 0.160 s, 1675 -> 0.147 s, 1710 -> 0.141 s,
1750 -> 0.133 s. Defaults: K_s = (1710, 684) (the authors' x:y ratio 2.5), D_s = 50.
(Before that controller: 1600 -> 0.140 s; with the 'fix' reference K_x = 2700 -> 0.148 s.)
Which errors count. Eq. 8 as printed takes |F^opt − F^opt_fix| both ways; the authors' code
counts an error only when it points outward, i.e. extends the step (controller: the sign of
F_fix − u0 sagittally, away from the support foot laterally), and so does this module by
default (``outward_only``), for both laws. Physics agrees: an inward error says the frozen
step already reaches further than the CP needs, and an earlier next step buys nothing. And
the envelope needs it: counted both ways, with Khadiv's QP weights (the baselines: cheap
steps, F^opt follows every millimetre of CP error) unpushed double supports at the envelope's
combined commands came out 5-12 % short (krause and instant-cp at (0.2, −0.06 m/s, −0.8
rad/s) 0.265-0.284 s, instant-cp at (0.2, 0, 0) too), and every one of those errors pointed
inward: the MPC's plan at the freeze predicts the CP coming back toward its reference, the
measured CP does not follow (the baselines' desired ZMP sits on the ±7 cm lateral box, past
the sole), so the plan's expected drift moved 10-36 mm while F^opt itself moved <= 8 mm.
Counted outward only, those rows stay at 0.298-0.300 s and Fig. 4(a) (an outward error) is
unchanged at 0.148 s (20 s coarse grid, `pushlab envelope --grid coarse --seconds 20`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.lipm import FloatArray

LAWS = ("paper", "coded")
# What F^opt is compared with in the fix window: 'fix' -- F^opt_fix, the step frozen at the
# fix margin (the paper); 'plan' -- F^opt_fix moved along the drift the MPC's plan at the
# freeze predicts (controller/walking/step_adjustment.py, StepAdjuster._expected_drift).
ERROR_REFERENCES = ("fix", "plan")
XYLike = FloatArray | tuple[float, float]


@dataclass(frozen=True)
class DspScalerConfig:
    """Eq. 8 and how its state becomes a double support.

    k_s [1/(m s)] (paper law) or [s/(m s)] (coded law), d_s [1/s], per axis (sagittal, lateral
    of the support foot). law: 'paper' — s = ||S||^2 clamped to [0, s_max], T_dsp (1 − s);
    'coded' — the authors' code: r = min(||S||, r_max_s) seconds removed from each half of the
    DSP, T_dsp − 2r. outward_only: count an error only when it points outward, i.e. extends the
    step (sagittal: the sign of the step F_fix − u0; lateral: away from the support foot), as
    the authors' code does -- on by default for both laws (module docstring). min_dsp_s: no
    law shortens a DSP below this (nor a nominal DSP shorter than it): 0.06 s holds the two
    0.03 s weight transfers of the authors' DSP.
    """

    k_s: tuple[float, float] = (1710.0, 684.0)
    d_s: tuple[float, float] = (50.0, 50.0)
    s_max: float = 0.95
    enabled: bool = True
    law: str = "paper"
    outward_only: bool = True
    r_max_s: float = 0.08
    min_dsp_s: float = 0.06
    error_reference: str = "plan"

    def __post_init__(self) -> None:
        if len(self.k_s) != 2 or min(self.k_s) < 0.0 or not all(map(math.isfinite, self.k_s)):
            raise ValueError(f"k_s={self.k_s!r} must be two finite gains >= 0")
        if len(self.d_s) != 2 or min(self.d_s) <= 0.0 or not all(map(math.isfinite, self.d_s)):
            raise ValueError(f"d_s={self.d_s!r} must be two finite dampings > 0 1/s")
        if not 0.0 <= self.s_max < 1.0:
            raise ValueError(f"s_max={self.s_max!r} must be in [0, 1): T_dsp must stay > 0")
        if self.error_reference not in ERROR_REFERENCES:
            raise ValueError(
                f"error_reference={self.error_reference!r} is unknown; valid: "
                f"{', '.join(ERROR_REFERENCES)}"
            )
        if self.law not in LAWS:
            raise ValueError(f"law={self.law!r} is unknown; valid laws: {', '.join(LAWS)}")
        if not (math.isfinite(self.r_max_s) and 0.0 <= self.r_max_s <= 0.3):
            raise ValueError(f"r_max_s={self.r_max_s!r} s is outside the allowed range [0, 0.3]")
        if not (math.isfinite(self.min_dsp_s) and 0.0 <= self.min_dsp_s <= 0.6):
            raise ValueError(
                f"min_dsp_s={self.min_dsp_s!r} s is outside the allowed range [0, 0.6]"
            )

    @classmethod
    def authors_fig4(cls) -> DspScalerConfig:
        """The gains of the authors' simulation (Fig. 4), used with the paper's law s = ||S||^2."""
        return cls(k_s=(250.0, 100.0), d_s=(50.0, 50.0))

    @classmethod
    def authors_code(cls) -> DspScalerConfig:
        """The authors' coded scaler: their Fig. 4 gains, outward errors only, ||S|| seconds
        (at most r_max_s = 0.08 s) off each DSP half."""
        return cls(k_s=(250.0, 100.0), d_s=(50.0, 50.0), law="coded", outward_only=True)


def scale_after_constant_error(
    k_s: tuple[float, float],
    d_s: tuple[float, float],
    error_xy_m: tuple[float, float],
    t_fix_s: float,
    s0_xy: tuple[float, float] = (0.0, 0.0),
) -> float:
    """s = ||S(T_fix)||^2 (unclamped) for a constant |error| over a fix window of T_fix [s].

    Closed form of eq. 8: S(T) = S0 e^{-D T} + (K |e| / D)(1 - e^{-D T}) per axis.
    """
    total = 0.0
    for k, d, e, s0 in zip(k_s, d_s, error_xy_m, s0_xy, strict=True):
        decay = math.exp(-d * t_fix_s)
        total += (s0 * decay + k * abs(e) / d * (1.0 - decay)) ** 2
    return total


def gain_for_target_scale(target_s: float, error_m: float, t_fix_s: float, d_s: float) -> float:
    """K_s of one axis that makes s = target_s after a constant |error_m| over t_fix_s."""
    if not 0.0 <= target_s < 1.0:
        raise ValueError(f"target_s={target_s!r} must be in [0, 1)")
    if error_m == 0.0 or t_fix_s <= 0.0 or d_s <= 0.0:
        raise ValueError(
            f"error_m={error_m!r} must be != 0, t_fix_s={t_fix_s!r} and d_s={d_s!r} > 0"
        )
    return math.sqrt(target_s) * d_s / (abs(error_m) * (1.0 - math.exp(-d_s * t_fix_s)))


class DspScaler:
    """State S of eq. 8 (explicit Euler) and the resulting DSP scale s.

    The caller latches ``t_dsp_scaled`` at the end of the SSP and uses it for the next DSP.
    """

    def __init__(self, config: DspScalerConfig | None = None) -> None:
        self.config = config if config is not None else DspScalerConfig()
        self._k = np.asarray(self.config.k_s, dtype=float)
        self._d = np.asarray(self.config.d_s, dtype=float)
        self._state = np.zeros(2)
        self._max_dt = 1.0 / float(np.max(self._d))

    @property
    def S(self) -> FloatArray:  # noqa: N802 -- the paper's symbol
        """State S (2,) (a copy)."""
        return self._state.copy()

    @property
    def s(self) -> float:
        """How much of the next DSP goes, as a fraction of the nominal 0.3 s: the paper's
        ||S||^2 clamped to [0, s_max], or the coded law's 2 r / 0.3 s; 0 when disabled.
        (Telemetry; ``t_dsp_scaled`` applies the law to the actual nominal and the floor.)"""
        cfg = self.config
        if not cfg.enabled:
            return 0.0
        if cfg.law == "coded":
            return 2.0 * self.r_s / 0.3
        return min(float(self._state @ self._state), cfg.s_max)

    @property
    def r_s(self) -> float:
        """Coded law: seconds off each DSP half, min(||S||, r_max_s)."""
        return min(math.hypot(*self._state.tolist()), self.config.r_max_s)

    def reset(self) -> None:
        self._state[:] = 0.0

    def update(
        self,
        dt_s: float,
        in_fix_window: bool,
        f_opt_xy: XYLike,
        f_fix_xy: XYLike,
        support_xy: XYLike | None = None,
    ) -> None:
        """One Euler step of eq. 8 over dt_s [s]; the error term only inside the fix window.

        All xy in the support foot's frame (sagittal, lateral) [m]; ``support_xy`` (u0) is
        needed with ``outward_only``: the step F_fix − u0 says which way is outward.
        A non-finite step location counts as zero error (the state stays finite).
        """
        if not 0.0 < dt_s < self._max_dt:
            # beyond 1/D explicit Euler overshoots zero and S changes sign
            raise ValueError(f"dt_s={dt_s!r} must be in (0, {self._max_dt:.4g}) s for stable Euler")
        if not self.config.enabled:
            return
        # Plain floats: this runs every whole-body tick, mostly with S ~ 0 outside the window.
        sx, sy = self._state.tolist()
        if not in_fix_window and sx == 0.0 and sy == 0.0:
            return
        (kx, ky), (dx, dy) = self.config.k_s, self.config.d_s
        rx, ry = -dx * sx, -dy * sy
        if in_fix_window:
            ex = float(f_opt_xy[0]) - float(f_fix_xy[0])
            ey = float(f_opt_xy[1]) - float(f_fix_xy[1])
            if self.config.outward_only:
                if support_xy is None:
                    raise ValueError("outward_only needs support_xy (the support foot u0)")
                # outward = the error extends the step from the support foot
                ex = ex if ex * (float(f_fix_xy[0]) - float(support_xy[0])) > 0.0 else 0.0
                ey = ey if ey * (float(f_fix_xy[1]) - float(support_xy[1])) > 0.0 else 0.0
            rx += kx * (abs(ex) if math.isfinite(ex) else 0.0)
            ry += ky * (abs(ey) if math.isfinite(ey) else 0.0)
        sx += dt_s * rx
        sy += dt_s * ry
        # Below 1e-12 the decay is over: snap to zero so the idle fast path above applies.
        self._state[0] = sx if abs(sx) > 1e-12 else 0.0
        self._state[1] = sy if abs(sy) > 1e-12 else 0.0

    def t_dsp_scaled(self, t_dsp_nominal_s: float) -> float:
        """The next DSP [s]: T_dsp (1 − s) (paper) or T_dsp − 2 r (coded), never below
        min_dsp_s (nor below a nominal that is shorter than it)."""
        cfg = self.config
        if not cfg.enabled:
            return t_dsp_nominal_s
        if cfg.law == "coded":
            scaled = t_dsp_nominal_s - 2.0 * self.r_s
        else:
            scaled = t_dsp_nominal_s * (1.0 - self.s)
        return max(scaled, min(cfg.min_dsp_s, t_dsp_nominal_s))
