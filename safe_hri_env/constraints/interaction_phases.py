"""`InteractionPhases`: approach -> contact -> release, switching energy limits (thesis §3.4).

* approach: the kinetic-energy limit bounds the energy a collision can dissipate;
* contact (detected): the potential-energy limit takes over, so the contact force decays
  and the human can push the arm (the kinetic limit may be kept, `keep_kinetic`);
* release (contact lost): the kinetic-energy limit returns at once and the potential-energy
  limit stays, so the energy the controller stored against its reference cannot turn into a
  fast motion: the arm creeps back with a force of at most E_i / |X*_i - X_i| and recovers
  its dynamics as the error closes (Chapter 4 conclusion). Once the potential rows have not
  bound the commanded acceleration for `release_time`, the phase is approach again. (Dropping
  them at once made an arm blocked by a wall bounce on it: every loss of contact handed the
  controller's full stored force back, re-impacting at E_safe again and again.)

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
#: a potential row binds when the last command reaches this fraction of it (G x > h - 10 % |h|)
RELEASE_SLACK = 0.9


class InteractionPhases(ConstraintObject):
    """Switch between a kinetic and a potential energy limit by interaction phase.

    Args:
        kinetic: a `KineticEnergyLimit` (approach and release).
        potential: a `PotentialEnergyLimit` or `EnergyProfileLimit` (contact).
        detector: "contacts" or a `MomentumObserver`.
        release_time: time [s] the potential rows must stay slack (the last command below
            `RELEASE_SLACK` of their bound) before "release" ends.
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

    @staticmethod
    def _binds(rows: Constraint, state) -> bool:
        """Did the last command (state.extra a_prev / tau_prev) use most of a row's bound?"""
        if rows.inactive:
            return False
        n = state.q.shape[0]
        x = np.zeros(2 * n)
        tau, a = state.extra.get("tau_prev"), state.extra.get("a_prev")
        if tau is not None:
            x[:n] = tau
        if a is not None:
            x[n:] = a
        return bool(np.any(rows.G @ x > rows.h - (1.0 - RELEASE_SLACK) * np.abs(rows.h)))

    def _set_phase(self, phase: str, state) -> None:
        if phase != self.phase:
            self.transitions.append((float(state.extra.get("time", 0.0)), self.phase, phase))
            self.phase = phase

    def _advance(self, contact: bool, state) -> None:
        if contact:
            self._set_phase("contact", state)
        elif self.phase == "contact":
            self._set_phase("release", state)
            self._t_release = 0.0

    def compute(self, state, M, b) -> Constraint:
        self._advance(self.detect(state), state)
        parts = []
        if self.phase != "contact" or self.keep_kinetic:
            parts.append(self.kinetic.compute(state, M, b))
        if self.phase in ("contact", "release"):
            rows = self.potential.compute(state, M, b)
            if self.phase == "release":
                self._t_release = 0.0 if self._binds(rows, state) else self._t_release + state.dt
                if self._t_release >= self.release_time:
                    self._set_phase("approach", state)
                    rows = Constraint.empty(state.q.shape[0])
            parts.append(rows)
        parts = [p for p in parts if not p.inactive]
        if not parts:
            return Constraint.empty(state.q.shape[0])
        return Constraint(np.vstack([p.G for p in parts]), np.concatenate([p.h for p in parts]))

    def report(self) -> dict:
        return {"phase": self.phase}
