"""Contact pressure on the person: each robot–body-region contact's force over its patch's area.

MuJoCo's contacts are points with a force; ISO/TS 15066's pressure limits (Table A.2) bound the
force over the area it is spread on. The area is estimated from the two bodies' shapes and the
tissue's indentation:

* **The indentation.** The region yields as its effective spring (Table A.3): a force F presses
  the robot's surface ``delta = F / k`` into it.
* **The patch.** The undeformed body surface, moved by ``delta`` along the contact's normal into
  the robot's rigid surface from where the two first touch, overlaps it over a patch. Its area is
  measured in the contact's tangent plane on a grid of rays cast at the two geoms (MuJoCo's own
  `mju_rayGeom`), refined until the patch spans many cells (`patch_area`).
* **The pressure** is the force over the patch, or over `REFERENCE_AREA` (1 cm^2) where the
  patch is smaller: a convention of this package, not of the standard. Table A.2 gives its
  limits per square centimetre, pain thresholds taken with a flat probe of the order of a
  square centimetre. At a corner the model's patch shrinks as delta^2 (a cube's corner: about
  2.6 delta^2), so a graze of 0.1 N on the hand would read some 10^6 N/cm^2. Below 1 cm^2 the
  verdict is therefore one on the force, ``F <= p_limit * 1 cm^2``, no stricter than the force
  limit on the regions where ``p_limit * 1 cm^2`` is at least it (the face, abdomen, pelvis,
  arms, hand, thigh and lower leg); the patch's own area is reported beside it.

The patch is that of a rigid indenter in a surface that does not spread. Real tissue wraps
around the indenter and spreads the load over more area, so above 1 cm^2 the pressure errs
high; below it, the reading over 1 cm^2 is lower than the force over the patch. Several MuJoCo
contacts between the same two geoms are one contact, with their forces summed. The tests check
the patch against closed forms (a sphere of radius R pressed into a flat body:
``A = pi (2 R delta - delta^2)``; faces, edges and crossed capsules): within 2 %.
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
#: samples per side of each border cell of the last round
SUBSAMPLES = 4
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


#: the compass search's moves: along the grid's axes and its diagonals, in cells
_COMPASS = np.array(
    [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
)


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


def _gaps(model, data, robot_geom: int, other_geom: int, points: np.ndarray, n: np.ndarray, reach: float):
    """The other geom's surface height less the robot geom's along `n` above `points` (+inf
    where either ray misses)."""
    return _heights(model, data, other_geom, points, n, reach, -1.0) - _heights(
        model, data, robot_geom, points, n, reach, 1.0
    )


def patch_area(model, data, robot_geom: int, other_geom: int, point, normal, depth: float) -> float:
    """Area [m^2] of the patch over which `other_geom`'s surface, moved `depth` [m] along
    `normal` (from the robot into the other) from where it first touches `robot_geom`,
    overlaps the robot geom (module docstring); NaN where no ray meets both geoms. Both geoms
    must be spheres, capsules, ellipsoids, cylinders or boxes.

    The rounds: a grid on the smaller geom's silhouette, then grids on the patch's principal
    axes around its cells, until the patch spans `MIN_SPAN` cells each way without reaching
    the grid's edge (a round where it reaches the edge widens the next along that axis), at
    most `ROUNDS`; the last round's cells on the patch's border are then sampled `SUBSAMPLES`²
    times each, which counts a hard edge (a box's, a rim's) to a fraction of a cell."""
    for g in (robot_geom, other_geom):
        if int(model.geom_type[g]) not in _RAY_TYPES:
            raise ValueError(f"geom {g} ({model.geom(g).name!r}) is not a sphere, capsule, ellipsoid, cylinder or box")
    if not depth > 0.0:
        raise ValueError(f"the indentation depth must be positive, got {depth}")
    p = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    length = math.sqrt(float(n @ n))
    if not (math.isfinite(length) and length > 0.0):
        raise ValueError(f"the normal must be a finite non-zero vector, got {normal!r}")
    n = n / length
    t1, t2 = _tangents(n)
    centres = data.geom_xpos[[robot_geom, other_geom]]
    rb = model.geom_rbound[[robot_geom, other_geom]]
    reach = float(np.sum(2.0 * rb) + np.sum(np.linalg.norm(centres - p, axis=1)) + 0.01)
    small = int(np.argmin(rb))
    c = centres[small] - p
    centre = np.array((c @ t1, c @ t2))
    axes = np.eye(2)  # the grid's axes, in (t1, t2)
    half = np.array((rb[small], rb[small]))
    # where they first touch: at `point` (MuJoCo's contact lies at the deepest overlap), or
    # deeper where a cell finds it
    gmin = float(_gaps(model, data, robot_geom, other_geom, p[None, :], n, reach)[0])  # +inf: a ray missed
    k = (np.arange(GRID) + 0.5) / GRID * 2.0 - 1.0  # cell centres on [-1, 1]
    last = None  # the last round with a patch: (centre, axes, half, gap, uv)
    for rnd in range(ROUNDS):
        a, b = np.meshgrid(k * half[0], k * half[1], indexing="ij")
        uv = centre + np.stack((a.ravel(), b.ravel()), axis=1) @ axes.T
        gap = _gaps(model, data, robot_geom, other_geom, p + uv[:, :1] * t1 + uv[:, 1:] * t2, n, reach)
        finite = np.isfinite(gap)
        if not finite.any():
            break
        gmin = min(gmin, float(gap[finite].min()))
        inside = finite & (gap - gmin < depth)
        step = 2.0 * half / GRID  # this round's cell, along its axes
        if inside.any():
            last = (centre, axes, half, gap, uv)
            grid = inside.reshape(GRID, GRID)
            clipped = np.array((grid[[0, -1], :].any(), grid[:, [0, -1]].any())) if rnd > 0 else np.zeros(2, bool)
            pts = uv[inside]
            span = np.ptp((pts - centre) @ axes, axis=0) / step + 1.0
            if rnd > 0 and span.min() >= MIN_SPAN and not clipped.any():  # on the patch's own axes, fine enough
                break
        else:  # the patch lies between this round's cells, at `point`, deeper than any of them
            clipped, pts = np.zeros(2, bool), np.zeros((1, 2))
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
    if last is None:
        return math.nan
    centre, axes, half, gap, uv = last
    # where they first touch, to a fraction of a cell: a compass search down from the lowest
    # cell (at an edge the gap is V-shaped, and a cell's centre misses its bottom by up to half a
    # cell, which would deepen the patch by as much)
    cell = 2.0 * half / GRID  # the last round's cell, along its axes
    best = int(np.argmin(gap))  # a missed ray's gap is +inf
    here, low = uv[best].copy(), float(gap[best])
    size = float(np.max(cell))
    while size > 1e-3 * depth:
        moves = here + size * _COMPASS
        g = _gaps(model, data, robot_geom, other_geom, p + moves[:, :1] * t1 + moves[:, 1:] * t2, n, reach)
        j = int(np.argmin(g))
        if g[j] < low:
            here, low = moves[j], float(g[j])
        else:
            size /= 2.0
    gmin = min(gmin, low)
    inside = np.isfinite(gap) & (gap - gmin < depth)
    grid = inside.reshape(GRID, GRID)
    edge = np.zeros_like(grid)  # cells whose state differs from a neighbour's
    edge[1:, :] |= grid[1:, :] != grid[:-1, :]
    edge[:-1, :] |= grid[1:, :] != grid[:-1, :]
    edge[:, 1:] |= grid[:, 1:] != grid[:, :-1]
    edge[:, :-1] |= grid[:, 1:] != grid[:, :-1]
    cells = float(np.sum(grid & ~edge))
    idx = np.argwhere(edge)
    if len(idx):
        sub = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES - 0.5  # within a cell, in cells
        su, sv = np.meshgrid(sub, sub, indexing="ij")
        offsets = np.stack((su.ravel(), sv.ravel()), axis=1) * cell  # (S^2, 2) along the axes
        local = (k[idx] * half)[:, None, :] + offsets[None, :, :]  # (cells, S^2, 2)
        uv = centre + local.reshape(-1, 2) @ axes.T
        gap = _gaps(model, data, robot_geom, other_geom, p + uv[:, :1] * t1 + uv[:, 1:] * t2, n, reach)
        hit = np.isfinite(gap) & (gap - gmin < depth)
        cells += float(hit.sum()) / SUBSAMPLES**2
    return cells * float(np.prod(cell))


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
    """Per body region touched, its contact of the highest pressure (`ContactPressure`,
    `contact_pressures`)."""
    out: dict = {}
    for c in contact_pressures(base):
        if c.region not in out or c.pressure > out[c.region].pressure:
            out[c.region] = c
    return out
