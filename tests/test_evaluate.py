"""`safe-hri evaluate`: side-by-side table, per-episode CSV/JSON, plots, headless MP4."""

import csv
import json

import imageio
import numpy as np
import pytest

from safe_hri_cli import main as cli
from safe_hri_cli.registry import policy_factory
from safe_hri_env.evaluation import evaluate, format_table


def test_random_policy_side_by_side_with_video(tmp_path):
    results, _files = evaluate(
        policy_factory("random"),
        "SafeHRI-Reach-v0",
        "human_random",
        ("off", "on"),
        episodes=2,
        seed=5,
        out=tmp_path,
        seconds=0.6,
        video=True,
        progress=False,
        label="random",
    )
    assert set(results) == {"off", "on"} and all(len(v) == 2 for v in results.values())
    # random full torques break the limits within 0.6 s; the filter keeps them
    assert sum(r["hard_violations"] for r in results["off"]) > 0
    assert all(r["hard_violations"] == 0 for r in results["on"])
    with open(tmp_path / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["filter"], r["seed"]) for r in rows] == [("off", "5"), ("off", "6"), ("on", "5"), ("on", "6")]
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert data["config"]["policy"] == "random" and len(data["episodes"]) == 4
    for name in ("ke_vs_distance.png", "forces.png", "video_filter_off.mp4", "video_filter_on.mp4"):
        assert (tmp_path / name).stat().st_size > 1000, name
    frames = imageio.mimread(tmp_path / "video_filter_on.mp4")
    assert len(frames) >= 10 and frames[0].std() > 5
    table = format_table({f"filter {k}": v for k, v in results.items()})
    assert "hard-limit violations" in table and "filter on" in table


