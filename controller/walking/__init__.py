"""The walking controller: the paper's Fig. 1, composed from the building blocks as stages.

`WalkingController.tick(measurement)` runs one 0.5 ms control tick. A *step* is a footstep;
a *tick* advances the clock. The stages, in the order of the authors' controller, each a
module that owns its state and hands the next a small frozen result:

1. estimate.py — `Estimator` → `Estimate`: the robot model on the measurement, both feet,
   CoM and CP (CoM velocity low-passed at 3 Hz), the measured pelvis pose.
2. balance.py — `Balance` → `BalanceRef`: the MPC every `mpc_every_ticks` ticks in the
   support frame (`MpcPlan`), P₀, ZMP and CP references interpolated between solves, the
   CoM reference.
3. step_adjustment.py — `StepAdjuster` → `Adjustment`: the stepping QP (eq. 7), the freeze
   at the fix margin, the DSP scaler (eq. 8), touchdowns; the only stage that edits the
   schedule (the current step).
4. leg_targets.py — `LegTargets` → `LegRefs`: swing trajectory, pelvis servo target, stance
   hold, leg IK and the joint velocity feed-forward.
5. contact.py — `ContactFeedforward` → torques: the swing leg's L̇, the CoP split, foot
   wrenches → joint torques.
6. servo.py — `Servo` → `Command`: joint PD + feed-forward, and the hold between whole-body
   ticks.

controller.py composes them (`WalkingController`, who writes the schedule when);
landing.py holds what balance and step adjustment share (leg reach, swing anchor);
config.py the numbers. Which MPC / stepping / scaler runs is chosen by a `MethodSpec`
(controller/methods.py); the methods share every other piece.

Rates. Physics and the joint servo (PD + feed-forward torque) run every 0.5 ms tick. The
whole-body layer — stages 1-5 — runs every `wholebody_every_ticks` ticks (1 = the paper's
2 kHz everywhere; the lab and the batch tools default to 4 = 500 Hz through
`SessionConfig.wholebody_hz`); between its ticks the servo tracks the last joint reference
advanced along its velocity feed-forward (first-order hold) with the contact feed-forward
held. In Python the whole-body layer costs ~3x the physics step, so this is what brings the
loop above 2x real time on one core (`pushlab bench`). Measured against 2 kHz: the same
Fig. 3(a) step timing to 5 ms and touchdowns to 1.5 cm, the same no-stepping threshold
(270 N survived, 280 N falls) and the proposed one within one 10 N bisection step (420 vs
430 N) — tests/test_walking.py pins the first. The DSP scaler's gains are tuned at 500 Hz
(controller/dsp_scaler.py).
"""

from controller.walking.config import WalkingConfig
from controller.walking.controller import WalkingController
from controller.walking.landing import MIN_BOX_WIDTH_M, reach_interval

__all__ = ["MIN_BOX_WIDTH_M", "WalkingConfig", "WalkingController", "reach_interval"]
