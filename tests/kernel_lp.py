"""Independent reference for the viability tests: the exact discrete-time kernel as an LP.

For one joint and the discrete model of docs/design.md, the admissible first commands a_0 are
those for which a command sequence a_0 .. a_{N-1} exists that keeps every limit at every
step and ends at rest (v_N = 0, then a = 0 forever, reached within the jerk limit). The set
is an interval; its ends are two LPs (HiGHS, sparse state-space form). `direction=+1` adds
"velocity stays >= 0 until rest" (the joint stops without reversing), -1 the mirror, None
the full kernel.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog


def kernel_interval(q, v, a_prev, lim, dt, c, horizon, direction=None):
    """(lo, hi) of admissible first commands for one joint; None if no command is viable.

    lim: dict with q_min q_max v_min v_max a_min a_max j_min j_max (floats).
    Variables: a_0..a_{N-1}, v_1..v_N, q_1..q_N.
    """
    N, T = horizon, dt
    ia, iv, iq = 0, N, 2 * N
    nvar = 3 * N
    # dynamics: v_{k+1} = v_k + T a_k ; q_{k+1} = q_k + T v_k + c T^2 a_k   (k = 0..N-1)
    r, cidx, val = [], [], []
    b_eq = np.zeros(2 * N + 1)
    for k in range(N):
        # velocity row k
        r += [k, k]
        cidx += [iv + k, ia + k]
        val += [1.0, -T]
        if k > 0:
            r.append(k)
            cidx.append(iv + k - 1)
            val.append(-1.0)
        else:
            b_eq[k] = v
        # position row N + k
        row = N + k
        r += [row, row]
        cidx += [iq + k, ia + k]
        val += [1.0, -c * T * T]
        if k > 0:
            r += [row, row]
            cidx += [iq + k - 1, iv + k - 1]
            val += [-1.0, -T]
        else:
            b_eq[row] = q + T * v
    r.append(2 * N)
    cidx.append(iv + N - 1)
    val.append(1.0)  # v_N = 0
    A_eq = sp.csr_matrix((val, (r, cidx)), shape=(2 * N + 1, nvar))
    # jerk: T j_min <= a_k - a_{k-1} <= T j_max, a_{-1} = a_prev, a_N = 0
    D = sp.diags([np.ones(N), -np.ones(N)], [0, -1], shape=(N + 1, N), format="csr")
    Dfull = sp.hstack([D, sp.csr_matrix((N + 1, 2 * N))], format="csr")
    off = np.zeros(N + 1)
    off[0] = a_prev
    A_ub = sp.vstack([Dfull, -Dfull], format="csr")
    b_ub = np.concatenate([T * lim["j_max"] + off, -T * lim["j_min"] - off])
    v_lo, v_hi = lim["v_min"], lim["v_max"]
    if direction == 1:
        v_lo = 0.0
    elif direction == -1:
        v_hi = 0.0
    bounds = [(lim["a_min"], lim["a_max"])] * N + [(v_lo, v_hi)] * N + [(lim["q_min"], lim["q_max"])] * N
    out = []
    for sign in (1.0, -1.0):
        cost = np.zeros(nvar)
        cost[0] = sign
        res = linprog(
            cost,
            A_ub=A_ub,
            b_ub=b_ub,
            A_eq=A_eq,
            b_eq=b_eq,
            bounds=bounds,
            method="highs",
            options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
        )
        if res.status == 2:
            return None
        if res.status != 0:
            raise RuntimeError(f"LP failed: {res.message}")
        out.append(res.x[0])
    return out[0], out[1]


def stop_horizon(lim, dt, extra=1.2):
    """Steps that always suffice to stop from the worst state (thesis §2.6's N*)."""
    a = min(-lim["a_min"], lim["a_max"])
    j = min(-lim["j_min"], lim["j_max"])
    vmax = max(lim["v_max"], -lim["v_min"])
    amax = max(lim["a_max"], -lim["a_min"])
    t = amax / j + vmax / a + 2 * a / j
    return int(np.ceil(extra * t / dt)) + 10