def test_cli_scripted_pickplace_table(tmp_path, capsys):
    code = cli.main(
        [
            "evaluate",
            "--policy",
            "scripted",
            "--env",
            "pickplace",
            "--scenario",
            "free",
            "--filter",
            "on",
            "--episodes",
            "1",
            "--seconds",
            "1.0",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "filter on" in out and "filter off" not in out and "episodes.csv" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--episodes", "0"], "episodes must be >= 1"),
        (["--scenario", "moon"], "unknown scenario 'moon'"),
        (["--policy", "missing.zip"], "no model file missing.zip"),
    ],
)
def test_bad_arguments_exit_with_a_named_error(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        cli.main(["evaluate", "--out", str(tmp_path), "--no-progress"] + args)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_contact_induced_violations_follow_the_excursion_rule():
    from safe_hri_env.evaluation import contact_induced

    t = np.arange(10) * 0.1
    violation = np.array([0, 1, 1, 1, 0, 1, 1, 0, 0, 1], bool)
    contact = np.array([0, 1, 0, 0, 0, 0, 0, 0, 1, 0], bool)
    # steps 1-3: in contact, then the same excursion; 5-6: a new one 0.4 s after contact;
    # 9: 0.1 s after the second contact
    assert contact_induced(violation, contact, t, grace=0.15).tolist() == [
        False,
        True,
        True,
        True,
        False,
        False,
        False,
        False,
        False,
        True,
    ]


def test_demo_prints_the_side_by_side_table_and_writes_the_figure(tmp_path, capsys):
    from safe_hri_cli import main as cli

    code = cli.main(["demo", "--seconds", "0.3", "--no-video", "--no-progress", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "unfiltered" in out and "filtered" in out and "placements" in out
    assert (tmp_path / "demo_human_crossing.png").stat().st_size > 1000


def test_layers_import_downward_only():
    """safe_hri_env never imports the policies or the console script (no package loop),
    and policies never import the console script."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rules = {"safe_hri_env": ("policies", "safe_hri_cli"), "policies": ("safe_hri_cli",)}
    for package, forbidden in rules.items():
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else ([node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                )
                for name in names:
                    assert name.split(".")[0] not in forbidden, f"{path} imports {name}"


def test_the_energy_plot_keeps_every_point_and_draws_each_regions_law_everywhere():
    """`ke_vs_distance.png`'s data: no point is dropped (the largest energy, 2 m out, is on
    it), each body region met has its own smooth E_lim(d) (with e_safe="iso" the regions'
    limits differ: one curve through mixed regions was jagged), and beyond d_max the plot says
    what the law allows there; `forces.png` has a wall panel only where there is a wall."""
    import numpy as np

    from safe_hri_env import KineticEnergyLimit
    from safe_hri_env.evaluation.evaluate import force_panels, ke_plot_data

    d = np.array([0.05, 0.12, 0.25, 0.6, 2.0, 5.0])
    series = {
        "on": {
            "distance": d,
            "ke_toward_human": np.array([0.1, 0.3, 0.5, 1.0, 4.0, 0.0]),
            "closest_region": ["hand", "chest", "hand", "chest", "none", "none"],
        },
    }
    iso = KineticEnergyLimit(e_safe="iso")
    data = ke_plot_data(series, iso)
    dd, ee = data["points"]["on"]
    assert dd.max() == 5.0 and ee.max() == 4.0  # nothing dropped beyond 1 m
    assert set(data["laws"]) == {"E_lim(d), hand", "E_lim(d), chest"}
    for region in ("hand", "chest"):
        grid, lim = data["laws"][f"E_lim(d), {region}"]
        np.testing.assert_allclose(lim, [iso.limit(x, region) for x in grid])
        assert np.all(np.diff(lim) >= 0.0)  # one region per curve: no jumps between regions
    assert data["d_max"] == iso.d_max  # inf beyond d_max: the plot marks where the law ends
    capped = KineticEnergyLimit(e_safe=0.05, e_c_max=3.0)
    data = ke_plot_data(series, capped)
    ((grid, lim),) = data["laws"].values()
    assert grid.max() == 5.0 and np.all(lim[grid > capped.d_max] == 3.0) and data["d_max"] is None
    assert [k for k, _ in force_panels(False)] == ["force_human"]
    assert [k for k, _ in force_panels(True)] == ["force_human", "force_wall"]


def test_the_iso_report_accounts_every_contact_against_its_regions_limits(tmp_path):
    """`evaluate(report=True)`: the thesis controller in human_crossing strikes the human's hand
    unfiltered (over the hand's 0.49 J); filtered it no longer touches the person (the law counts
    her approach over the arm's braking), so the filtered verdicts are taken on a hostile policy
    that drives the cup into her (`ObstacleSeeker`, 1 kHz), within every region's limit. The
    report's per-region figures agree with the episode summaries of SafetyMetrics (peak force,
    energy at the first impact)."""
    from policies import ObstacleSeeker
    from safe_hri_env.constraints.iso_ts_15066 import energy_limit
    from safe_hri_env.evaluation.iso_report import ContactLedger, region_rows

    ledgers = {}
    real = ContactLedger.__init__

    def keep(self, dt):  # keep the ledgers evaluate builds, to check them against the summaries
        real(self, dt)
        ledgers[len(ledgers)] = self

    import safe_hri_env.evaluation.iso_report as iso

    iso.ContactLedger.__init__ = keep
    try:
        results, files = evaluate(
            policy_factory("scripted"), "SafeHRI-PickPlace-v0", "human_crossing", ("off",), episodes=1,
            seed=0, out=tmp_path, seconds=8.0, frame_skip=1, progress=False, report=True,
        )  # fmt: skip
        filtered, _ = evaluate(
            lambda env, seed: ObstacleSeeker(env, kinds=("human",)), "SafeHRI-PickPlace-v0", "human_crossing",
            ("on",), episodes=1, seed=0, out=tmp_path / "on", seconds=4.0, frame_skip=1, progress=False,
            report=True,
        )  # fmt: skip
    finally:
        iso.ContactLedger.__init__ = real
    results.update(filtered)
    report = tmp_path / "iso_ts_15066_report.md"
    assert str(report) in files
    text = report.read_text()
    assert "ISO/TS 15066:2016" in text and "peak pressure [N/cm²]" in text
    off, on = (region_rows(ledgers[i]) for i in (0, 1))
    for r in off + on:  # every region touched had its pressure estimated, and judged
        assert r["peak_pressure"] > 0.0 and r["pressure_patch"] > 0.0 and r["pressure_ok"] is not None, r
    hand_off = next(r for r in off if r["region"] == "hand")
    assert hand_off["peak_energy"] > energy_limit("hand") and not hand_off["energy_ok"]
    assert on, "the filtered arm never touched the human: the filtered verdicts would be vacuous"
    assert all(r["energy_ok"] for r in on), on
    for setting, rows in (("off", off), ("on", on)):
        summary = results[setting][0]
        peak = max(r["peak_force"] for r in rows)
        assert peak <= summary["peak_force_human"] + 1e-9  # a region's force is part of the total
        # the steps in contact with some region: at least those of the longest, at most all of them
        times = [r["contact_time"] for r in rows]
        assert max(times) - 1e-9 <= summary["contact_time"] <= sum(times) + 1e-9
    assert ledgers[1].solve_times and not ledgers[0].solve_times  # the filter's QPs, timed
    assert "| – | – | – |" in text  # the filter's counts only where it is on
    on_text = (tmp_path / "on" / "iso_ts_15066_report.md").read_text()
    assert "| filter on | 1 | 4000 |" in on_text


def test_a_contact_onset_takes_the_energy_of_the_body_that_touches():
    """Per (robot body, body region): a body that starts touching a region is an onset with its
    own energy toward that region, the larger of now and the step before; a faster body that
    does not touch is not the contact's energy (before, the region's largest energy over all
    bodies read a forearm 15 cm away as a wrist's touch, 2.7 J instead of 0.3 J); a contact
    that goes on is no new onset; the report's ledger counts the same."""
    from safe_hri_env.evaluation import HumanContactOnsets
    from safe_hri_env.evaluation.iso_report import ContactLedger, HumanApproach

    far, wrist = (5, "abdomen"), (7, "abdomen")
    steps = [
        HumanApproach({far: 2.7, wrist: 0.3}, frozenset()),
        HumanApproach({far: 2.7, wrist: 0.1}, frozenset({wrist})),
        HumanApproach({far: 2.6, wrist: 0.0}, frozenset({wrist})),
        HumanApproach({far: 2.5, wrist: 0.0}, frozenset({wrist, far})),
    ]
    forces = [{}, {"abdomen": 10.0}, {"abdomen": 12.0}, {"abdomen": 30.0}]
    onsets, ledger = HumanContactOnsets(), ContactLedger(0.001)
    ledger.start_episode()
    for approach, force in zip(steps, forces, strict=True):
        info = {"contact_force_by_region": force, "kinetic_energy_toward_human": 9.9}
        onsets.update(info, approach)
        ledger.update(info, None, approach)
    assert onsets.onsets == [(0.3, "abdomen"), (2.6, "abdomen")]
    led = ledger.regions["abdomen"]
    assert led.onset_energies == [0.3, 2.6] and led.contacts == 1 and led.contact_steps == 3


def test_the_report_judges_each_regions_peak_pressure_against_its_limits(tmp_path):
    """The ledger keeps each region's highest pressure and the patch it was read on; the report
    judges it against the region's transient and quasi-static limits (the hand: 380 and 190
    N/cm²), names the region in the summary when over, and shows – where none was measured."""
    from safe_hri_env.evaluation.iso_report import ContactLedger, HumanApproach, region_rows, write_report

    wrist, elbow = (7, "hand"), (5, "chest")
    steps = [
        HumanApproach({wrist: 0.1}, frozenset({wrist}), {"hand": (150.0, 2e-4)}),
        HumanApproach({wrist: 0.1}, frozenset({wrist}), {"hand": (250.0, 0.5e-4)}),
        HumanApproach({wrist: 0.1}, frozenset({wrist}), {"hand": (200.0, 1e-4)}),
        HumanApproach({elbow: 0.1}, frozenset({elbow})),  # touching, no pressure measured
    ]
    forces = [{"hand": 30.0}, {"hand": 25.0}, {"hand": 20.0}, {"chest": 5.0}]
    ledger = ContactLedger(0.001)
    ledger.start_episode()
    for approach, force in zip(steps, forces, strict=True):
        ledger.update({"contact_force_by_region": force, "kinetic_energy_toward_human": 0.0}, None, approach)
    rows = {r["region"]: r for r in region_rows(ledger)}
    hand, chest = rows["hand"], rows["chest"]
    assert hand["peak_pressure"] == 250.0 and hand["pressure_patch"] == 0.5e-4
    assert hand["pressure_ok"] and not hand["pressure_quasi_static_ok"]
    assert chest["pressure_ok"] is None and chest["pressure_quasi_static_ok"] is None
    text = write_report({"off": ledger}, {}, tmp_path / "r.md", "t").read_text()
    summary = next(line for line in text.splitlines() if line.startswith("| filter off"))
    assert summary.split("|")[8:10] == [" none ", " hand "], summary  # transient, quasi-static pressure
    hand_line = next(line for line in text.splitlines() if line.startswith("| hand"))
    assert "| 250.0 | 0.50 | 380 | ok | 190 | **over** |" in hand_line, hand_line
    chest_line = next(line for line in text.splitlines() if line.startswith("| chest"))
    assert "| – | – | 240 | – | 120 | – |" in chest_line, chest_line


def test_the_onset_energy_is_within_the_arms_kinetic_energy():
    """In the scene: the hostile seeker strikes the person unfiltered; at every onset the
    touching pair is one of MuJoCo's contacts between that robot body and that region, and the
    energy counted is at most the arm's whole kinetic energy 1/2 v^T M v at that step or the
    one before (the energy along one direction cannot exceed it: a wrong m_eq or speed would)."""
    import gymnasium as gym
    import mujoco

    from policies import ObstacleSeeker
    from safe_hri_env.evaluation.iso_report import human_approach

    env = gym.make("SafeHRI-Reach-v0", scenario="human_random", frame_skip=1, max_episode_steps=3000)
    base = env.unwrapped
    m, d, sc = base.model, base.data, base.scene
    obs, _ = env.reset(seed=0)
    policy = ObstacleSeeker(env, kinds=("human",))
    M = np.zeros((m.nv, m.nv))
    dofs = sc.qvel_idx
    prev, prev_ke, checked = None, 0.0, 0
    for _ in range(3000):
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        mujoco.mj_fullM(m, d, M)
        v = d.qvel[dofs]
        ke = 0.5 * float(v @ M[np.ix_(dofs, dofs)] @ v)
        approach = human_approach(base)
        was = set() if prev is None else prev.touching
        for body, region in approach.touching - was:
            geoms = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in (d.contact[i] for i in range(d.ncon))}
            assert any(
                (int(m.geom_bodyid[g1]) == body and sc.geom_region.get(g2) == region)
                or (int(m.geom_bodyid[g2]) == body and sc.geom_region.get(g1) == region)
                for g1, g2 in geoms
            ), (body, region)
            e = approach.onset_energy((body, region), prev)
            assert e <= max(ke, prev_ke) * (1 + 1e-9) + 1e-12, (body, region, e, ke, prev_ke)
            checked += 1
        prev, prev_ke = approach, ke
        if terminated or truncated:
            break
    assert checked >= 20, checked  # the seeker struck the person often enough to test anything
