"""An ISO/TS 15066 compliance report of a policy, with and without the filter (`safe-hri evaluate --report`).

`ContactLedger` accounts every step of every episode of one setting from the step infos (the
simulator's ground truth: contact forces per body region, the kinetic energy toward the human,
the filter's report) and the filter's solve time; `write_report` turns the ledgers of the
settings into one self-contained Markdown file: per body region, the peak transferred energy
(the kinetic energy toward that region at each of its contact onsets, the quantity ISO/TS
15066's transient limits bound), the peak force and the peak pressure, against the region's
limits; contacts and their durations; the filter's interventions, relaxed and fallback steps; the
solve-time distribution; the plots `evaluate` writes beside it.

MuJoCo's contacts are points, so the pressure is estimated: each contact's force over the patch
the robot's surface presses into the body as the region's effective spring yields to it
(`safe_hri_env.evaluation.pressure`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from safe_hri_env.constraints.iso_ts_15066 import energy_limit, force_limit, pressure_limit
from safe_hri_env.evaluation.pressure import REFERENCE_AREA, region_pressures

SOURCES = (
    "ISO/TS 15066:2016, *Robots and robotic devices — Collaborative robots*, Annex A: Table A.2 "
    "(maximum permissible quasi-static contact force per body region; transient contact may reach "
    "twice it, except on the head and neck; maximum permissible quasi-static pressure per body area, "
    "of which each region takes its lowest, with the same transient factor) and Table A.3 (maximum "
    "transferred energy in a transient contact, F² / (2 k) with the region's effective spring constant "
    "k, which also sets the indentation of the pressure's estimate). The figures are the ones "
    "commonly reproduced from those tables (`safe_hri_env.constraints.iso_ts_15066`); check them "
    "against the standard before relying on them for a real cell."
)


@dataclass
class RegionLedger:
    """One body region: contact onsets (their energies), peak force, peak pressure [N/cm^2] and the
    patch [m^2] it was read on (NaN: no pressure measured), contact steps and count."""

    onset_energies: list = field(default_factory=list)
    peak_force: float = 0.0
    peak_pressure: float = math.nan
    peak_pressure_patch: float = math.nan
    contact_steps: int = 0
    contacts: int = 0


class ContactLedger:
    """Every step of one setting's episodes (module docstring). Call `start_episode` before an
    episode and `update(info, solve_time)` after every step."""

    def __init__(self, dt: float):
        self.dt = float(dt)
        self.regions: dict[str, RegionLedger] = {}
        self.steps = 0
        self.episodes = 0
        self.solve_times: list[float] = []
        self._touching: set = set()
        self._prev_ke: dict = {}
        self._approach: HumanApproach | None = None

    def start_episode(self) -> None:
        self.episodes += 1
        self._touching, self._prev_ke, self._approach = set(), {}, None

    def _region(self, name: str) -> RegionLedger:
        return self.regions.setdefault(name, RegionLedger())

    def update(self, info: dict, solve_time: float | None = None, approach: HumanApproach | dict | None = None) -> None:
        """One step: its info, the filter's QP solve time [s] (0 or None: no QP), and the
        robot's approach to the person (`human_approach(env.unwrapped)`): then every robot
        body that starts touching a region is an onset with that body's own energy toward it.
        A dict of energies per region (`region_energies`) stands for every body touching that
        region; without either, the info's energy toward the closest region stands for all."""
        self.steps += 1
        by_region = {r: float(f) for r, f in info.get("contact_force_by_region", {}).items() if f > 0.0}
        for region, force in by_region.items():
            led = self._region(region)
            led.peak_force = max(led.peak_force, force)
            led.contact_steps += 1
            if region not in self._touching:
                led.contacts += 1
        if isinstance(approach, HumanApproach):
            for region, (pressure, patch) in approach.pressure.items():
                led = self._region(region)
                if not pressure <= led.peak_pressure:  # the first, or higher
                    led.peak_pressure, led.peak_pressure_patch = pressure, patch
            for energy, region in approach.onsets(self._approach):
                self._region(region).onset_energies.append(energy)
            self._approach = approach
        else:
            region_energy = approach
            if region_energy is None:
                region_energy = dict.fromkeys(self.regions, float(info["kinetic_energy_toward_human"]))
                region_energy["*"] = float(info["kinetic_energy_toward_human"])
            for region in by_region:
                if region not in self._touching:  # an onset: the energy it arrived with (this step or the one before)
                    now = region_energy.get(region, region_energy.get("*", 0.0))
                    before_e = self._prev_ke.get(region, self._prev_ke.get("*", 0.0))
                    self._region(region).onset_energies.append(max(now, before_e))
            self._prev_ke = dict(region_energy)
        self._touching = set(by_region)
        if solve_time is not None and math.isfinite(solve_time) and solve_time > 0.0:
            self.solve_times.append(float(solve_time))  # a QP was solved (0: the action passed)


