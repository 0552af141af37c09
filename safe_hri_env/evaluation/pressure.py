"""Contact pressure on the person: each robot–body-region contact's force over its patch's area.

MuJoCo's contacts are points with a force; ISO/TS 15066's pressure limits (Table A.2) bound the
force over the area it is spread on. The area is estimated from the two bodies' shapes and the
tissue's indentation:

* **The indentation.** The region yields as its effective spring (Table A.3): a force F presses
  the robot's surface ``delta = F / k`` into it.
* **The patch.** The undeformed body surface, moved by ``delta`` along the contact's normal into
  the robot's rigid surface from where the two first touch, overlaps it over a patch. Its area is
  measured in the contact's tangent plane on a grid of rays cast at the two geoms (MuJoCo's own
  `mju_rayGeom`), refined until the patch spans many cells.

* **The pressure** is the force over the patch, or over ``REFERENCE_AREA`` (1 cm^2) where the
  patch is smaller. Table A.2 gives its limits per square centimetre, as pain thresholds measured
  under a probe of about that size; below it the model's area shrinks with the force at a
  corner (a cube's corner pressed into the body by delta spreads F over an area of order
  delta^2), so a graze of 0.1 N would read as thousands of N/cm^2. Below the reference area the
  verdict is therefore one on the force, ``F <= p_limit * 1 cm^2``; the patch's own area is
  reported beside it.

The patch is that of a rigid indenter in a surface that does not spread: a real body's soft
tissue wraps around the indenter and spreads the load over more area, so the pressure estimated
is an upper bound of the mean pressure under this model, and a sharp edge (a box's, a cylinder's
rim) gives the high pressure it would. Several MuJoCo contacts between the same two geoms are one
contact, with their forces summed. A sphere of radius R pressed into a flat body gives the
familiar ``A = pi (2 R delta - delta^2)``; the tests check the grid against such closed forms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from safe_hri_env.constraints.iso_ts_15066 import spring_constant

#: the smallest area a contact's force is read over [m^2] (module docstring)
REFERENCE_AREA = 1e-4
#: grid points per side of one round of rays
GRID = 33
#: rounds of refinement at most (the first covers the smaller geom's whole silhouette)
ROUNDS = 6
#: a refined round (on the patch's own axes) whose patch spans at least this many cells along
#: each axis ends it
MIN_SPAN = 24
_RAY_TYPES = frozenset(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_BOX,
    )
)


@dataclass(frozen=True)
class ContactPressure:
    """One robot geom pressing one body region's geom: `force` [N] (the normal forces of their
    contacts), `depth` [m] (the indentation F / k), `area` [m^2] (the patch), `pressure`
    [N/cm^2] (F over the patch, or over `REFERENCE_AREA` where the patch is smaller)."""

    region: str
    robot_geom: int
    human_geom: int
    force: float
    depth: float
    area: float
    pressure: float


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array((1.0, 0.0, 0.0)) if abs(n[0]) < 0.9 else np.array((0.0, 1.0, 0.0))
    t1 = np.cross(n, a)
    t1 /= math.sqrt(t1 @ t1)
    return t1, np.cross(n, t1)


def _heights(model, data, geom: int, points: np.ndarray, n: np.ndarray, reach: float, sign: float) -> np.ndarray:
    """Height along `n` of `geom`'s surface above each of `points` (the tangent plane's):
    sign +1, the surface facing +n, hit by rays from ``+reach`` toward -n (-inf where a ray
    misses); sign -1, the surface facing -n, by rays from ``-reach`` toward +n (+inf)."""
    pos, mat, size = data.geom_xpos[geom], data.geom_xmat[geom], model.geom_size[geom]
    typ = int(model.geom_type[geom])
    vec = -sign * n
    start = points + (sign * reach) * n
    out = np.empty(len(points))
    for i in range(len(points)):
        d = mujoco.mju_rayGeom(pos, mat, size, start[i], vec, typ)
        out[i] = sign * (reach - d) if d >= 0.0 else -sign * math.inf
    return out


def patch_area(model, data, robot_geom: int, other_geom: int, point, normal, depth: float) -> float:
    """Area [m^2] of the patch over which `other_geom`'s surface, moved `depth` [m] along
    `normal` (unit, from the robot into the other) from where it first touches `robot_geom`,
    overlaps the robot geom (module docstring); NaN where the two never overlap along the
    normal. Both geoms must be spheres, capsules, ellipsoids, cylinders or boxes."""
    for g in (robot_geom, other_geom):
        if int(model.geom_type[g]) not in _RAY_TYPES:
            raise ValueError(f"geom {g} ({model.geom(g).name!r}) is not a sphere, capsule, ellipsoid, cylinder or box")
    if not depth > 0.0:
        raise ValueError(f"the indentation depth must be positive, got {depth}")
    p = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n = n / math.sqrt(n @ n)
    t1, t2 = _tangents(n)
    centres = data.geom_xpos[[robot_geom, other_geom]]
    rb = model.geom_rbound[[robot_geom, other_geom]]
    reach = float(np.sum(2.0 * rb) + np.sum(np.linalg.norm(centres - p, axis=1)) + 0.01)
    small = int(np.argmin(rb))
    c = centres[small] - p
    centre = np.array((c @ t1, c @ t2))
    axes = np.eye(2)  # the grid's axes, in (t1, t2)
    half = np.array((rb[small], rb[small]))
    gmin = math.inf
    area = math.nan
    k = (np.arange(GRID) + 0.5) / GRID * 2.0 - 1.0  # cell centres on [-1, 1]
    for rnd in range(ROUNDS):
        a, b = np.meshgrid(k * half[0], k * half[1], indexing="ij")
        local = np.stack((a.ravel(), b.ravel()), axis=1)
        uv = centre + local @ axes.T
        points = p + uv[:, :1] * t1 + uv[:, 1:] * t2
        gap = _heights(model, data, other_geom, points, n, reach, -1.0) - _heights(
            model, data, robot_geom, points, n, reach, 1.0
        )
        finite = np.isfinite(gap)
        if not finite.any():
            return area if math.isfinite(area) else math.nan
        gmin = min(gmin, float(gap[finite].min()))
        inside = finite & (gap - gmin < depth)
        area = float(inside.sum()) * float(np.prod(2.0 * half / GRID))
        step = 2.0 * half / GRID  # this round's cell, along its axes
        grid = inside.reshape(GRID, GRID)
        clipped = np.array((grid[[0, -1], :].any(), grid[:, [0, -1]].any())) if rnd > 0 else np.zeros(2, bool)
        pts = uv[inside]
        span = (np.ptp(pts @ axes, axis=0) / step + 1.0) if len(pts) else np.zeros(2)
        if rnd > 0 and span.min() >= MIN_SPAN and not clipped.any():  # on the patch's own axes, fine enough
            break
        # the next round: the patch's cells and a cell and a half around, on their principal axes;
        # twice as wide along an axis where the patch reached the grid's edge
        mean = pts.mean(axis=0)
        new_axes = axes
        if len(pts) > 2:
            _, new_axes = np.linalg.eigh(np.cov((pts - mean).T))
        turn = np.abs(new_axes.T @ axes)
        margin = 1.5 * turn @ step  # this round's cell along the new axes
        proj = (pts - mean) @ new_axes
        lo, hi = proj.min(axis=0) - margin, proj.max(axis=0) + margin
        axes = new_axes
        centre = mean + axes @ ((lo + hi) / 2.0)
        half = (hi - lo) / 2.0 * np.where(turn @ clipped > 0.0, 2.0, 1.0)
    return area


def contact_pressures(base) -> list[ContactPressure]:
    """Every robot geom pressing a body region of the person in a SafeHRI env's current state
    (`env.unwrapped`), with its force, indentation, patch and pressure (module docstring)."""
    sc = base.scene
    m, d = sc.model, sc.data
    robot = set(sc.robot_side_geoms().tolist())
    regions = sc.geom_region
    f6 = np.zeros(6)
    pairs: dict = {}
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in robot and g2 in regions:
            own, other, sign = g1, g2, 1.0
        elif g2 in robot and g1 in regions:
            own, other, sign = g2, g1, -1.0
        else:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        entry = pairs.setdefault((own, other), [0.0, math.inf, None, None])
        entry[0] += abs(f6[0])
        if c.dist < entry[1]:  # the deepest contact of the pair is where they first touch
            entry[1], entry[2], entry[3] = float(c.dist), c.pos.copy(), sign * c.frame[:3]
    out = []
    for (own, other), (force, _, pos, normal) in sorted(pairs.items()):
        if force <= 0.0:
            continue
        region = regions[other]
        depth = force / (spring_constant(region) * 1e3)
        area = patch_area(m, d, own, other, pos, normal, depth)
        spread = max(area, REFERENCE_AREA) if math.isfinite(area) else REFERENCE_AREA
        pressure = force / (spread * 1e4)
        out.append(ContactPressure(region, own, other, force, depth, area, pressure))
    return out


def region_pressures(base) -> dict:
    """The highest contact pressure [N/cm^2] on each body region touched, `contact_pressures`."""
    out: dict = {}
    for c in contact_pressures(base):
        out[c.region] = max(out.get(c.region, 0.0), c.pressure)
    return out
