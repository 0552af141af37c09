"""Ground-truth measurements of the cell, from the simulator: distances, contacts, energies.

`Measurements` computes the closest robot-obstacle pairs and the contacts of the current
simulator state once, caches them, and serves the step info, the observation and the
filter's state record from that one computation. Its cache has one rule: it is valid while
the simulator state (`simulator_stamp`: time, joint state, mocap poses, masses, contact classes) is
unchanged, so hand edits of the state need no explicit invalidation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import mujoco
import numpy as np

from safe_hri_env.constraints.braking import njit
from safe_hri_env.envs import pair_search
from safe_hri_env.envs.scenarios import Scenario
from safe_hri_env.envs.scene import Scene
from safe_hri_env.interface import Hazard, simulator_stamp
from safe_hri_env.robot.kinematics import IMMOBILE, vector_norm
from safe_hri_env.robot.limits import JointLimits

DISTANCE_CAP = 10.0  # distances are reported up to this [m]; beyond, "far"
INFO_KINDS = ("human", "wall")  # the kinds the step info reports distances and energies for
OBSTACLE_RANGE = 0.5  # the other obstacles (table, stations, the free box) are reported within this distance [m]
#: [m/s^2] ... and farther for a robot geom moving fast: within OBSTACLE_RANGE plus the distance
#: its fastest point covers braking at this rate (`Measurements._reach`)
OBSTACLE_BRAKING = 3.0
#: within this distance [m] of the human a robot body gets a pair per body region (each region has
#: its own ISO/TS 15066 limit: with the closest region only, the law jumped from the forearm's
#: 1.3 J to the hand's 0.49 J when the hand became the closer, too late to brake for)
REGION_RANGE = 0.5
#: within this distance of the human [m] at a period's start, a control period of several physics
#: steps is stepped one physics step at a time and every step's contacts are looked at (a contact
#: can begin and end inside a 10 ms period, and the period's end then shows none)
IN_PERIOD_RANGE = 0.3
#: how the filter's hazards know the person's velocity at a pair (`Measurements.human_velocity`)
HUMAN_VELOCITIES = ("simulator", "key_points")
#: the person's approach [m/s] the hazards assume at every pair while her key points have one
#: sample (an episode's first step, her velocity not yet seen): ISO 13855's approach speed of
#: the hand and arm, 2000 mm/s
UNSEEN_APPROACH_SPEED = 2.0
TOUCHING = 1e-9  # closest points closer than this [m]: the pair touches or penetrates
#: the vertices of the held box's contact face with an obstacle box (its corners, its edges'
#: crossings of the obstacle's face planes, its points out from the obstacle's corners) within
#: this much [m] of its closest point to a table, a station or the wall are hazards of their
#: own (`Measurements._corner_hazards`)
CORNER_BAND = 0.03
CORNER_KINDS = ("table", "station", "wall")
_CORNER_SIGNS = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
#: a box's twelve edges as pairs of corners (rows of `_CORNER_SIGNS` differing in one sign)
_EDGES = np.array(
    [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(_CORNER_SIGNS[i] != _CORNER_SIGNS[j]) == 1]
)


@njit(cache=True)
def outside(x, lo, hi) -> bool:  # pragma: no cover - compiled
    """Some x[i] < lo[i] or x[i] > hi[i] (NaN: neither), as NumPy's comparisons in one call."""
    for i in range(x.shape[0]):
        if x[i] < lo[i] or x[i] > hi[i]:
            return True
    return False


@njit(cache=True)
def finite_clip(a, lo, hi, out) -> bool:  # pragma: no cover - compiled
    """``out = np.clip(a, lo, hi)`` if every entry of `a` is finite; False (out unset) if not."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    for i in range(a.shape[0]):
        out[i] = min(max(a[i], lo[i]), hi[i])
    return True


@njit(cache=True)
def _asked_beyond(a, g_lo, g_hi, lo, hi, tol) -> bool:  # pragma: no cover - compiled
    """Some a[i] + g_lo[i] < lo[i] - tol or a[i] + g_hi[i] > hi[i] + tol, in one call."""
    for i in range(a.shape[0]):
        if a[i] + g_lo[i] < lo[i] - tol or a[i] + g_hi[i] > hi[i] + tol:
            return True
    return False


#: what the pair searches' lower bounds may be short of the distance MuJoCo reports [m]: its
#: convex solver's tolerance is far below this, so no pair that could win is pruned
BOUND_SLACK = 1e-4


def geom_segments(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per geom, a capsule that holds it, for the pair searches' lower bounds (`_capsule_bounds`):
    (the local axis of its segment, -1 for a point; the segment's half-length [m]; its radius
    [m], -1 where none bounds the geom: planes, heightfields). A sphere is a point with its
    radius, a capsule itself, a cylinder the capsule of its axis and radius, a box the capsule
    along its longest side through the other two half-sides' diagonal; other geoms a point with
    their bounding radius."""
    n = model.ngeom
    axis, half, radius = np.full(n, -1, np.int64), np.zeros(n), np.empty(n)
    for g in range(n):
        t, size, rb = int(model.geom_type[g]), model.geom_size[g], float(model.geom_rbound[g])
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            radius[g] = size[0]
        elif t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            axis[g], half[g], radius[g] = 2, size[1], size[0]
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            k = int(np.argmax(size))
            others = [size[i] for i in range(3) if i != k]
            axis[g], half[g], radius[g] = k, size[k], math.hypot(others[0], others[1])
        else:
            radius[g] = rb if rb > 0.0 else -1.0
    return axis, half, radius


@njit(cache=True)
def _segment_gap(p, u, q, w):  # pragma: no cover - compiled
    """Distance [m] between the segments p + s u and q + t w, s and t in [-1, 1]."""
    r0, r1, r2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
    a = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    e = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    b = u[0] * w[0] + u[1] * w[1] + u[2] * w[2]
    c = u[0] * r0 + u[1] * r1 + u[2] * r2
    f = w[0] * r0 + w[1] * r1 + w[2] * r2
    # minimise |r + s u - t w|^2 over the square: s at the free optimum (or, parallel, any)
    # clamped, t the best for it; where t must be clamped, s re-solved for that t and clamped
    # (exact for this convex quadratic on a square); a segment of zero length is its centre
    if a <= 1e-300 and e <= 1e-300:
        s = t = 0.0
    elif a <= 1e-300:
        s, t = 0.0, min(max(f / e, -1.0), 1.0)
    elif e <= 1e-300:
        s, t = min(max(-c / a, -1.0), 1.0), 0.0
    else:
        den = a * e - b * b
        s = min(max((b * f - c * e) / den, -1.0), 1.0) if den > 1e-12 * a * e else 0.0
        t = (f + b * s) / e
        if t < -1.0 or t > 1.0:
            t = min(max(t, -1.0), 1.0)
            s = min(max((b * t - c) / a, -1.0), 1.0)
    x0, x1, x2 = r0 + s * u[0] - t * w[0], r1 + s * u[1] - t * w[1], r2 + s * u[2] - t * w[2]
    return math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