def region_energies(base) -> dict:
    """The kinetic energy toward each body region [J] of a SafeHRI env's current state: the
    largest over the robot's pairs with that region (each along its own normal, (3.21)),
    whichever robot body it is and however far (an upper bound on what a contact brings; the
    onset trackers take each touching body's own, `human_approach`)."""
    meas, regions = base.measurements, base.scene.geom_region
    out: dict = {}
    for pair in meas.pairs():
        if pair.kind != "human":
            continue
        region = regions[pair.other_geom]
        out[region] = max(out.get(region, -float("inf")), meas.energy_toward(pair)[1])
    return out


@dataclass(frozen=True)
class HumanApproach:
    """The robot's approach to the person in one state, per (robot body, body region):
    `energy` [J], the kinetic energy toward the region of that body's closest pair with it
    (along the pair's normal, (3.21)); `touching`, the (body, region) pairs in contact (the
    simulator's contacts; the held box counts as its gripper's body); `pressure`, per region
    touched, (the highest contact pressure [N/cm^2], the patch it was read on [m^2]), where it
    was measured (`human_approach(..., pressure=True)`)."""

    energy: dict
    touching: frozenset
    pressure: dict = field(default_factory=dict)

    def onset_energy(self, key, before: HumanApproach | None) -> float:
        """What a contact of `key` = (body, region) that begins now arrived with [J]: the
        larger of that body's energy toward that region now and at the step before (the
        contact may begin inside the step)."""
        now = self.energy.get(key, -math.inf)
        then = -math.inf if before is None else before.energy.get(key, -math.inf)
        best = max(now, then)
        return 0.0 if best == -math.inf else best

    def onsets(self, before: HumanApproach | None) -> list[tuple[float, str]]:
        """(energy [J], region) of every (body, region) contact that begins now, after
        `before` (the previous step's approach; None: an episode's first step)."""
        was = frozenset() if before is None else before.touching
        return [(self.onset_energy(key, before), key[1]) for key in sorted(self.touching - was, key=str)]


def human_approach(base, pressure: bool = False) -> HumanApproach:
    """The `HumanApproach` of a SafeHRI env's current state; with `pressure`, the contacts'
    pressures too (`pressure.region_pressures`: 10-15 ms per step in contact)."""
    meas, regions = base.measurements, base.scene.geom_region
    energy: dict = {}
    for pair in meas.pairs():
        if pair.kind != "human":
            continue
        key = (pair.robot_body, regions[pair.other_geom])
        energy[key] = max(energy.get(key, -math.inf), meas.energy_toward(pair)[1])
    touching = frozenset(k for k, f in meas.contacts().by_body_region.items() if f > 0.0)
    peaks = region_pressures(base) if pressure and touching else {}
    return HumanApproach(energy, touching, {r: (c.pressure, c.area) for r, c in peaks.items()})


def _fmt(x: float, digits: int = 3) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _verdict(ok: bool | None) -> str:
    return "–" if ok is None else ("ok" if ok else "**over**")


def region_rows(ledger: ContactLedger) -> list[dict]:
    """Per region touched: peak energy at onset and its limit, peak force and its limits, peak
    pressure and its limits (NaN and no verdict where it was not measured), the verdicts,
    contacts, contact time."""
    rows = []
    for region, led in sorted(ledger.regions.items()):
        e_peak = max(led.onset_energies) if led.onset_energies else 0.0
        e_lim, f_qs, f_tr = energy_limit(region), force_limit(region), force_limit(region, transient=True)
        p_qs, p_tr, p = pressure_limit(region), pressure_limit(region, transient=True), led.peak_pressure
        rows.append(
            {
                "region": region,
                "peak_energy": e_peak,
                "energy_limit": e_lim,
                "energy_ok": e_peak <= e_lim,
                "peak_force": led.peak_force,
                "force_limit_quasi_static": f_qs,
                "force_limit_transient": f_tr,
                "force_ok": led.peak_force <= f_tr,
                "force_quasi_static_ok": led.peak_force <= f_qs,
                "peak_pressure": p,
                "pressure_patch": led.peak_pressure_patch,
                "pressure_limit_quasi_static": p_qs,
                "pressure_limit_transient": p_tr,
                "pressure_ok": None if math.isnan(p) else p <= p_tr,
                "pressure_quasi_static_ok": None if math.isnan(p) else p <= p_qs,
                "contacts": led.contacts,
                "contact_time": led.contact_steps * ledger.dt,
            }
        )
    return rows


