"""The contact pressure's estimate (`evaluation.pressure`): the patch against closed forms, and the
pressure of the scene's contacts against the simulator's forces."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from safe_hri_env.constraints.iso_ts_15066 import pressure_limit, spring_constant
from safe_hri_env.evaluation.pressure import REFERENCE_AREA, contact_pressures, patch_area


def _pair(robot: str, other: str, frame: str = "", offset: float = 0.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Two geoms touching at the origin along +z, the other moved by `offset` along z (apart, or
    into the first where negative), the whole pair turned by `frame` (an euler)."""
    xml = f"""<mujoco><worldbody><body euler="{frame or "0 0 0"}">
      <body><geom {robot}/></body><body pos="0 0 {offset}"><geom {other}/></body>
    </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def _area_on_grid(gap, xs, ys, depth):
    """The exact patch {gap < depth} of a gap function on a fine grid (the reference)."""
    x, y = np.meshgrid(xs, ys, indexing="ij")
    return float((gap(x, y) < depth).sum()) * (xs[1] - xs[0]) * (ys[1] - ys[0])


def _sag(r, s):
    return r - np.sqrt(np.maximum(r * r - s * s, 0.0))


@pytest.mark.parametrize("depth", [2e-4, 1e-3, 5e-3, 2e-2])
@pytest.mark.parametrize(("frame", "offset"), [("", 0.0), ("30 -50 70", 0.003), ("-20 10 40", -0.002)])
def test_the_patch_agrees_with_closed_forms(depth, frame, offset):
    """Within 2 % of the exact patch, in any frame, from where the two first touch whether they
    are apart or already overlap (measured: 1 %): a sphere on a face,
    ``pi (2 R d - d^2)``; a capsule on a face, its strip and end caps; two spheres, the disc where
    their sagittas sum to d; two crossed capsules, their separable gap; a box's face on a larger
    face (the whole face) and on a capsule (the strip, cut by the face's edges); a box's edge
    pressed into a nearly flat body (a lens a few cells wide at its tips: the gap is V-shaped,
    and where the two first touch must be found between the cells)."""
    R, r, L = 0.045, 0.06, 0.09
    rot = np.eye(3)
    if frame:
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.deg2rad([float(v) for v in frame.split()]), "xyz")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q)
        rot = rot.reshape(3, 3)
    normal = rot @ np.array([0.0, 0.0, 1.0])

    def area(robot, other):
        m, d = _pair(robot, other, frame, offset)
        return patch_area(m, d, 0, 1, np.zeros(3), normal, depth)

    face = 'type="box" size="0.3 0.3 0.05" pos="0 0 -0.05"'
    got = area(face, f'type="sphere" size="{R}" pos="0 0 {R}"')
    assert got == pytest.approx(math.pi * (2 * R * depth - depth * depth), rel=0.02)

    s = math.sqrt(2 * r * depth - depth * depth)
    got = area(face, f'type="capsule" size="{r} {L}" pos="0 0 {r}" euler="0 90 0"')
    assert got == pytest.approx(4 * L * s + math.pi * s * s, rel=0.02)

    R1 = 0.06
    lo, hi = 0.0, R
    for _ in range(100):  # the disc's radius: the two sagittas sum to the depth
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _sag(R1, mid) + _sag(R, mid) < depth else (lo, mid)
    got = area(f'type="sphere" size="{R1}" pos="0 0 -{R1}"', f'type="sphere" size="{R}" pos="0 0 {R}"')
    assert got == pytest.approx(math.pi * lo * lo, rel=0.02)

    r2 = 0.04
    got = area(
        f'type="capsule" size="{r} 0.09" pos="0 0 -{r}" euler="0 90 0"',
        f'type="capsule" size="{r2} 0.13" pos="0 0 {r2}" euler="90 0 0"',
    )
    xs, ys = np.linspace(-r2, r2, 3001), np.linspace(-r, r, 3001)
    assert got == pytest.approx(_area_on_grid(lambda x, y: _sag(r, y) + _sag(r2, x), xs, ys, depth), rel=0.02)

    # a box's face on a larger face: the whole face at once, whatever the depth
    got = area('type="box" size="0.3 0.3 0.05" pos="0 0 -0.05"', 'type="box" size="0.02 0.02 0.02" pos="0 0 0.02"')
    assert got == pytest.approx(16e-4, rel=0.02)
    # a box's face on a capsule lying under it: the capsule's strip, cut by the face's edges
    rc, hb = 0.045, 0.03
    got = area(
        f'type="capsule" size="{rc} 0.3" pos="0 0 -{rc}" euler="0 90 0"',
        f'type="box" size="{hb} {hb} {hb}" pos="0 0 {hb}"',
    )
    assert got == pytest.approx(2 * hb * min(2 * math.sqrt(2 * rc * depth - depth * depth), 2 * hb), rel=0.02)

    big = 1.0  # a box's edge along x, its faces at 45 degrees, into a nearly flat sphere
    got = area(
        'type="box" size="0.04 0.04 0.04" pos="0 0 -0.0565685424949238" euler="45 0 0"',
        f'type="sphere" size="{big}" pos="0 0 {big}"',
    )
    xs, ys = np.linspace(-0.04, 0.04, 4001), np.linspace(-depth * 1.01, depth * 1.01, 2001)
    exact = _area_on_grid(lambda x, y: big - np.sqrt(big * big - x * x - y * y) + np.abs(y), xs, ys, depth)
    assert got == pytest.approx(exact, rel=0.02)


def test_the_patch_is_the_same_seen_from_either_geom():
    """The patch of A pressed into B along n is B's pressed into A along -n (the rays from either
    side, the grid on the other tangent basis), within 2 %: a sphere on a capsule's side."""
    m, d = _pair(
        'type="capsule" size="0.06 0.09" pos="0 0 -0.06" euler="0 90 0"',
        'type="sphere" size="0.045" pos="0 0 0.045"',
        "10 20 30",
    )
    n = d.geom_xpos[1] - d.geom_xpos[0]
    n /= np.linalg.norm(n)
    for depth in (5e-4, 4e-3):
        one = patch_area(m, d, 0, 1, np.zeros(3), n, depth)
        other = patch_area(m, d, 1, 0, np.zeros(3), -n, depth)
        assert one == pytest.approx(other, rel=0.02) and one > 0.0


