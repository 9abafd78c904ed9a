"""`Sim`'s contact flags from its standing view of MuJoCo's contact list (app/core/sim.py,
`standing_contact_view`) against the binding's own list, on every step of real episodes:
a walk pushed until the robot lies on the floor, then the same `Sim` reset and standing."""

from __future__ import annotations

import numpy as np

from app.core.pushes import Push
from app.core.session import Session, SessionConfig
from app.core.sim import CONTACT_LEFT, CONTACT_OTHER, CONTACT_RIGHT, Sim, contact_bits
from controller.robot import Robot
from controller.standing import StandingController


def _check(sim: Sim, seen: dict[str, set[int] | int]) -> None:
    data = sim.data
    n = data.ncon
    pairs = data.contact.geom[:n].reshape(n, 2)
    view = sim._contact_view
    assert view is not None
    assert np.array_equal(view[:n], pairs)
    assert sim._contact_bits == (contact_bits(pairs, sim._geom_bit) if n else 0)
    seen["ncon"].add(n)  # type: ignore[union-attr]
    seen["bits"].add(sim._contact_bits)  # type: ignore[union-attr]


def test_the_standing_view_reads_every_steps_contacts_as_the_binding_does():
    push = Push(force_n=600.0, direction_deg=0.0, start_s=2.6, duration_s=0.3)
    session = Session(SessionConfig(scenario="walk-in-place", pushes=(push,)))
    sim = session.sim
    seen: dict[str, set[int] | int] = {"ncon": set(), "bits": set()}
    fallen_ticks = 0
    while sim.time_s < 6.0 and fallen_ticks < 400:
        session.tick()
        _check(sim, seen)
        fallen_ticks += sim.fallen
    assert sim.fallen and fallen_ticks == 400
    # the same Sim again: reset, standing on the stand controller
    sim.reset()
    stander = StandingController(Robot(), sim.data.qpos[7:].copy())
    for _ in range(2000):
        sim.step(stander.tick(sim.measure()).torque)
        _check(sim, seen)
    assert not sim.fallen
    bits = seen["bits"]
    assert isinstance(bits, set)
    # one foot, both feet, and a body that is not a foot on the floor were all seen
    assert {CONTACT_LEFT, CONTACT_RIGHT, CONTACT_LEFT | CONTACT_RIGHT} <= bits
    assert any(b & CONTACT_OTHER for b in bits)
    assert len(seen["ncon"]) > 5  # type: ignore[arg-type]