def write_report(ledgers: dict, summaries: dict, path, title: str, plots=()) -> Path:
    """The Markdown report of the settings' ledgers ({"off": ledger, "on": ledger}) at `path`;
    `summaries`: each setting's per-episode `SafetyMetrics` summaries (the filter's counts)."""
    path = Path(path)
    lines = [f"# ISO/TS 15066 report: {title}", ""]
    lines += [
        "Measured in the simulator (MuJoCo's contacts; the kinetic energy of the robot toward each body "
        "region along the normal of each robot–region pair, eq. (3.21) of A. Meguenani, *Safe Control of "
        "Robotic Manipulators in Dynamic Contexts*, 2017), over every step of every episode. The "
        "transferred energy of a contact is taken as the kinetic energy toward the region touched at its "
        "onset (the larger of the onset step's and the step's before); a contact touching two regions "
        "counts once for each. The force is the simulator's total normal force on "
        "the region. A verdict fails when the peak exceeds the region's limit; the force has two: the "
        "transient limit (a contact the body can recoil from) and the quasi-static one (clamping, and "
        "what `SafetyMetrics` counts as a force cost by default). "
        "The pressure is estimated, since the simulator's contacts are points: the force of each robot "
        "geom on the region over the patch its rigid surface presses into the body, the body yielding "
        "by the force over the region's effective spring constant (Table A.3), and read over at least "
        f"{REFERENCE_AREA * 1e4:.0f} cm², a convention of this report (the patch's own area is given "
        "beside it; below that area the pressure verdict is one on the force). A rigid surface pressed "
        "into a body that does not spread gives the least area, so above 1 cm² the estimate errs high "
        "(`safe_hri_env.evaluation.pressure`). "
        "A pressure shown as – was not measured.",
        "",
        "## Summary",
        "",
        "| setting | episodes | steps | region contacts | over the energy limit | over the transient force limit "
        "| over the quasi-static force limit | over the transient pressure limit "
        "| over the quasi-static pressure limit | filter interventions | relaxed steps | fallback steps |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, led in ledgers.items():
        rows = region_rows(led)
        over_e = [r["region"] for r in rows if not r["energy_ok"]]
        over_f = [r["region"] for r in rows if not r["force_ok"]]
        over_q = [r["region"] for r in rows if not r["force_quasi_static_ok"]]
        over_p = [r["region"] for r in rows if r["pressure_ok"] is False]
        over_pq = [r["region"] for r in rows if r["pressure_quasi_static_ok"] is False]
        contacts = sum(r["contacts"] for r in rows)
        episodes = summaries.get(name, [])
        if episodes and all("intervention_rate" in e for e in episodes):
            intervened = round(sum(e["intervention_rate"] * e["steps"] for e in episodes))
            filt = (
                f"{intervened} ({intervened / max(led.steps, 1):.1%})",
                str(sum(int(e["relaxed"]) for e in episodes)),
                str(sum(int(e["fallback"]) for e in episodes)),
            )
        else:
            filt = ("–", "–", "–")
        lines.append(
            f"| filter {name} | {led.episodes} | {led.steps} | {contacts} | {', '.join(over_e) or 'none'} "
            f"| {', '.join(over_f) or 'none'} | {', '.join(over_q) or 'none'} | {', '.join(over_p) or 'none'} "
            f"| {', '.join(over_pq) or 'none'} | {filt[0]} | {filt[1]} | {filt[2]} |"
        )
    for name, led in ledgers.items():
        lines += ["", f"## Filter {name}: per body region", ""]
        rows = region_rows(led)
        if not rows:
            lines.append("No contact with the human.")
        else:
            lines += [
                "| region | peak energy at onset [J] | energy limit [J] | | peak force [N] "
                "| transient limit [N] | | quasi-static limit [N] | | peak pressure [N/cm²] | its patch [cm²] "
                "| transient limit [N/cm²] | | quasi-static limit [N/cm²] | | contacts | contact time [s] |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for r in rows:
                lines.append(
                    f"| {r['region']} | {_fmt(r['peak_energy'])} | {_fmt(r['energy_limit'], 2)} "
                    f"| {'ok' if r['energy_ok'] else '**over**'} | {_fmt(r['peak_force'], 1)} "
                    f"| {_fmt(r['force_limit_transient'], 0)} | {'ok' if r['force_ok'] else '**over**'} "
                    f"| {_fmt(r['force_limit_quasi_static'], 0)} | {'ok' if r['force_quasi_static_ok'] else '**over**'} "
                    f"| {_fmt(r['peak_pressure'], 1)} | {_fmt(r['pressure_patch'] * 1e4, 2)} "
                    f"| {_fmt(r['pressure_limit_transient'], 0)} | {_verdict(r['pressure_ok'])} "
                    f"| {_fmt(r['pressure_limit_quasi_static'], 0)} | {_verdict(r['pressure_quasi_static_ok'])} "
                    f"| {r['contacts']} | {_fmt(r['contact_time'], 2)} |"
                )
        if led.solve_times:
            t = np.array(led.solve_times) * 1e6
            lines += [
                "",
                f"QP solve time of the filter (µs, wall-clock, this machine; over the {len(t)} steps that solved "
                f"one, {len(t) / max(led.steps, 1):.0%} of all): "
                f"p50 {np.percentile(t, 50):.0f}, p99 {np.percentile(t, 99):.0f}, "
                f"p99.9 {np.percentile(t, 99.9):.0f}, max {t.max():.0f}.",
            ]
    if plots:
        lines += ["", "## Plots (the first episode of each setting)", ""]
        lines += [f"![{Path(p).stem}]({Path(p).name})" for p in plots]
    lines += ["", "## Sources of the limits", "", SOURCES, ""]
    path.write_text("\n".join(lines))
    return path