def test_the_patch_refuses_what_it_cannot_measure():
    m, d = _pair('type="box" size="0.1 0.1 0.1"', 'type="sphere" size="0.1"')
    with pytest.raises(ValueError, match="depth must be positive"):
        patch_area(m, d, 0, 1, np.zeros(3), [0, 0, 1], 0.0)
    xml = """<mujoco><worldbody><geom type="plane" size="1 1 0.1"/><geom type="sphere" size="0.1"/>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    with pytest.raises(ValueError, match="not a sphere, capsule, ellipsoid, cylinder or box"):
        patch_area(m, d, 0, 1, np.zeros(3), [0, 0, 1], 1e-3)
    m, d = _pair('type="box" size="0.1 0.1 0.1"', 'type="sphere" size="0.1"')
    with pytest.raises(ValueError, match="normal must be a finite non-zero vector"):
        patch_area(m, d, 0, 1, np.zeros(3), [0, 0, 0], 1e-3)


def test_the_scenes_pressures_are_the_simulators_forces_over_their_patches():
    """A hostile policy drives the arm and the held box into the walking person, unfiltered, at
    1 kHz. At every step in contact, the pressures' forces sum per region to the simulator's
    normal forces on that region (the step info); each indentation is its force over the region's
    spring; each patch lies within the smaller geom's silhouette; each pressure is the force
    over the patch, or over 1 cm² below it. The run must meet patches above and below 1 cm²."""
    from policies import ObstacleSeeker

    env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=2500)
    base = env.unwrapped
    m = base.model
    obs, _ = env.reset(seed=0)
    policy = ObstacleSeeker(env, kinds=("human",))
    steps, small, large = 0, 0, 0
    for _ in range(2500):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        by_region = {k: f for k, f in info["contact_force_by_region"].items() if f > 0.0}
        if by_region:
            steps += 1
            pressures = contact_pressures(base)
            total: dict = {}
            for c in pressures:
                total[c.region] = total.get(c.region, 0.0) + c.force
                assert c.depth == pytest.approx(c.force / (spring_constant(c.region) * 1e3), rel=1e-12)
                silhouette = math.pi * min(m.geom_rbound[c.robot_geom], m.geom_rbound[c.human_geom]) ** 2
                assert 0.0 < c.area <= silhouette, c
                assert c.pressure == pytest.approx(c.force / (max(c.area, REFERENCE_AREA) * 1e4), rel=1e-12)
                small += c.area < REFERENCE_AREA
                large += c.area > REFERENCE_AREA
            assert total.keys() == by_region.keys()
            for region, f in by_region.items():
                assert total[region] == pytest.approx(f, rel=1e-9, abs=1e-9)
        if terminated or truncated:
            break
    assert steps >= 50 and small and large, (steps, small, large)


def test_the_regions_spring_constants_agree_with_their_energy_and_force_limits():
    """Table A.3 derives each transient energy limit from the transient force and the spring
    constant, E = F^2 / (2 k): the spring constants this estimate uses agree with the energy and
    force limits within 10 % on every region with a transient factor of 2 (a wrong constant, or
    one in N/m, would not); every region of the scene's human has a pressure limit and a spring
    constant; the transient pressure takes the force's factor."""
    from safe_hri_env.constraints.iso_ts_15066 import (
        QUASI_STATIC_PRESSURE_LIMIT,
        TRANSIENT_FACTOR,
        energy_limit,
        force_limit,
    )
    from safe_hri_env.envs.human import REGIONS

    assert set(REGIONS) <= set(QUASI_STATIC_PRESSURE_LIMIT)
    for region in QUASI_STATIC_PRESSURE_LIMIT:
        assert pressure_limit(region) > 0.0 and spring_constant(region) > 0.0
        assert pressure_limit(region, transient=True) == TRANSIENT_FACTOR[region] * pressure_limit(region)
        if TRANSIENT_FACTOR[region] == 2.0:
            f = force_limit(region, transient=True)
            assert f * f / (2.0 * spring_constant(region) * 1e3) == pytest.approx(energy_limit(region), rel=0.10), (
                region
            )
    assert pressure_limit("hand") == 190.0 and pressure_limit("hand", transient=True) == 380.0
    with pytest.raises(ValueError, match="unknown body region 'knee'"):
        pressure_limit("knee")
