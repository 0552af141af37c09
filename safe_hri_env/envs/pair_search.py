"""The per-body pair search of `Measurements._closest_pairs`, compiled.

The search's Python loop was most of its cost: per robot-side geom it walks the obstacle geoms
in the order of their lower bounds, keeps the distance to beat per obstacle, and asks MuJoCo's
`mj_geomDistance` only where a pair could still win. Here the same loop runs in one numba call,
which calls `mj_geomDistance` in MuJoCo's own shared library through ctypes, with the model
and data pointers of the Python bindings. It makes the same calls in the same order with the
same bounds, so its pairs and their order are those of the Python loop to the bit
(tests/test_fast_paths.py -k compiled_pair_search). Where MuJoCo's library is not found next
to its Python package, or does not agree with the bindings (`_geom_distance`), `GEOM_DISTANCE`
is None and the Python loop runs.
"""

from __future__ import annotations

import ctypes
import glob
import logging
import os

import mujoco
import numpy as np

from safe_hri_env.constraints.braking import njit

logger = logging.getLogger(__name__)


_PROBE = """<mujoco><worldbody>
  <geom type="capsule" fromto="0 0 0 0.3 0.1 0" size="0.05"/>
  <geom type="box" pos="0.4 0.5 0.2" euler="10 20 30" size="0.1 0.2 0.3"/>
</worldbody></mujoco>"""


