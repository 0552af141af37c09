"""`InteractionPhases`: approach -> contact -> release, switching energy limits (thesis §3.4).

* approach: the kinetic-energy limit bounds the energy a collision can dissipate;
* contact (detected): the potential-energy limit takes over, so the contact force decays
  and the human can push the arm (the kinetic limit may be kept, `keep_kinetic`);
* release (contact lost): the kinetic-energy limit returns at once, so the energy the
  controller stored cannot turn into a fast motion; after `release_time` the phase is
  approach again.

Contact detection: "contacts" reads the env's state record (the simulator's contacts);
a `MomentumObserver` instead detects it from joint torques and velocities only, as on the
real arm.
"""

from __future__ import annotations

import numpy as np

from safe_hri_env.constraints.base import Constraint, ConstraintObject
from safe_hri_env.exceptions import InvalidConstraintError
from safe_hri_env.robot.momentum_observer import MomentumObserver

PHASES = ("approach", "contact", "release")


class InteractionPhases(ConstraintObject):
    """Switch between a kinetic and a potential energy limit by interaction phase.

    Args:
        kinetic: a `KineticEnergyLimit` (approach and release).
        potential: a `PotentialEnergyLimit` or `EnergyProfileLimit` (contact).
        detector: "contacts" or a `MomentumObserver`.
        release_time: time [s] spent in "release" before "approach".
        keep_kinetic: keep the kinetic rows during contact too (thesis scenario 4).
    """

    name = "interaction"
    soft = True

    def __init__(self, kinetic, potential, detector="contacts", release_time: float = 0.5,
                 keep_kinetic: bool = False):
        if not (detector == "contacts" or isinstance(detector, MomentumObserver)):
            raise InvalidConstraintError(f"detector must be 'contacts' or a MomentumObserver, got {detector!r}")
        self.kinetic, self.potential, self.detector = kinetic, potential, detector
        self.release_time, self.keep_kinetic = float(release_time), bool(keep_kinetic)
        self.slack_weight = min(kinetic.slack_weight, potential.slack_weight)
        self.reset()

    def reset(self) -> None:
        self.phase, self._t_release = "approach", 0.0
        self.transitions = []
        if isinstance(self.detector, MomentumObserver):
            self.detector.reset()
        for con in (self.kinetic, self.potential):
            if hasattr(con, "reset"):
                con.reset()

    def detect(self, state) -> bool:
        rec = state.extra
        if self.detector == "contacts":
            return bool(rec.get("contact", False))
        tau = rec.get("tau_prev")
        if tau is None:
            tau = np.zeros_like(state.v)
        self.detector.update(state.q, state.v, tau, state.dt, bool(rec.get("grasped", False)))
        return self.detector.contact

    def _advance(self, contact: bool, state) -> None:
        old = self.phase
        if contact:
            self.phase = "contact"
        elif self.phase == "contact":
            self.phase, self._t_release = "release", 0.0
        elif self.phase == "release":
            self._t_release += state.dt
            if self._t_release >= self.release_time:
                self.phase = "approach"
        if self.phase != old:
            self.transitions.append((float(state.extra.get("time", 0.0)), old, self.phase))

    def compute(self, state, M, b) -> Constraint:
        self._advance(self.detect(state), state)
        parts = []
        if self.phase != "contact" or self.keep_kinetic:
            parts.append(self.kinetic.compute(state, M, b))
        if self.phase == "contact":
            parts.append(self.potential.compute(state, M, b))
        parts = [p for p in parts if not p.inactive]
        if not parts:
            return Constraint.empty(state.q.shape[0])
        return Constraint(np.vstack([p.G for p in parts]), np.concatenate([p.h for p in parts]))

    def report(self) -> dict:
        return {"phase": self.phase}