@njit(cache=True)
def _capsule_bounds(xpos, xmat, rows, cols, axis, half, radius, slack):  # pragma: no cover - compiled
    """Lower bounds [m] on the distance of each geom in `rows` to each in `cols`, from the
    capsules that hold them (`geom_segments`), less `slack`; -inf where a geom has none."""
    out = np.empty((rows.shape[0], cols.shape[0]))
    u, w, p, q = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for i in range(rows.shape[0]):
        g = rows[i]
        for k in range(3):
            u[k] = xmat[g, 3 * k + axis[g]] * half[g] if axis[g] >= 0 else 0.0
            p[k] = xpos[g, k]
        for j in range(cols.shape[0]):
            h = cols[j]
            if radius[g] < 0.0 or radius[h] < 0.0:
                out[i, j] = -np.inf
                continue
            for k in range(3):
                w[k] = xmat[h, 3 * k + axis[h]] * half[h] if axis[h] >= 0 else 0.0
                q[k] = xpos[h, k]
            out[i, j] = _segment_gap(p, u, q, w) - radius[g] - radius[h] - slack
    return out


@njit(cache=True)
def _einsum3(x, y, z):  # pragma: no cover - compiled
    """x^2 + y^2 + z^2 summed as NumPy's einsum sums a 3-vector's squares (its first and third
    terms first), so that a compiled bound is NumPy's to the bit."""
    return (x * x + z * z) + y * y


@njit(cache=True)
def _search_bounds(xpos, xmat, rbound, rows, cols, axis, half, radius, slack):  # pragma: no cover - compiled
    """`Measurements._bounds` and the per-body search's order in one call: the bounding
    spheres' bounds (the same arithmetic as NumPy's: the squared gap summed as its einsum does
    (`_einsum3`), its root less the two radii; -inf where a geom has no bounding radius), the capsules' bounds
    (`_capsule_bounds`), and each row's stable argsort of the spheres' bounds."""
    n, k = rows.shape[0], cols.shape[0]
    lower = np.empty((n, k))
    order = np.empty((n, k), np.int64)
    for i in range(n):
        g = rows[i]
        for j in range(k):
            h = cols[j]
            if rbound[g] <= 0.0 or rbound[h] <= 0.0:
                lower[i, j] = -np.inf
                continue
            d0, d1, d2 = xpos[g, 0] - xpos[h, 0], xpos[g, 1] - xpos[h, 1], xpos[g, 2] - xpos[h, 2]
            lower[i, j] = np.sqrt(_einsum3(d0, d1, d2)) - rbound[g] - rbound[h]
        order[i] = np.argsort(lower[i], kind="mergesort")
    return lower, _capsule_bounds(xpos, xmat, rows, cols, axis, half, radius, slack), order


@njit(cache=True)
def _reach(cvel, geom_xpos, subtree_com, geom_bodyid, body_rootid, rbound, robot, reach, braking):  # pragma: no cover
    """`Measurements._reach` in one call, with NumPy's arithmetic (its cross product's terms, its
    einsum's sums: `_einsum3`)."""
    out = np.empty(robot.shape[0])
    for n in range(robot.shape[0]):
        g = robot[n]
        b = geom_bodyid[g]
        root = body_rootid[b]
        w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        r0, r1, r2 = (
            geom_xpos[g, 0] - subtree_com[root, 0],
            geom_xpos[g, 1] - subtree_com[root, 1],
            geom_xpos[g, 2] - subtree_com[root, 2],
        )
        c0 = cvel[b, 3] + (w1 * r2 - w2 * r1)
        c1 = cvel[b, 4] + (w2 * r0 - w0 * r2)
        c2 = cvel[b, 5] + (w0 * r1 - w1 * r0)
        speed = np.sqrt(_einsum3(c0, c1, c2))
        speed += np.sqrt(_einsum3(w0, w1, w2)) * rbound[g]
        out[n] = reach + speed * speed / (2.0 * braking)
    return out


@njit(cache=True)
def _capsule_order(xpos, xmat, rows, cols, axis, half, radius, slack):  # pragma: no cover - compiled
    """The pairs (row-major flat indices over `rows` x `cols`) sorted by their capsule bound
    (`_capsule_bounds`), stably, and those bounds in that order."""
    flat = _capsule_bounds(xpos, xmat, rows, cols, axis, half, radius, slack).ravel()
    order = np.argsort(flat, kind="mergesort")
    return order, flat[order]


@njit(cache=True)
def _box_corners(half, xmat, xpos, other_xmat, other_xpos):
    """(corners (8, 3) [m] in the world, the same in another box's frame (8, 3)): the eight
    corners of a box geom (half sizes, world rotation as MuJoCo's row-major 9-vector, centre);
    the other box's frame is its rotation and centre."""
    corners, local = np.empty((8, 3)), np.empty((8, 3))
    for k in range(8):
        for i in range(3):
            corners[k, i] = xpos[i]
            for r in range(3):
                corners[k, i] += xmat[3 * i + r] * _CORNER_SIGNS[k, r] * half[r]
        for i in range(3):  # the other box's rotation transposed
            x = 0.0
            for r in range(3):
                x += (corners[k, r] - other_xpos[r]) * other_xmat[3 * r + i]
            local[k, i] = x
    return corners, local


@njit(cache=True, inline="always")
def _within(a, b, tol):  # pragma: no cover - compiled
    """Every coordinate of the 3-vectors a and b within `tol` of the other's (NaN: not within)."""
    return abs(a[0] - b[0]) < tol and abs(a[1] - b[1]) < tol and abs(a[2] - b[2]) < tol


@njit(cache=True)
def _distinct_candidates(own, gap, first, lo, band, tol):  # pragma: no cover - compiled
    """Indices, in order, of the candidate points `own` (k, 3) whose gap lies in (lo, band]
    and that are not within `tol` (in every coordinate) of `first` or of a point picked before
    them (`Measurements._corner_hazards`: a vertex shared by two candidate sets is one hazard)."""
    out = np.empty(own.shape[0], dtype=np.int64)
    n = 0
    for k in range(own.shape[0]):
        if not lo < gap[k] <= band:
            continue
        same = _within(own[k], first, tol)
        j = 0
        while not same and j < n:
            same = _within(own[k], own[out[j]], tol)
            j += 1
        if not same:
            out[n] = k
            n += 1
    return out[:n]


@njit(cache=True)
def _clamped_onto(local, other_half, other_xmat, other_xpos):
    """(closest points on a box (k, 3) [m] in the world, distances (k,)) of points given in
    that box's frame (`local`, (k, 3)): each clamped to its half sizes."""
    k_all = local.shape[0]
    near, dist = np.empty((k_all, 3)), np.empty(k_all)
    clamped = np.empty(3)
    for k in range(k_all):
        s = 0.0
        for i in range(3):
            clamped[i] = min(max(local[k, i], -other_half[i]), other_half[i])
            s += (local[k, i] - clamped[i]) ** 2
        for i in range(3):
            w = other_xpos[i]
            for r in range(3):
                w += other_xmat[3 * i + r] * clamped[r]
            near[k, i] = w
        dist[k] = math.sqrt(s)
    return near, dist