def _agrees(fn) -> bool:
    """The library's `mj_geomDistance`, called through ctypes on the bindings' own model and
    data, is theirs: one distance and its points to the bit."""
    model = mujoco.MjModel.from_xml_string(_PROBE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    want, got = np.zeros(6), np.zeros(6)
    expected = mujoco.mj_geomDistance(model, data, 0, 1, 10.0, want)
    found = fn(model._address, data._address, 0, 1, 10.0, got.ctypes.data)
    return bool(found == expected and np.array_equal(got, want))


def _geom_distance():
    """`mj_geomDistance` of the library the bindings use, as a ctypes function, or None where
    that library is not found next to the `mujoco` package or does not agree with the bindings
    (another version, another signature, no `_address` on the bindings' structs)."""
    folder = os.path.dirname(mujoco.__file__)
    names = [f"libmujoco.so.{mujoco.__version__}", f"libmujoco.{mujoco.__version__}.dylib", "mujoco.dll"]
    paths = [os.path.join(folder, n) for n in names] + sorted(glob.glob(os.path.join(folder, "libmujoco.so.*")))
    for path in dict.fromkeys(paths):
        if not os.path.exists(path):
            continue
        try:
            lib = ctypes.CDLL(path)
            lib.mj_version.restype = ctypes.c_int
            if lib.mj_version() != mujoco.mj_version():
                continue
            fn = lib.mj_geomDistance
            fn.restype = ctypes.c_double
            fn.argtypes = [
                ctypes.c_void_p,
                ctypes.c_void_p,
                ctypes.c_int,
                ctypes.c_int,
                ctypes.c_double,
                ctypes.c_void_p,
            ]
            if _agrees(fn):
                return fn
        except (OSError, AttributeError, ValueError, TypeError):  # pragma: no cover - depends on the install
            continue
    logger.info("no MuJoCo library in %s agrees with its bindings: the pair searches run in Python", folder)
    return None  # pragma: no cover - depends on the install


#: MuJoCo's `mj_geomDistance(m, d, geom1, geom2, distmax, fromto)` from its shared library
GEOM_DISTANCE = _geom_distance()


@njit(cache=True, inline="always")
def _keep(s, count, e_dist, e_i, e_j, e_ft, dist, i, j, fromto):  # pragma: no cover - compiled
    """Record a pair in entry `s` (-1: a new entry, appended at `count`); (its entry, the count)."""
    if s < 0:
        s, count = count, count + 1
    e_dist[s], e_i[s], e_j[s] = dist, i, j
    e_ft[s] = fromto
    return s, count


@njit(cache=True)
def closest_pairs(
    distance,
    model,
    data,
    robot,
    other,
    key_of,
    n_keys,
    holder_of,
    n_holders,
    region_of,
    n_regions,
    human_key,
    caps,
    lower,
    tight,
    order,
    region_range,
):  # pragma: no cover - compiled
    """The loop of `Measurements._closest_pairs` and `_other_regions` in one call.

    distance: `GEOM_DISTANCE`; model, data: the addresses of the bindings' mjModel and mjData;
    robot, other: geom ids; key_of[j]: the obstacle key other geom j is kept per (the human's
    geoms share one, `human_key`; -1 if none); holder_of[i]: the robot part robot geom i is kept
    per; region_of[j]: the body region of a human geom (-1 for none, or not the human's) (these
    are `Measurements._search_layout`'s); caps[i]: robot geom i's distance cap; lower, tight:
    the bounding spheres' and the capsules' bounds; order: each row's stable argsort of
    `lower`; region_range: `REGION_RANGE`.

    Returns (count, dist, robot index, other index, fromto): the pairs in the order the Python
    loop's dict first held their keys, main keys first, then the per-region ones."""
    n_robot, n_other = lower.shape
    cap_entries = n_holders * (n_keys + n_regions)
    slot = -np.ones((n_holders, n_keys), np.int64)
    region_slot = -np.ones((n_holders, n_regions), np.int64)
    e_dist = np.empty(cap_entries)
    e_i = np.empty(cap_entries, np.int64)
    e_j = np.empty(cap_entries, np.int64)
    e_ft = np.empty((cap_entries, 6))
    fromto = np.zeros(6)
    ptr = fromto.ctypes.data
    count = 0
    limits = np.empty(n_keys)
    seen = np.zeros(n_keys, np.bool_)
    for i in range(n_robot):
        h = holder_of[i]
        seen[:] = False
        n_seen = 0
        for jj in range(n_other):
            j = order[i, jj]
            k = key_of[j]
            if seen[k]:
                limit = limits[k]
            elif slot[h, k] >= 0:
                limit = e_dist[slot[h, k]]
            else:
                limit = caps[i]
            if lower[i, j] >= limit:
                if n_seen == n_keys:
                    beaten = True
                    for kk in range(n_keys):
                        if lower[i, j] < limits[kk]:
                            beaten = False
                            break
                    if beaten:
                        break  # sorted: no later pair can beat any obstacle's best
                continue
            if not tight[i, j] >= limit:  # (a NaN bound measures, as the Python loop does)
                dist = distance(model, data, robot[i], other[j], limit, ptr)
                if dist < limit:
                    slot[h, k], count = _keep(slot[h, k], count, e_dist, e_i, e_j, e_ft, dist, i, j, fromto)
                    limit = dist
            if not seen[k]:
                seen[k] = True
                n_seen += 1
            limits[k] = limit
    if human_key < 0:
        return count, e_dist, e_i, e_j, e_ft
    # the robot parts within region_range of the human: the closest pair to each other region
    near = np.full(n_holders, -2, np.int64)  # -2: not near; else the closest pair's region
    for h in range(n_holders):
        s = slot[h, human_key]
        if s >= 0 and e_dist[s] < region_range:
            near[h] = region_of[e_j[s]]
    for i in range(n_robot):
        h = holder_of[i]
        if near[h] == -2:
            continue
        for jj in range(n_other):
            j = order[i, jj]
            if lower[i, j] >= region_range:
                break  # sorted by the lower bound
            r = region_of[j]
            if r < 0 or r == near[h]:
                continue
            s = region_slot[h, r]
            limit = e_dist[s] if s >= 0 else region_range
            if lower[i, j] >= limit or tight[i, j] >= limit:
                continue
            dist = distance(model, data, robot[i], other[j], limit, ptr)
            if dist < limit:
                region_slot[h, r], count = _keep(s, count, e_dist, e_i, e_j, e_ft, dist, i, j, fromto)
    return count, e_dist, e_i, e_j, e_ft


@njit(cache=True)
def nearest_pair(distance, model, data, robot, other, order, bounds, cap):  # pragma: no cover - compiled
    """The loop of `Measurements._nearest_pair` in one call: the pairs (flat indices over
    robot x other) visited in the capsule bounds' order `order` (`bounds` sorted), each asked
    within just past the best so far, a tie going to the first robot geom.

    Returns (found, distance, robot index, other index, fromto)."""
    n_other = other.shape[0]
    fromto = np.zeros(6)
    best = np.zeros(6)
    ptr = fromto.ctypes.data
    limit, found_i, found_j = cap, -1, -1
    for n in range(order.shape[0]):
        if bounds[n] > limit:
            break  # sorted: no later pair can be closer
        k = order[n]
        i, j = k // n_other, k % n_other
        dist = distance(model, data, robot[i], other[j], limit + 1e-9, ptr)
        if dist < limit or (dist == limit and found_i >= 0 and i < found_i):
            limit, found_i, found_j = dist, i, j
            best[:] = fromto
    return found_i >= 0, limit, found_i, found_j, best