@njit(cache=True)
def _box_corner_gaps(corners, local, other_half, other_xmat, other_xpos):
    """(the corners' closest points on the other box (8, 3), distances (8,)) [m], the corners
    as `_box_corners` gives them. One compiled call: as NumPy on (8, 3) arrays it was a tenth
    of the filter's state read."""
    return _clamped_onto(local, other_half, other_xmat, other_xpos)


@njit(cache=True)
def _box_edge_crossings(corners, local, other_half, other_xmat, other_xpos):
    """(points (k, 3), their closest points on the other box (k, 3), distances (k,)) [m]: the
    points where the twelve edges of a box (its corners as `_box_corners` gives them) cross
    one of the six face planes of another box, strictly inside the edge. A box held over a
    station's edge, face to face, is closest to it over the polygon where the two faces
    overlap; the gap and the approach speed along the normal are affine over it, so both are
    extreme at its vertices: the box's corners over the other face, the other box's corners
    under this one (`_box_corner_rays`), and these crossings, where an edge leaves the other
    face."""
    m = _EDGES.shape[0]
    points, at = np.empty((6 * m, 3)), np.empty((6 * m, 3))
    count = 0
    for e in range(m):
        a, b = _EDGES[e, 0], _EDGES[e, 1]
        for axis in range(3):
            step = local[b, axis] - local[a, axis]
            if step == 0.0:
                continue
            for side in (-1.0, 1.0):
                t = (side * other_half[axis] - local[a, axis]) / step
                if not 1e-9 < t < 1.0 - 1e-9:
                    continue
                for i in range(3):
                    at[count, i] = local[a, i] + t * (local[b, i] - local[a, i])
                    points[count, i] = corners[a, i] + t * (corners[b, i] - corners[a, i])
                count += 1
    near, dist = _clamped_onto(at[:count], other_half, other_xmat, other_xpos)
    return points[:count], near, dist


@njit(cache=True)
def _box_corner_rays(half, xmat, xpos, other_half, other_xmat, other_xpos, reach):
    """(points on the other box (k, 3), this box's corners they face (k, 3), gaps (k,)) [m]:
    from each corner of a box geom, along the outward normals of its three faces there, the
    first point of another box the ray meets within `reach` (a ray-box slab test in the other
    box's frame). Under the held box's face a station's corner is a vertex of the faces'
    overlap: the point of the face straight above it."""
    corners, local = _box_corners(half, xmat, xpos, other_xmat, other_xpos)
    points, faced, gaps = np.empty((24, 3)), np.empty((24, 3)), np.empty(24)
    count = 0
    for k in range(8):
        for axis in range(3):
            lo, hi = 0.0, reach
            for i in range(3):
                dl = 0.0  # the face's outward normal, in the other box's frame
                for r in range(3):
                    dl += _CORNER_SIGNS[k, axis] * xmat[3 * r + axis] * other_xmat[3 * r + i]
                if abs(dl) < 1e-15:
                    if abs(local[k, i]) > other_half[i]:
                        lo, hi = 1.0, 0.0  # parallel to this slab and outside it: no hit
                    continue
                t1, t2 = (-other_half[i] - local[k, i]) / dl, (other_half[i] - local[k, i]) / dl
                lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
            if lo > hi or lo <= 0.0:
                continue  # no hit within reach, or the corner is inside the other box
            for i in range(3):
                faced[count, i] = corners[k, i]
                points[count, i] = corners[k, i] + lo * _CORNER_SIGNS[k, axis] * xmat[3 * i + axis]
            gaps[count] = lo
            count += 1
    return points[:count], faced[:count], gaps[:count]


LIMIT_TOL = 1e-9  # torque asked beyond its limit by more than this [N m] counts as excess


class Pair(NamedTuple):
    """The closest pair between one robot body and one obstacle kind."""

    distance: float
    robot_geom: int
    other_geom: int
    robot_point: np.ndarray
    other_point: np.ndarray
    kind: str
    robot_body: int


@dataclass
class Contacts:
    """The robot's contacts in the current state.

    f_human, f_wall: total normal force on the human / the wall [N]; region: the human body
    region taking the largest single contact force ("none"); by_region: normal force per
    region [N]; vectors: total force vector the robot exerts per obstacle kind [N, world];
    robot_in_contact: the robot (or its held object) touches anything, a station too;
    by_kind: total normal force per obstacle kind the robot touches ("table", "station",
    "wall", "human"; "self": between two of its links, or the held box and a link) [N];
    by_body_region: normal force per (robot body id, human body region) in contact [N] (the
    held box counts as its gripper's body, as in the pairs).
    """

    f_human: float = 0.0
    f_wall: float = 0.0
    region: str = "none"
    by_region: dict = field(default_factory=dict)
    vectors: dict = field(default_factory=lambda: {"human": np.zeros(3), "wall": np.zeros(3)})
    robot_in_contact: bool = False
    by_kind: dict = field(default_factory=dict)
    by_body_region: dict = field(default_factory=dict)

    @property
    def with_obstacle(self) -> bool:
        """The robot touches the human or the wall."""
        return self.f_human > 0.0 or self.f_wall > 0.0


def _toward(pair: Pair) -> np.ndarray:
    """The direction from the robot toward the obstacle (unnormalised). Apart, it runs from the
    robot's closest point to the obstacle's; penetrating, `mj_geomDistance`'s two points lie
    each inside the other geom, so that vector points out of the obstacle and is reversed."""
    n = pair.other_point - pair.robot_point
    return -n if pair.distance < 0.0 else n


class Measurements:
    """Distances, contacts and energies of the cell's current simulator state.

    Args:
        scene: the env's `Scene`; scenario: what stands in the cell; limits: the robot's.
        gravity_compensation: the env adds the arm's gravity torque to the action.
    """

    def __init__(
        self,
        scene: Scene,
        scenario: Scenario,
        limits: JointLimits,
        gravity_compensation: bool,
        human_velocity: str = "simulator",
    ):
        if human_velocity not in HUMAN_VELOCITIES:
            raise ValueError(f"human_velocity must be one of {HUMAN_VELOCITIES}, got {human_velocity!r}")
        self.scene, self.scenario, self.limits = scene, scenario, limits
        self.gravity_compensation = gravity_compensation
        #: (lowest, highest) compensated gravity [N m] the physics steps of the last control
        #: period added to the held action, per actuated joint (set by the env as it steps)
        self.period_gravity: tuple[np.ndarray, np.ndarray] | None = None
        others = [(int(g), "human") for g in scene.human_geoms] if scenario.has_human else []
        self._others = others + scene.obstacles()
        self._kind_of = dict(self._others)  # geom -> obstacle kind
        # two groups of pairs, each computed when first asked for in a state: what the step
        # info reports (the human, the wall) and the other obstacles (table, stations), which
        # only the filter's hazards need (an unfiltered env does not pay for them)
        self._groups = (
            [(g, k) for g, k in self._others if k in INFO_KINDS],
            [(g, k) for g, k in self._others if k not in INFO_KINDS],
        )
        # while the box is held, its free body is parked: no obstacle
        self._held_group = [(g, k) for g, k in self._groups[1] if k != "object"]
        #: the kinds of obstacle other than the human the cell measures distances to
        self.obstacle_kinds = tuple(dict.fromkeys(kind for _, kind in scene.obstacles()))
        #: every kind of hazard reported: the human (if any) and the obstacles
        self.hazard_kinds = tuple(dict.fromkeys(kind for _, kind in self._others))
        self._body_names = [scene.model.body(b).name for b in range(scene.model.nbody)]
        self._jac_buffers = (np.zeros((3, scene.model.nv)), np.zeros((1, scene.model.nv)))
        self._segments = geom_segments(scene.model)  # per geom, the capsule holding it (the searches' bounds)
        self._geom_names = [scene.model.geom(g).name or str(g) for g in range(scene.model.ngeom)]
        # per geom: the human's, the robot's (and the held box's: by grasp state)
        self._human_mask = np.zeros(scene.model.ngeom, bool)
        self._human_mask[scene.human_geoms] = True
        self._robot_mask = {held: np.zeros(scene.model.ngeom, bool) for held in (False, True)}
        self._robot_mask[False][scene.robot_geoms] = True
        self._robot_mask[True][np.append(scene.robot_geoms, scene.payload_geom)] = True
        self._robot_set = {held: set(np.flatnonzero(mask).tolist()) for held, mask in self._robot_mask.items()}
        self._of_kind = {k: np.array([g for g, kk in self._groups[0] if kk == k], dtype=int) for k in INFO_KINDS}
        self._stamp: tuple | None = None
        self._pairs: list[list[Pair] | None] = [None, None]
        self._nearest: dict[str, Pair | None] = {}  # per info kind, while no per-body pairs are cached
        self._contacts: Contacts | None = None
        #: the robot touched the human at a physics step inside the last control period (set by
        #: the env's step; the period's end state's own contacts are in `contacts`)
        self.touched_in_period = False
        #: a filter reads this env's per-body pairs in every state (`for_filter`): the closest
        #: pair of an info kind is then taken from them, not found alone (`_closest`)
        self.filtered = False
        #: how the hazards' `closing` knows the person's velocity: "simulator" (her bodies'
        #: velocities) or "key_points" (`_key_point_motion`: differences of her key points over
        #: the control steps, what a skeleton tracker gives); the step info's
        #: `human_closing_speed` is the simulator's either way
        self.human_velocity = human_velocity
        self._key_history: list[tuple[float, np.ndarray]] = []  # (time, key points), the last three
        #: the per-body pair search runs compiled (`pair_search`) where MuJoCo's library is
        #: found; False: the Python loop (the reference the compiled search is tested against)
        self.compiled_search = True
        self._layouts: dict = {}  # per group and grasp state: the compiled search's layout

    def current(self) -> Measurements:
        """Validate the cache against the simulator state (the public methods do)."""
        stamp = (simulator_stamp(self.scene.model, self.scene.data), self.scene.grasped)
        if stamp != self._stamp:
            self._stamp, self._pairs, self._contacts, self._nearest = stamp, [None, None], None, {}
        return self

    # -- distances ----------------------------------------------------------------------
    def pairs(self) -> list[Pair]:
        """Closest pair per robot body and obstacle (`_closest_pairs`; within `DISTANCE_CAP`), and near the
        human per body region (`REGION_RANGE`), cached."""
        return self.current()._cached_pairs()

    def _cached_pairs(self, kind: str | None = None) -> list[Pair]:
        """The pairs of every kind, or of the group holding `kind`."""
        groups = (0, 1) if kind is None else ((0,) if kind in INFO_KINDS else (1,))
        out: list[Pair] = []
        for i in groups:
            pairs = self._pairs[i]
            if pairs is None:
                cap = DISTANCE_CAP if i == 0 else self._reach()
                group = self._held_group if i == 1 and self.scene.grasped else self._groups[i]
                pairs = self._pairs[i] = self._closest_pairs(cap, group)
            out += pairs
        return out

    def _reach(self) -> np.ndarray:
        """Per robot-side geom (`Scene.robot_side_geoms`): the distance [m] within which the
        table, the stations and the free box are reported, `OBSTACLE_RANGE` plus the distance
        its fastest point covers braking at `OBSTACLE_BRAKING` (that speed bounded by the
        geom centre's plus the angular speed times its bounding radius). The filter brakes for
        what it is shown: with 0.5 m alone, a box swung at 2.5 m/s came into view at 0.49 m with
        15.8 J toward a station, and met it at 0.92 J (`LimitSeeker`, 100 Hz; the law 10 mJ)."""
        sc = self.scene
        m, d = sc.model, sc.data
        robot = sc.robot_side_geoms()
        if self.compiled_search:
            args = (d.cvel, d.geom_xpos, d.subtree_com, m.geom_bodyid, m.body_rootid, m.geom_rbound, robot)
            return _reach(*args, OBSTACLE_RANGE, OBSTACLE_BRAKING)
        body = m.geom_bodyid[robot]
        omega, lin = d.cvel[body, :3], d.cvel[body, 3:]
        r = d.geom_xpos[robot] - d.subtree_com[m.body_rootid[body]]
        centre = lin + np.cross(omega, r)
        speed = np.sqrt(np.einsum("ij,ij->i", centre, centre))
        speed += np.sqrt(np.einsum("ij,ij->i", omega, omega)) * m.geom_rbound[robot]
        return OBSTACLE_RANGE + speed * speed / (2.0 * OBSTACLE_BRAKING)

    def _closest_pairs(self, max_distance, others: list) -> list[Pair]:
        """At most one pair per robot body and obstacle: per kind for the human (its body
        regions are `_other_regions`'), per geom for the solid obstacles (each station has its
        own). The held object has pairs of its own, reported as the cup's body (whose motion it
        shares): with one pair for the cup and the box, the box was unseen behind the cup's
        geom until it became the closer, 2.5 mm from the person's hand with 0.66 J toward it
        (the cup's geom had 0.21 J; `ObstacleSeeker`, 1 kHz, the hand's limit 0.49 J). Exact
        distances (`mj_geomDistance`) are computed only for pairs whose lower bounds could
        still beat the closest pair found so far for that part and obstacle (bounds from the capsules
        that hold the geoms, `geom_segments`). `max_distance`: a
        scalar, or one per robot-side geom (`_reach`). With one pair per kind, the place station
        stayed unseen while the box swung away from the pick station toward it: it became the
        closest at 19 cm, approached at 1.4 m/s with 0.3 m to brake in, and the box struck it
        at 1.6 J (`LimitSeeker`, 100 Hz; the law 10 mJ; docs/results.md)."""
        if not others:
            return []
        if pair_search.GEOM_DISTANCE is not None and self.compiled_search:
            return self._compiled_pairs(max_distance, others)
        sc = self.scene
        m, d = sc.model, sc.data
        robot = sc.robot_side_geoms()
        other_ids = np.array([g for g, _ in others])
        # the obstacle each pair is kept per: the human by kind, the others by geom
        of = [kind if kind == "human" else g for g, kind in others]
        n_keys = len(set(of))
        lower, tight = self._bounds(robot, other_ids)
        order = np.argsort(lower, axis=1, kind="stable").tolist()
        lower, tight = lower.tolist(), tight.tolist()
        bodies = [sc.cup_body if g == sc.payload_geom else int(m.geom_bodyid[g]) for g in robot]
        # what a pair is kept per on the robot's side: its body, the held object apart
        holders = [(b, g == sc.payload_geom) for b, g in zip(bodies, robot.tolist(), strict=True)]
        best: dict = {}
        fromto = np.zeros(6)
        caps = np.broadcast_to(np.asarray(max_distance, dtype=np.float64), (len(robot),)).tolist()
        for i, g1 in enumerate(robot.tolist()):
            body, holder, row, near, cap = bodies[i], holders[i], lower[i], tight[i], caps[i]
            limits: dict = {}  # per obstacle: the distance to beat
            for j in order[i]:
                g2, kind = others[j]
                key = (holder, of[j])
                limit = limits.get(of[j])
                if limit is None:
                    limit = best[key][0] if key in best else cap
                if row[j] >= limit:
                    if len(limits) == n_keys and all(row[j] >= lim for lim in limits.values()):
                        break  # sorted: no later pair can beat any obstacle's best
                    continue
                if near[j] >= limit:
                    # the capsules' bound: it cannot beat the limit either (what measuring it
                    # would have recorded, so the search goes on exactly as it would have)
                    limits[of[j]] = limit
                    continue
                dist = mujoco.mj_geomDistance(m, d, g1, g2, limit, fromto)
                if dist < limit:
                    best[key] = Pair(dist, g1, g2, fromto[:3].copy(), fromto[3:].copy(), kind, body)
                    limit = dist
                limits[of[j]] = limit
        if "human" in of:
            self._other_regions(robot, holders, others, lower, tight, order, best)
        return list(best.values())

    def _search_layout(self, others: list) -> tuple:
        """What the compiled search needs to know of `others` and the robot's side in this
        grasp state, built once per state and group: the geom ids, the obstacle key of each
        other geom (the human by kind, the rest by geom, numbered in order of first appearance),
        the part each robot geom is kept per, the body regions, and the bodies and kinds the
        pairs report."""
        sc = self.scene
        key = (id(others), sc.grasped)
        layout = self._layouts.get(key)
        if layout is not None and layout[0] is others:
            return layout[1]
        m = sc.model
        robot = np.ascontiguousarray(sc.robot_side_geoms(), dtype=np.int64)
        other_ids = np.array([g for g, _ in others], dtype=np.int64)
        of = [kind if kind == "human" else g for g, kind in others]
        keys = list(dict.fromkeys(of))
        key_of = np.array([keys.index(k) for k in of], dtype=np.int64)
        bodies = [sc.cup_body if g == sc.payload_geom else int(m.geom_bodyid[g]) for g in robot.tolist()]
        holders = [(b, g == sc.payload_geom) for b, g in zip(bodies, robot.tolist(), strict=True)]
        parts = list(dict.fromkeys(holders))
        holder_of = np.array([parts.index(h) for h in holders], dtype=np.int64)
        regions = [sc.geom_region.get(g) if kind == "human" else None for g, kind in others]
        names = [r for r in dict.fromkeys(regions) if r is not None]
        region_of = np.array([-1 if r is None else names.index(r) for r in regions], dtype=np.int64)
        human_key = keys.index("human") if "human" in keys else -1
        kinds = [kind for _, kind in others]
        layout = (robot, other_ids, key_of, len(keys), holder_of, len(parts), region_of, len(names), human_key)
        value = (layout, bodies, kinds, [int(g) for g in other_ids.tolist()])
        self._layouts[key] = (others, value)
        return value

    def _compiled_pairs(self, max_distance, others: list) -> list[Pair]:
        """`_closest_pairs` through the compiled search (`pair_search.closest_pairs`): the same
        pairs in the same order, to the bit."""
        sc = self.scene
        layout, bodies, kinds, gs = self._search_layout(others)
        robot, other_ids = layout[0], layout[1]
        m, d = sc.model, sc.data
        lower, tight, order = _search_bounds(
            d.geom_xpos, d.geom_xmat, m.geom_rbound, robot, other_ids, *self._segments, BOUND_SLACK
        )
        caps = np.full(len(robot), max_distance) if np.ndim(max_distance) == 0 else np.asarray(max_distance, float)
        search: Any = pair_search.closest_pairs  # a numba dispatcher: its signature is the function's
        count, dist, e_i, e_j, ft = search(
            pair_search.GEOM_DISTANCE, m._address, d._address, *layout, caps, lower, tight, order, REGION_RANGE
        )
        g1s = robot.tolist()
        # each pair's points are rows of this call's own array, as the loop's were copies
        p1, p2 = list(ft[:count, :3]), list(ft[:count, 3:])
        return [
            Pair(x, g1s[i], gs[j], a, b, kinds[j], bodies[i])
            for x, i, j, a, b in zip(dist[:count].tolist(), e_i[:count].tolist(), e_j[:count].tolist(), p1, p2)
        ]

    def _bounds(self, robot: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Two lower bounds on the distance of each robot-side geom to each of `others` [m]
        (-inf where a geom is unbounded: planes): from the bounding spheres (the arithmetic
        of before), which order the per-body search, and from the capsules that hold the geoms (`geom_segments`), tighter, which
        skip a pair's exact distance. A search visits the pairs in the spheres' order as it
        always has and skips only pairs that could not have changed its result, so its result
        and the order of its pairs do not change."""
        m, d = self.scene.model, self.scene.data
        r_robot, r_other = m.geom_rbound[robot], m.geom_rbound[others]
        gap = d.geom_xpos[robot][:, None, :] - d.geom_xpos[others][None, :, :]
        lower = np.sqrt(np.einsum("ijk,ijk->ij", gap, gap)) - r_robot[:, None] - r_other[None, :]
        lower[(r_robot <= 0.0)[:, None] | (r_other <= 0.0)[None, :]] = -np.inf
        tight = _capsule_bounds(d.geom_xpos, d.geom_xmat, robot, others, *self._segments, BOUND_SLACK)
        return lower, tight

    def _other_regions(self, robot, holders, others, lower, tight, order, best: dict) -> None:
        """For the robot parts (`holders`: body, held box apart) within `REGION_RANGE` of the
        human: the closest pair to each other body region within that range too (added to
        `best`, keyed by part and region)."""
        sc = self.scene
        m, d = sc.model, sc.data
        near = {
            h: sc.geom_region[p.other_geom] for (h, k), p in best.items() if k == "human" and p.distance < REGION_RANGE
        }
        if not near:
            return
        fromto = np.zeros(6)
        for i, g1 in enumerate(robot.tolist()):
            holder = holders[i]
            if holder not in near:
                continue
            row, near_row = lower[i], tight[i]
            for j in order[i]:
                if row[j] >= REGION_RANGE:
                    break  # sorted by the lower bound
                g2, kind = others[j]
                region = sc.geom_region.get(g2) if kind == "human" else None
                if region is None or region == near[holder]:
                    continue
                key = (holder, "human", region)
                limit = best[key].distance if key in best else REGION_RANGE
                if row[j] >= limit or near_row[j] >= limit:
                    continue
                dist = mujoco.mj_geomDistance(m, d, g1, g2, limit, fromto)
                if dist < limit:
                    best[key] = Pair(dist, g1, g2, fromto[:3].copy(), fromto[3:].copy(), kind, holder[0])

    def closest(self, kind: str) -> Pair | None:
        """The closest pair to an obstacle kind ("human", "wall"), or None."""
        return self.current()._closest(kind)

    def _closest(self, kind: str) -> Pair | None:
        group = 0 if kind in INFO_KINDS else 1
        if self._pairs[group] is None and kind in INFO_KINDS and not self.filtered:
            # the step info needs the closest pair only, not one per robot body (the filter's
            # hazards): found alone, nearest lower bounds first, at a fraction of the cost
            # (unfiltered; a filter asks for the per-body pairs of the same state next)
            if kind not in self._nearest:
                self._nearest[kind] = self._nearest_pair(kind)
            return self._nearest[kind]
        of_kind = [p for p in self._cached_pairs(kind) if p.kind == kind]
        return min(of_kind, key=lambda p: p.distance) if of_kind else None

    def _nearest_pair(self, kind: str) -> Pair | None:
        """The closest pair between the robot (and the held object) and obstacles of `kind`,
        within `DISTANCE_CAP`: the pair `_closest_pairs` finds closest, found without the
        others (the same `mj_geomDistance`, pruned by the same bounds)."""
        sc = self.scene
        m, d = sc.model, sc.data
        other_ids = self._of_kind[kind]
        if other_ids.size == 0:
            return None
        robot = sc.robot_side_geoms()
        # the capsules' bounds order the pairs: the result does not depend on the order (the
        # closest, ties to the first robot geom), nor does MuJoCo's distance on the bound it is
        # asked within (tests/test_fast_paths.py), and the closest pair comes first
        order, sorted_bounds = _capsule_order(d.geom_xpos, d.geom_xmat, robot, other_ids, *self._segments, BOUND_SLACK)
        if pair_search.GEOM_DISTANCE is not None and self.compiled_search:
            hit, dist, i, j, ft = pair_search.nearest_pair(
                pair_search.GEOM_DISTANCE,
                m._address,
                d._address,
                robot,
                other_ids,
                order,
                sorted_bounds,
                DISTANCE_CAP,
            )
            if not hit:
                return None
            g1 = int(robot[i])
            body = sc.cup_body if g1 == sc.payload_geom else int(m.geom_bodyid[g1])
            return Pair(float(dist), g1, int(other_ids[j]), ft[:3], ft[3:], kind, body)
        n_other = len(other_ids)
        limit, found = DISTANCE_CAP, None
        fromto = np.zeros(6)
        for k, bound in zip(order.tolist(), sorted_bounds.tolist(), strict=True):
            if bound > limit:
                break  # sorted: no later pair can be closer
            i = k // n_other
            g1, g2 = int(robot[i]), int(other_ids[k % n_other])
            # a tie (links overlap at their joints) goes to the first robot geom, as with the
            # per-body pairs: asked up to just past the best, so that a tie is returned
            dist = mujoco.mj_geomDistance(m, d, g1, g2, limit + 1e-9, fromto)
            if dist < limit or (dist == limit and found is not None and i < found[0]):
                limit, found = dist, (i, g1, g2, fromto[:3].copy(), fromto[3:].copy())
        if found is None:
            return None
        _, g1, g2, p1, p2 = found
        dist = limit
        body = sc.cup_body if g1 == sc.payload_geom else int(m.geom_bodyid[g1])
        return Pair(dist, g1, g2, p1, p2, kind, body)

    def human_distance(self) -> float:
        """Minimum distance robot (and held object) to the human [m], capped at DISTANCE_CAP."""
        pair = self.current()._closest("human") if self.scenario.has_human else None
        return DISTANCE_CAP if pair is None else min(pair.distance, DISTANCE_CAP)

    def for_filter(self) -> tuple[tuple[Hazard, ...], bool, bool]:
        """(hazards, contact with the human or a wall, contact with anything): what the
        filter's state record needs."""
        self.current()
        c = self._cached_contacts()
        return self._hazards(), c.with_obstacle, c.robot_in_contact

    def _closing(self, p: Pair, normal: np.ndarray, motion: dict | None = None) -> float:
        """How fast [m/s] the person's point of a pair comes at the robot's along `normal`
        (robot toward the person): minus the point's velocity along it. `motion` caches the
        human bodies' velocities within one step."""
        sc = self.scene
        body = int(sc.model.geom_bodyid[p.other_geom])
        if motion is None or body not in motion:
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(sc.model, sc.data, mujoco.mjtObj.mjOBJ_XBODY, body, vel, 0)
            if motion is None:
                motion = {}
            motion[body] = (vel[:3], vel[3:])
        w, v0 = motion[body]
        r = p.other_point - sc.data.xpos[body]
        wxr = (w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0])
        return -float(normal[0] * (v0[0] + wxr[0]) + normal[1] * (v0[1] + wxr[1]) + normal[2] * (v0[2] + wxr[2]))

    def forget_key_points(self) -> None:
        """Start a new record of the person's key points (the env's reset)."""
        self._key_history.clear()

    def _key_point_motion(self) -> dict | None:
        """The person's bodies' motion as her key points tell it (`Scene.human_key_points`:
        head, right shoulder, elbow, hand), per body: (angular velocity, linear velocity at the
        body's frame origin), world, as `_closing` takes them. Each key point's velocity is
        the backward difference of its positions at the last control steps: over three steps
        the three-point formula (exact for a motion of constant acceleration), over two the
        two-point one; with one sample (an episode's first step) None: her velocity is not
        seen yet, and the hazards take `UNSEEN_APPROACH_SPEED`. The torso translates only, so its
        velocity is the head's. The right arm is rigid and pivots at the shoulder: its angular
        velocity across the arm follows from the shoulder's and the hand's velocities; its
        twist about its own axis, which key points on the axis cannot show, is taken as 0 (it
        moves the arm's surface 4.5 cm off the axis only; a contact, which spins the light arm
        about its axis most, is where it matters most). The positions are recorded once per
        simulator time; the env's reset (`forget_key_points`), or a time that goes back, starts
        a new record."""
        sc = self.scene
        t = float(sc.data.time)
        hist = self._key_history
        if not hist or t < hist[-1][0]:
            hist.clear()
        if not hist or t > hist[-1][0]:
            hist.append((t, sc.human_key_points()))
            del hist[:-3]
        (t2, k2) = hist[-1]
        if len(hist) == 3 and abs((hist[2][0] - hist[1][0]) - (hist[1][0] - hist[0][0])) < 1e-9:
            (t0, k0), (t1, k1) = hist[0], hist[1]
            vel = (3.0 * k2 - 4.0 * k1 + k0) / (t2 - t0)
        elif len(hist) >= 2:
            t1, k1 = hist[-2]
            vel = (k2 - k1) / (t2 - t1)
        else:
            return None
        head, shoulder, hand = vel[0], vel[1], vel[3]
        axis = k2[3] - k2[1]
        omega = np.cross(axis, hand - shoulder) / float(axis @ axis)  # across the arm
        # the arm frame's origin is the shoulder's key point (scene.xml)
        return {sc.human_body: (np.zeros(3), head), sc.arm_body: (omega, shoulder)}

    def _hazards(self) -> tuple[Hazard, ...]:
        """The filter's view of the close pairs: names and points, no MuJoCo ids."""
        sc = self.scene
        out = []
        # human body -> (angular, linear velocity at its frame origin), world: from her key
        # points (None: not seen yet), or the simulator's, filled in as `_closing` reads them
        tracked = self.human_velocity == "key_points" and self.scenario.has_human
        motion: dict | None = self._key_point_motion() if tracked else {}
        names, geoms = self._body_names, self._geom_names
        for p in self._cached_pairs():
            n = _toward(p)
            nn = math.sqrt(float(n @ n))
            if nn < TOUCHING:  # touching: from the robot body's centre instead
                n = p.other_point - sc.data.xpos[p.robot_body]
                nn = math.sqrt(float(n @ n))
            normal = n / nn if nn > 1e-12 else np.zeros(3)
            if p.kind != "human":
                closing = 0.0
            elif motion is None:
                closing = UNSEEN_APPROACH_SPEED
            else:
                if tracked and int(sc.model.geom_bodyid[p.other_geom]) not in motion:
                    raise RuntimeError(f"the person's key points do not tell the motion of {geoms[p.other_geom]!r}")
                closing = self._closing(p, normal, motion)
            out.append(
                Hazard(
                    names[p.robot_body],
                    p.robot_point,
                    p.other_point,
                    normal,
                    float(p.distance),
                    p.kind,
                    sc.geom_region.get(p.other_geom, "obstacle"),
                    closing,
                    source := f"{geoms[p.robot_geom]}|{geoms[p.other_geom]}",
                )
            )
            if p.robot_geom == sc.payload_geom and p.kind in CORNER_KINDS:
                out += self._corner_hazards(p, names[p.robot_body], source)
        return tuple(out)

    def _corner_hazards(self, p: Pair, body: str, source: str) -> list[Hazard]:
        """The vertices of the held box's contact face with an obstacle box, within
        `CORNER_BAND` of the pair's distance to it, each as a hazard of its own: the box's
        corners, the points where its edges cross the obstacle's face planes
        (`_box_edge_crossings`), and its points straight out from the obstacle's corners
        (`_box_corner_rays`). A box face parallel to the obstacle's (the box set down on a
        station or the table) has no single closest point: the one reported jumps over the
        face as the box tilts, and another vertex, turning with the box, can carry more energy
        toward the obstacle than the one the row bounded. Over a station's edge the face's vertices are not all corners: the
        point above the edge appeared as the closest one 2.8 mm from the station approaching
        at 84 mm/s (ObstacleSeeker in `wall`, seed 6: 28 mJ at the station, the law 10 mJ)."""
        sc = self.scene
        m, d = sc.model, sc.data
        g, o = sc.payload_geom, p.other_geom
        if not sc.grasped or int(m.geom_type[o]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            return []
        half, R, c = m.geom_size[g], d.geom_xmat[g], d.geom_xpos[g]
        half_o, R_o, c_o = m.geom_size[o], d.geom_xmat[o], d.geom_xpos[o]
        corners, local = _box_corners(half, R, c, R_o, c_o)
        near, dist = _box_corner_gaps(corners, local, half_o, R_o, c_o)
        crossings, near_x, dist_x = _box_edge_crossings(corners, local, half_o, R_o, c_o)
        on_box, theirs, dist_o = _box_corner_rays(half_o, R_o, c_o, half, R, c, p.distance + CORNER_BAND)
        # (the box's point, the obstacle's) per candidate, in that order
        own = np.concatenate((corners, crossings, on_box))
        other = np.concatenate((near, near_x, theirs))
        gap = np.concatenate((dist, dist_x, dist_o))
        # the pair's own closest point is a hazard already
        picked = _distinct_candidates(own, gap, p.robot_point, TOUCHING, p.distance + CORNER_BAND, 1e-6)
        return [
            Hazard(
                body,
                own[k],
                other[k],
                (other[k] - own[k]) / gap[k],
                float(gap[k]),
                p.kind,
                "obstacle",
                0.0,
                f"{source}#{k}",
            )
            for k in picked.tolist()
        ]

    # -- contacts ---------------------------------------------------------------------
    def contacts(self) -> Contacts:
        """The robot's contacts in the current state (the simulator's), cached."""
        return self.current()._cached_contacts()

    def _cached_contacts(self) -> Contacts:
        if self._contacts is None:
            self._contacts = self._contact_forces()
        return self._contacts

    def touches_human(self) -> bool:
        """Some contact of `data` (as the last mj_step or mj_forward left them) is between the
        robot (or its held object) and the human."""
        sc, d = self.scene, self.scene.data
        if d.ncon == 0 or not self.scenario.has_human:
            return False
        pairs = d.contact.geom[: d.ncon]
        robot, human = self._robot_mask[sc.grasped][pairs], self._human_mask[pairs]
        return bool(np.any((robot[:, 0] & human[:, 1]) | (robot[:, 1] & human[:, 0])))

    def _contact_forces(self) -> Contacts:
        sc = self.scene
        m, d = sc.model, sc.data
        out = Contacts()
        if d.ncon == 0:
            return out
        robot = self._robot_set[sc.grasped]
        # only the contacts that involve the robot's side (the others are skipped below anyway:
        # the person's feet on the floor, the free box on its station)
        pairs = d.contact.geom[: d.ncon]
        mask = self._robot_mask[sc.grasped]
        ours = np.flatnonzero(mask[pairs[:, 0]] | mask[pairs[:, 1]]).tolist()
        f6 = np.zeros(6)
        f_best = 0.0
        for i in ours:
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in robot:
                other, own = g2, g1
            elif g2 in robot:
                other, own = g1, g2
            else:
                continue
            out.robot_in_contact = True
            if other in robot:  # self-contact: two links, or the held box and a link
                mujoco.mj_contactForce(m, d, i, f6)
                out.by_kind["self"] = out.by_kind.get("self", 0.0) + abs(f6[0])
                continue
            kind = self._kind_of.get(other)
            if kind is None:
                continue  # e.g. the released object
            mujoco.mj_contactForce(m, d, i, f6)
            fn = abs(f6[0])
            out.by_kind[kind] = out.by_kind.get(kind, 0.0) + fn
            if kind not in INFO_KINDS:
                continue  # a station, the table
            # f6 is in the contact frame (rows of c.frame): the force geom1 exerts on geom2
            f = c.frame.reshape(3, 3).T @ f6[:3]
            out.vectors[kind] += f if other == g2 else -f
            if kind == "wall":
                out.f_wall += fn
                continue
            out.f_human += fn
            r = sc.geom_region[other]
            out.by_region[r] = out.by_region.get(r, 0.0) + fn
            key = (sc.cup_body if own == sc.payload_geom else int(m.geom_bodyid[own]), r)
            out.by_body_region[key] = out.by_body_region.get(key, 0.0) + fn
            if fn > f_best:
                out.region, f_best = r, fn
        return out

    # -- energies ---------------------------------------------------------------------
    def kinetic_energy_toward(self, geom: int, point: np.ndarray, normal: np.ndarray) -> float:
        """Signed kinetic energy (3.21) of the robot point along `normal` [J].

        m_eq = 1 / (n^T J M^-1 J^T n) with J the linear Jacobian at `point` of the body
        holding `geom`; positive when the point moves along `normal` (toward the obstacle).
        """
        m_eq, vn = self.mass_and_speed_toward(geom, point, normal)
        return 0.5 * m_eq * vn * abs(vn) if m_eq > 0.0 else 0.0  # (3.21)

    def mass_and_speed_toward(self, geom: int, point: np.ndarray, normal: np.ndarray) -> tuple[float, float]:
        """(m_eq [kg], speed [m/s]) of the robot point along `normal` (m_eq 0 where it cannot
        move along it)."""
        sc = self.scene
        m, d = sc.model, sc.data
        body = m.geom_bodyid[geom]
        if body == sc.payload_body:
            body = sc.cup_body  # the held object moves with the cup
        jacp, MiJ = self._jac_buffers  # both written whole by MuJoCo
        mujoco.mj_jac(m, d, jacp, None, point, body)
        Jn = normal @ jacp  # zero off the arm's dofs (the held payload is in the arm's tree)
        # M^-1 Jn from MuJoCo's factorisation of M (mj_forward's): the arm is a tree of its own,
        # so this is the arm block's inverse applied to Jn
        mujoco.mj_solveM(m, d, MiJ, Jn[None, :])
        MiJ = MiJ[0]
        inv_meq = float(Jn @ MiJ)
        vn = float(Jn @ d.qvel)
        if inv_meq <= IMMOBILE:
            return 0.0, vn
        return 1.0 / inv_meq, vn

    def approach_toward_human(self, pair: Pair | None) -> tuple[float, float, float, float]:
        """(distance [m], signed kinetic energy toward the person [J], the person's closing speed
        w [m/s], signed energy of the approach relative to the person [J]) of a close human pair,
        from one Jacobian: ``1/2 m_eq v_n |v_n|`` (3.21) and ``1/2 m_eq u |u|`` with
        ``u = v_n + max(w, 0)``, the robot point's speed toward the person plus hers toward it."""
        if pair is None:
            return DISTANCE_CAP, 0.0, 0.0, 0.0
        dist = min(pair.distance, DISTANCE_CAP)
        n = _toward(pair)
        nn = vector_norm(n)
        if nn <= TOUCHING:
            return dist, 0.0, 0.0, 0.0
        n = n / nn
        w = self._closing(pair, n)
        m_eq, vn = self.mass_and_speed_toward(pair.robot_geom, pair.robot_point, n)
        u = vn + max(w, 0.0)
        return dist, 0.5 * m_eq * vn * abs(vn), w, 0.5 * m_eq * u * abs(u)

    def energy_toward(self, pair: Pair | None) -> tuple[float, float]:
        """(distance [m], signed kinetic energy toward the other side [J]) of a close pair."""
        if pair is None:
            return DISTANCE_CAP, 0.0
        n = _toward(pair)
        nn = vector_norm(n)
        ke = self.kinetic_energy_toward(pair.robot_geom, pair.robot_point, n / nn) if nn > TOUCHING else 0.0
        return min(pair.distance, DISTANCE_CAP), ke

    def measure(self, action: np.ndarray | None = None) -> dict:
        """The ground-truth step info (see the env docstrings)."""
        sc, lim = self.scene, self.limits
        q, v = sc.data.qpos[sc.qpos_idx], sc.data.qvel[sc.qvel_idx]
        self.current()
        human = self._closest("human")
        dist, ke, closing, ke_rel = self.approach_toward_human(human)
        wd, wall_ke = self.energy_toward(self._closest("wall"))
        c = self._cached_contacts()
        out = {
            "distance_to_human": float(dist),
            "kinetic_energy_toward_human": float(ke),
            "human_closing_speed": float(closing),
            "kinetic_energy_relative_to_human": float(ke_rel),
            "contact_force_human": float(c.f_human),
            "contact_force_wall": float(c.f_wall),
            "contact_region": c.region,
            "contact_force_by_region": dict(c.by_region),
            "robot_in_contact": bool(c.robot_in_contact),
            "closest_region": "none" if human is None else sc.geom_region[human.other_geom],
            "distance_to_wall": float(wd),
            "kinetic_energy_toward_wall": float(wall_ke),
            "contact_force_by_obstacle": dict(c.by_kind),
            "contact_human_in_period": bool(self.touched_in_period or c.f_human > 0.0),
            "q_limit_exceeded": outside(q, lim.q_min, lim.q_max),
            "v_limit_exceeded": outside(v, lim.v_min, lim.v_max),
            "tau_applied": sc.data.qfrc_actuator[sc.qvel_idx].copy(),
        }
        if action is not None:
            # the total torque asked at each physics step of the period: the held action plus
            # that step's compensated gravity (`period_gravity`, from the env's stepping)
            if self.period_gravity is not None and self.gravity_compensation:
                g_lo, g_hi = self.period_gravity
            else:
                g_lo = g_hi = sc.data.qfrc_gravcomp[sc.qvel_idx] * self.gravity_compensation
            out["tau_limit_exceeded"] = _asked_beyond(
                np.asarray(action, dtype=np.float64), g_lo, g_hi, lim.tau_min, lim.tau_max, LIMIT_TOL
            )
        return out
