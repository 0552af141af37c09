r"""The control period of a serial chain of revolute joints, rolled out in one compiled call.

`PinocchioDynamics` rolls out MuJoCo's Euler substeps of the control period with the torque
held, and carries the torque sensitivities ``S_q = dq_i/dtau``, ``S_v = dv_i/dtau`` through
them (module doc of `dynamics`). With Pinocchio each substep is four or five calls from Python
(the ABA and its derivatives, the compensated gravity and its derivative, the sensitivity
update): at 10 substeps two rollouts cost about a sixth of a filtered step. Here the same
rollout runs as one compiled loop on the chain's parameters, read from the Pinocchio model:

* the inverse dynamics ``ID(q, v, a)`` by the recursive Newton-Euler algorithm, in each
  link's frame (angular velocity and acceleration, the frame origin's linear acceleration
  with gravity as the base's, then the forces back from the tip);
* the joint-space inertia column by column, ``M e_j = ID(q, 0, e_j)`` without gravity, and the
  acceleration ``a = M^-1 (tau - ID(q, v, 0))`` by a Cholesky solve;
* the sensitivities by differentiating the same recursion along each of the n directions
  ``(dq, dv) = (S_q e_k, S_v e_k)`` at the substep's acceleration (forward mode, exact):
  since ``ID(q, v, a(q, v, tau)) = tau``,
  ``da = M^-1 (dtau - dID/dq dq - dID/dv dv)``, with ``dtau = e_k + G_q dq - D dv``
  (the compensated gravity's derivative, the joint damping).

A rotation ``R = R_0 exp([s] q)`` about the joint axis s gives ``d(R^T x) = R^T dx - dq s x
(R^T x)`` and ``d(R y) = R (dy + dq s x y)``, which is all the differentiation needs.
`tests/test_fast_paths.py` checks it against Pinocchio's ABA, its analytical derivatives and
the Python rollout it replaces, to round-off.
"""

from __future__ import annotations

import numpy as np
from numba import njit

try:
    import pinocchio as pin
except ImportError:  # pragma: no cover - pinocchio is a dependency
    pin = None


class ChainParameters:
    """A serial chain of revolute joints as arrays: per joint its placement in the parent's
    frame (R0 (n, 3, 3), p (n, 3)), its axis (n, 3), its link's mass (n,), centre of mass
    (n, 3) and rotational inertia about it (n, 3, 3), in the joint's frame; the armature
    (n,); gravity (3,)."""

    def __init__(self, R0, p, axis, mass, com, inertia, armature, gravity):
        self.R0, self.p, self.axis = R0, p, axis
        self.mass, self.com, self.inertia = mass, com, inertia
        self.armature, self.gravity = armature, gravity

    @classmethod
    def from_pinocchio(cls, model) -> ChainParameters | None:
        """The chain of a Pinocchio model, or None where it is not a fixed-base serial chain of
        one-dof revolute joints (nq = nv, each joint's parent the one before) without armature
        (the Pinocchio path is used then)."""
        if pin is None:
            return None
        n = model.njoints - 1
        if n < 1 or model.nq != n or model.nv != n or list(model.parents)[1:] != list(range(n)):
            return None
        axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
        R0, p, axis = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        mass, com, inertia = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
        for i in range(n):
            joint = model.joints[i + 1]
            name = joint.shortname()
            if name in axes:
                axis[i] = axes[name]
            elif name == "JointModelRevoluteUnaligned":
                axis[i] = np.asarray(joint.extract().axis, float)
            else:
                return None
            placement = model.jointPlacements[i + 1]
            R0[i], p[i] = placement.rotation, placement.translation
            body = model.inertias[i + 1]
            mass[i], com[i], inertia[i] = body.mass, body.lever, body.inertia
        armature = np.asarray(model.armature, float).copy()
        if np.any(armature):  # checked against Pinocchio's ABA without armature only
            return None
        return cls(R0, p, axis, mass, com, inertia, armature, np.asarray(model.gravity.linear, float).copy())

    def arrays(self) -> tuple:
        return (self.R0, self.p, self.axis, self.mass, self.com, self.inertia, self.armature, self.gravity)


@njit(cache=True, inline="always")
def _cross(a, b, out):  # pragma: no cover - compiled
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _cross_k(a, b, k):  # pragma: no cover - compiled
    """The k-th component of a x b."""
    k1, k2 = (k + 1) % 3, (k + 2) % 3
    return a[k1] * b[k2] - a[k2] * b[k1]


@njit(cache=True)
def _rotations(R0, axis, q, R):  # pragma: no cover - compiled
    """R[i] = R0[i] exp([axis_i] q_i) (Rodrigues)."""
    n = q.shape[0]
    for i in range(n):
        s = axis[i]
        c, si = np.cos(q[i]), np.sin(q[i])
        C = 1.0 - c
        e00, e01, e02 = c + s[0] * s[0] * C, s[0] * s[1] * C - s[2] * si, s[0] * s[2] * C + s[1] * si
        e10, e11, e12 = s[1] * s[0] * C + s[2] * si, c + s[1] * s[1] * C, s[1] * s[2] * C - s[0] * si
        e20, e21, e22 = s[2] * s[0] * C - s[1] * si, s[2] * s[1] * C + s[0] * si, c + s[2] * s[2] * C
        for r in range(3):
            a0, a1, a2 = R0[i, r, 0], R0[i, r, 1], R0[i, r, 2]
            R[i, r, 0] = a0 * e00 + a1 * e10 + a2 * e20
            R[i, r, 1] = a0 * e01 + a1 * e11 + a2 * e21
            R[i, r, 2] = a0 * e02 + a1 * e12 + a2 * e22


@njit(cache=True)
def _rnea(R, p, axis, mass, com, inertia, armature, g, v, a, tau, W, A, LA, F, N, tmp):  # pragma: no cover
    """Inverse dynamics into `tau`, with the rotations R (`_rotations`) and base acceleration
    -g (pass zeros for none). Keeps each link's angular velocity W, angular acceleration A,
    origin's linear acceleration LA, and the forces F and moments N it passes to its parent
    (all in its frame), for `_rnea_tangents`. `tmp`: scratch, (8, 3)."""
    n = v.shape[0]
    t1, t2, t3 = tmp[0], tmp[1], tmp[2]
    w_prev, al_prev, la_prev = tmp[3], tmp[4], tmp[5]
    for k in range(3):
        w_prev[k] = 0.0
        al_prev[k] = 0.0
        la_prev[k] = -g[k]
    for i in range(n):
        Ri, s, pi = R[i], axis[i], p[i]
        # u = la_prev + al_prev x p + w_prev x (w_prev x p), in the parent's frame
        _cross(w_prev, pi, t1)
        _cross(w_prev, t1, t2)
        _cross(al_prev, pi, t3)
        for k in range(3):
            t1[k] = la_prev[k] + t3[k] + t2[k]
        for k in range(3):
            W[i, k] = Ri[0, k] * w_prev[0] + Ri[1, k] * w_prev[1] + Ri[2, k] * w_prev[2] + s[k] * v[i]
            A[i, k] = Ri[0, k] * al_prev[0] + Ri[1, k] * al_prev[1] + Ri[2, k] * al_prev[2] + s[k] * a[i]
            LA[i, k] = Ri[0, k] * t1[0] + Ri[1, k] * t1[1] + Ri[2, k] * t1[2]
        for k in range(3):
            t2[k] = s[k] * v[i]
        _cross(W[i], t2, t3)
        for k in range(3):
            A[i, k] += t3[k]
        w_prev, al_prev, la_prev = W[i], A[i], LA[i]
    for i in range(n):
        c, I = com[i], inertia[i]
        _cross(W[i], c, t1)
        _cross(W[i], t1, t2)
        _cross(A[i], c, t3)
        for k in range(3):
            F[i, k] = mass[i] * (LA[i, k] + t3[k] + t2[k])
        for k in range(3):
            t1[k] = I[k, 0] * W[i, 0] + I[k, 1] * W[i, 1] + I[k, 2] * W[i, 2]
        _cross(W[i], t1, t2)
        _cross(c, F[i], t3)
        for k in range(3):
            N[i, k] = I[k, 0] * A[i, 0] + I[k, 1] * A[i, 1] + I[k, 2] * A[i, 2] + t2[k] + t3[k]
    for i in range(n - 1, -1, -1):
        if i + 1 < n:
            Rj, pj = R[i + 1], p[i + 1]
            for k in range(3):
                t1[k] = Rj[k, 0] * F[i + 1, 0] + Rj[k, 1] * F[i + 1, 1] + Rj[k, 2] * F[i + 1, 2]
                t2[k] = Rj[k, 0] * N[i + 1, 0] + Rj[k, 1] * N[i + 1, 1] + Rj[k, 2] * N[i + 1, 2]
            _cross(pj, t1, t3)
            for k in range(3):
                F[i, k] += t1[k]
                N[i, k] += t2[k] + t3[k]
        s = axis[i]
        tau[i] = s[0] * N[i, 0] + s[1] * N[i, 1] + s[2] * N[i, 2] + armature[i] * a[i]


@njit(cache=True)
def _rnea_tangents(R, p, axis, mass, com, inertia, v, W, A, LA, F, N, dQ, dV, out, buf):  # pragma: no cover
    """The derivative of `_rnea`'s torque at its last evaluation (its stored W, A, LA, F, N),
    the acceleration held, along each of the m directions ``(dQ[:, c], dV[:, c])``, into
    ``out[:, c]`` (dQ, dV, out: (n, m); scratch `buf`: (5, n, 3, m)). Each line of the
    recursion differentiated, with the rotations' rules of the module doc."""
    n, m = dQ.shape
    dW, dA, dLA, dF, dN = buf[0], buf[1], buf[2], buf[3], buf[4]
    for i in range(n):
        Ri, s, pi = R[i], axis[i], p[i]
        s0, s1, s2 = s[0], s[1], s[2]
        if i > 0:
            w0, w1, w2 = W[i - 1, 0], W[i - 1, 1], W[i - 1, 2]
            l0, l1, l2 = A[i - 1, 0], A[i - 1, 1], A[i - 1, 2]
        else:
            w0 = w1 = w2 = l0 = l1 = l2 = 0.0
        p0, p1, p2 = pi[0], pi[1], pi[2]
        # w_prev x p; R^T w_prev, R^T al_prev and s x each; s x LA[i]
        x0, x1, x2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
        rw0 = Ri[0, 0] * w0 + Ri[1, 0] * w1 + Ri[2, 0] * w2
        rw1 = Ri[0, 1] * w0 + Ri[1, 1] * w1 + Ri[2, 1] * w2
        rw2 = Ri[0, 2] * w0 + Ri[1, 2] * w1 + Ri[2, 2] * w2
        ra0 = Ri[0, 0] * l0 + Ri[1, 0] * l1 + Ri[2, 0] * l2
        ra1 = Ri[0, 1] * l0 + Ri[1, 1] * l1 + Ri[2, 1] * l2
        ra2 = Ri[0, 2] * l0 + Ri[1, 2] * l1 + Ri[2, 2] * l2
        sw0, sw1, sw2 = s1 * rw2 - s2 * rw1, s2 * rw0 - s0 * rw2, s0 * rw1 - s1 * rw0
        sa0, sa1, sa2 = s1 * ra2 - s2 * ra1, s2 * ra0 - s0 * ra2, s0 * ra1 - s1 * ra0
        L0, L1, L2 = LA[i, 0], LA[i, 1], LA[i, 2]
        sl0, sl1, sl2 = s1 * L2 - s2 * L1, s2 * L0 - s0 * L2, s0 * L1 - s1 * L0
        W0, W1, W2 = W[i, 0], W[i, 1], W[i, 2]
        vi = v[i]
        for c in range(m):
            dq, dv = dQ[i, c], dV[i, c]
            if i > 0:
                a0, a1, a2 = dW[i - 1, 0, c], dW[i - 1, 1, c], dW[i - 1, 2, c]
                b0, b1, b2 = dA[i - 1, 0, c], dA[i - 1, 1, c], dA[i - 1, 2, c]
                e0, e1, e2 = dLA[i - 1, 0, c], dLA[i - 1, 1, c], dLA[i - 1, 2, c]
                # u = dla + dal x p + dw x (w_prev x p) + w_prev x (dw x p)
                y0, y1, y2 = a1 * p2 - a2 * p1, a2 * p0 - a0 * p2, a0 * p1 - a1 * p0
                u0 = e0 + (b1 * p2 - b2 * p1) + (a1 * x2 - a2 * x1) + (w1 * y2 - w2 * y1)
                u1 = e1 + (b2 * p0 - b0 * p2) + (a2 * x0 - a0 * x2) + (w2 * y0 - w0 * y2)
                u2 = e2 + (b0 * p1 - b1 * p0) + (a0 * x1 - a1 * x0) + (w0 * y1 - w1 * y0)
                rdw0 = Ri[0, 0] * a0 + Ri[1, 0] * a1 + Ri[2, 0] * a2
                rdw1 = Ri[0, 1] * a0 + Ri[1, 1] * a1 + Ri[2, 1] * a2
                rdw2 = Ri[0, 2] * a0 + Ri[1, 2] * a1 + Ri[2, 2] * a2
                rda0 = Ri[0, 0] * b0 + Ri[1, 0] * b1 + Ri[2, 0] * b2
                rda1 = Ri[0, 1] * b0 + Ri[1, 1] * b1 + Ri[2, 1] * b2
                rda2 = Ri[0, 2] * b0 + Ri[1, 2] * b1 + Ri[2, 2] * b2
                ru0 = Ri[0, 0] * u0 + Ri[1, 0] * u1 + Ri[2, 0] * u2
                ru1 = Ri[0, 1] * u0 + Ri[1, 1] * u1 + Ri[2, 1] * u2
                ru2 = Ri[0, 2] * u0 + Ri[1, 2] * u1 + Ri[2, 2] * u2
            else:
                rdw0 = rdw1 = rdw2 = rda0 = rda1 = rda2 = ru0 = ru1 = ru2 = 0.0
            d0 = rdw0 - dq * sw0 + s0 * dv
            d1 = rdw1 - dq * sw1 + s1 * dv
            d2 = rdw2 - dq * sw2 + s2 * dv
            dW[i, 0, c], dW[i, 1, c], dW[i, 2, c] = d0, d1, d2
            # dA = R^T dal - dq s x R^T al + dW x (s v) + W x (s dv)
            q0, q1, q2 = s0 * vi, s1 * vi, s2 * vi
            r0, r1, r2 = s0 * dv, s1 * dv, s2 * dv
            dA[i, 0, c] = rda0 - dq * sa0 + (d1 * q2 - d2 * q1) + (W1 * r2 - W2 * r1)
            dA[i, 1, c] = rda1 - dq * sa1 + (d2 * q0 - d0 * q2) + (W2 * r0 - W0 * r2)
            dA[i, 2, c] = rda2 - dq * sa2 + (d0 * q1 - d1 * q0) + (W0 * r1 - W1 * r0)
            dLA[i, 0, c] = ru0 - dq * sl0
            dLA[i, 1, c] = ru1 - dq * sl1
            dLA[i, 2, c] = ru2 - dq * sl2
    work = np.empty((7, 3))
    dd, db, y, f, idd, wc, iw = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    for i in range(n):
        cv, I, mi, Wi = com[i], inertia[i], mass[i], W[i]
        for k in range(3):
            wc[k] = _cross_k(Wi, cv, k)
            iw[k] = I[k, 0] * Wi[0] + I[k, 1] * Wi[1] + I[k, 2] * Wi[2]
        for c in range(m):
            for k in range(3):
                dd[k], db[k] = dW[i, k, c], dA[i, k, c]
            for k in range(3):
                y[k] = _cross_k(dd, cv, k)
                idd[k] = I[k, 0] * dd[0] + I[k, 1] * dd[1] + I[k, 2] * dd[2]
            # d(a_c) = dLA + dA x c + dW x (W x c) + W x (dW x c); dF = m d(a_c)
            for k in range(3):
                f[k] = mi * (dLA[i, k, c] + _cross_k(db, cv, k) + _cross_k(dd, wc, k) + _cross_k(Wi, y, k))
                dF[i, k, c] = f[k]
            # dN = I dA + dW x (I W) + W x (I dW) + c x dF
            for k in range(3):
                dN[i, k, c] = (
                    I[k, 0] * db[0]
                    + I[k, 1] * db[1]
                    + I[k, 2] * db[2]
                    + _cross_k(dd, iw, k)
                    + _cross_k(Wi, idd, k)
                    + _cross_k(cv, f, k)
                )
    for i in range(n - 1, -1, -1):
        s = axis[i]
        if i + 1 < n:
            j = i + 1
            Rj, pj, sj = R[j], p[j], axis[j]
            Fj0, Fj1, Fj2 = F[j, 0], F[j, 1], F[j, 2]
            Nj0, Nj1, Nj2 = N[j, 0], N[j, 1], N[j, 2]
            sf0, sf1, sf2 = sj[1] * Fj2 - sj[2] * Fj1, sj[2] * Fj0 - sj[0] * Fj2, sj[0] * Fj1 - sj[1] * Fj0
            sn0, sn1, sn2 = sj[1] * Nj2 - sj[2] * Nj1, sj[2] * Nj0 - sj[0] * Nj2, sj[0] * Nj1 - sj[1] * Nj0
            for c in range(m):
                dq = dQ[j, c]
                a0, a1, a2 = dF[j, 0, c] + dq * sf0, dF[j, 1, c] + dq * sf1, dF[j, 2, c] + dq * sf2
                b0, b1, b2 = dN[j, 0, c] + dq * sn0, dN[j, 1, c] + dq * sn1, dN[j, 2, c] + dq * sn2
                t0 = Rj[0, 0] * a0 + Rj[0, 1] * a1 + Rj[0, 2] * a2
                t1 = Rj[1, 0] * a0 + Rj[1, 1] * a1 + Rj[1, 2] * a2
                t2 = Rj[2, 0] * a0 + Rj[2, 1] * a1 + Rj[2, 2] * a2
                dF[i, 0, c] += t0
                dF[i, 1, c] += t1
                dF[i, 2, c] += t2
                dN[i, 0, c] += Rj[0, 0] * b0 + Rj[0, 1] * b1 + Rj[0, 2] * b2 + (pj[1] * t2 - pj[2] * t1)
                dN[i, 1, c] += Rj[1, 0] * b0 + Rj[1, 1] * b1 + Rj[1, 2] * b2 + (pj[2] * t0 - pj[0] * t2)
                dN[i, 2, c] += Rj[2, 0] * b0 + Rj[2, 1] * b1 + Rj[2, 2] * b2 + (pj[0] * t1 - pj[1] * t0)
        for c in range(m):
            out[i, c] = s[0] * dN[i, 0, c] + s[1] * dN[i, 1, c] + s[2] * dN[i, 2, c]


@njit(cache=True)
def _mass_matrix(R, p, axis, mass, com, inertia, armature, M, comp, tmp):  # pragma: no cover
    """M(q) by the composite rigid bodies (R: `_rotations`). Each subtree's mass, first
    moment h and rotational inertia I about its root joint's origin, in that joint's frame,
    are summed from the tip: a child's (m, h_c, I_c) in frame j moves to its parent's frame
    with ``h = m p + R h_c``, ``I = R I_c R^T - m [p]^2 - [p][R h_c] - [R h_c][p]`` ([x]: the
    cross-product matrix). A unit rate of joint i moves subtree i with momentum ``(I s_i,
    s_i x h)`` about its origin; carried to each joint j <= i (moment ``R n + p x R f``, force
    ``R f``), its moment along s_j is ``M[j, i]``. `comp`: scratch (n, 15); `tmp` (8, 3)."""
    n = M.shape[0]
    for i in range(n - 1, -1, -1):
        m, c, Ic = mass[i], com[i], inertia[i]
        # the link's own: h = m c, I_o = I_c + m (|c|^2 1 - c c^T)
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        comp[i, 0] = m
        for k in range(3):
            comp[i, 1 + k] = m * c[k]
        for r in range(3):
            for k in range(3):
                comp[i, 4 + 3 * r + k] = Ic[r, k] + m * ((cc if r == k else 0.0) - c[r] * c[k])
        if i + 1 < n:
            j = i + 1
            Rj, pj = R[j], p[j]
            mj = comp[j, 0]
            hR = tmp[0]
            for k in range(3):
                hR[k] = Rj[k, 0] * comp[j, 1] + Rj[k, 1] * comp[j, 2] + Rj[k, 2] * comp[j, 3]
            comp[i, 0] += mj
            for k in range(3):
                comp[i, 1 + k] += mj * pj[k] + hR[k]
            # R I_c R^T
            for r in range(3):
                for k in range(3):
                    acc = 0.0
                    for a in range(3):
                        for b in range(3):
                            acc += Rj[r, a] * comp[j, 4 + 3 * a + b] * Rj[k, b]
                    comp[i, 4 + 3 * r + k] += acc
            # - m [p]^2 - [p][hR] - [hR][p]: [x][y] = y x^T - (x.y) 1
            pp = pj[0] * pj[0] + pj[1] * pj[1] + pj[2] * pj[2]
            ph = pj[0] * hR[0] + pj[1] * hR[1] + pj[2] * hR[2]
            for r in range(3):
                for k in range(3):
                    d = 1.0 if r == k else 0.0
                    sq = pj[k] * pj[r] - pp * d  # [p][p] = p p^T - |p|^2 1
                    cross_terms = (hR[r] * pj[k] - ph * d) + (pj[r] * hR[k] - ph * d)
                    comp[i, 4 + 3 * r + k] += -mj * sq - cross_terms
    nvec, fvec, t1, t2 = tmp[1], tmp[2], tmp[3], tmp[4]
    for i in range(n):
        s = axis[i]
        for r in range(3):
            nvec[r] = comp[i, 4 + 3 * r] * s[0] + comp[i, 5 + 3 * r] * s[1] + comp[i, 6 + 3 * r] * s[2]
        h = comp[i, 1:4]
        _cross(s, h, fvec)
        M[i, i] = s[0] * nvec[0] + s[1] * nvec[1] + s[2] * nvec[2] + armature[i]
        for j in range(i - 1, -1, -1):
            Rk, pk = R[j + 1], p[j + 1]  # frame j+1 in frame j
            for r in range(3):
                t1[r] = Rk[r, 0] * fvec[0] + Rk[r, 1] * fvec[1] + Rk[r, 2] * fvec[2]
                t2[r] = Rk[r, 0] * nvec[0] + Rk[r, 1] * nvec[1] + Rk[r, 2] * nvec[2]
            _cross(pk, t1, nvec)
            for r in range(3):
                nvec[r] += t2[r]
                fvec[r] = t1[r]
            sj = axis[j]
            M[j, i] = sj[0] * nvec[0] + sj[1] * nvec[1] + sj[2] * nvec[2]
            M[i, j] = M[j, i]


@njit(cache=True)
def _cholesky_solve(M, b, L, x):  # pragma: no cover - compiled
    """x = M^-1 b (M symmetric positive definite), L its Cholesky factor (filled)."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    _cholesky_apply(L, b, np.empty(n), x)


@njit(cache=True)
def _cholesky_apply(L, b, y, x):  # pragma: no cover - compiled
    """x = (L L^T)^-1 b by the two triangular solves (y: scratch)."""
    n = L.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@njit(cache=True)
def forward_dynamics(R0, p, axis, mass, com, inertia, armature, g, q, v, tau):  # pragma: no cover
    """``a = M(q)^-1 (tau - ID(q, v, 0))`` (what Pinocchio's ABA returns)."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    _rotations(R0, axis, q, R)
    W, A, LA, F, N = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    M, L = np.empty((n, n)), np.zeros((n, n))
    tmp = np.empty((8, 3))
    _mass_matrix(R, p, axis, mass, com, inertia, armature, M, np.empty((n, 15)), tmp)
    b = np.empty(n)
    _rnea(R, p, axis, mass, com, inertia, armature, g, v, np.zeros(n), b, W, A, LA, F, N, tmp)
    a = np.empty(n)
    _cholesky_solve(M, tau - b, L, a)
    return a


@njit(cache=True)
def gravity(R0, p, axis, mass, com, inertia, armature, g, q):  # pragma: no cover - compiled
    """The generalized gravity torque ``ID(q, 0, 0)``."""
    n = q.shape[0]
    R = np.empty((n, 3, 3))
    _rotations(R0, axis, q, R)
    W, A, LA, F, N = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    out = np.empty(n)
    _rnea(R, p, axis, mass, com, inertia, armature, g, np.zeros(n), np.zeros(n), out, W, A, LA, F, N, np.empty((8, 3)))
    return out


@njit(cache=True)
def rollout(
    dyn: tuple,
    arm: tuple,
    q,
    v,
    tau_nom,
    D,
    h: float,
    n_sub: int,
    compensate: bool,
    jacobian: bool,
    same: bool,
    exc_lo,
    exc_hi,
    g_lo,
    g_hi,
):  # pragma: no cover - compiled
    """`PinocchioDynamics._rollout` (explicit damping) in one call: n_sub Euler substeps
    ``v += h M^-1 (tau - b - D v)``, ``q += h v``, the torque `tau_nom` held plus (with
    `compensate`) the change of the gravity of `arm` (the compensated model) since the
    period's start. `dyn`, `arm`: `ChainParameters.arrays()`; `same`: they are the same chain,
    so that the compensation cancels the gravity in the derivative: the tangents are then of
    the inverse dynamics without gravity, and the compensated gravity's are not needed. Fills how far the velocity at the substeps' ends strays
    below and above the straight line between the period's ends (exc_lo <= 0 <= exc_hi, per
    joint) and the gravity change's range (g_lo, g_hi: from 0).
    Returns (the end velocity, the end position, S_v: dv_end/dtau_nom, zeros without
    `jacobian`)."""
    R0, p, axis, mass, com, inertia, armature, g = dyn
    aR0, ap, aaxis, amass, acom, ainertia, aarmature, ag = arm
    n = q.shape[0]
    R, Ra = np.empty((n, 3, 3)), np.empty((n, 3, 3))
    W, A, LA, F, N = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    aW, aA, aLA, aF, aN = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    M, L = np.empty((n, n)), np.zeros((n, n))
    zeros = np.zeros(n)
    Sq, Sv = np.zeros((n, n)), np.zeros((n, n))
    g0 = np.zeros(n)
    gi = np.empty(n)
    b, rhs, a = np.empty(n), np.empty(n), np.empty(n)
    da, da_col = np.empty(n), np.empty(n)
    dacc = np.empty((n, n))  # da/dtau_nom of the substep
    tmp, comp = np.empty((8, 3)), np.empty((n, 15))
    dIDs, dgs, zeros2 = np.empty((n, n)), np.zeros((n, n)), np.zeros((n, n))
    tbuf = np.empty((5, n, 3, n))
    zero3 = np.zeros(3)
    qi, vi = q.copy(), v.copy()
    path = np.empty((n_sub + 1, n))  # the velocities at the substeps' ends
    for k in range(n):
        path[0, k] = v[k]
        g_lo[k] = 0.0
        g_hi[k] = 0.0
    if compensate:
        _rotations(aR0, aaxis, q, Ra)
        _rnea(Ra, ap, aaxis, amass, acom, ainertia, aarmature, ag, zeros, zeros, g0, aW, aA, aLA, aF, aN, tmp)
    for i in range(n_sub):
        _rotations(R0, axis, qi, R)
        for k in range(n):
            rhs[k] = tau_nom[k] - D[k] * vi[k]
        if compensate:
            if i > 0:
                _rotations(aR0, aaxis, qi, Ra)
                _rnea(Ra, ap, aaxis, amass, acom, ainertia, aarmature, ag, zeros, zeros, gi, aW, aA, aLA, aF, aN, tmp)
                for k in range(n):
                    d = gi[k] - g0[k]
                    g_lo[k] = min(g_lo[k], d)
                    g_hi[k] = max(g_hi[k], d)
                    rhs[k] += d
            # (at i = 0 the arm's recursion holds its state at q from g0: its derivative's)
        _mass_matrix(R, p, axis, mass, com, inertia, armature, M, comp, tmp)
        _rnea(R, p, axis, mass, com, inertia, armature, g, vi, zeros, b, W, A, LA, F, N, tmp)
        for k in range(n):
            rhs[k] -= b[k]
        _cholesky_solve(M, rhs, L, a)
        if jacobian:
            # the recursion's stored state at (qi, vi, a), for its tangents (without gravity
            # where the compensation cancels it)
            cancel = compensate and same
            _rnea(R, p, axis, mass, com, inertia, armature, zero3 if cancel else g, vi, a, b, W, A, LA, F, N, tmp)
            _rnea_tangents(R, p, axis, mass, com, inertia, vi, W, A, LA, F, N, Sq, Sv, dIDs, tbuf)
            if compensate and not cancel:
                _rnea_tangents(Ra, ap, aaxis, amass, acom, ainertia, zeros, aW, aA, aLA, aF, aN, Sq, zeros2, dgs, tbuf)
            for col in range(n):
                for k in range(n):
                    rhs[k] = (1.0 if k == col else 0.0) + dgs[k, col] - D[k] * Sv[k, col] - dIDs[k, col]
                # M's factor L from this substep's solve
                _cholesky_apply(L, rhs, da, da_col)
                for r in range(n):
                    dacc[r, col] = da_col[r]
            for r in range(n):
                for col in range(n):
                    Sv[r, col] += h * dacc[r, col]
                    Sq[r, col] += h * Sv[r, col]
        for k in range(n):
            vi[k] += h * a[k]
            qi[k] += h * vi[k]
            path[i + 1, k] = vi[k]
    if compensate:
        _rotations(aR0, aaxis, qi, Ra)
        _rnea(Ra, ap, aaxis, amass, acom, ainertia, aarmature, ag, zeros, zeros, gi, aW, aA, aLA, aF, aN, tmp)
        for k in range(n):
            d = gi[k] - g0[k]
            g_lo[k] = min(g_lo[k], d)
            g_hi[k] = max(g_hi[k], d)
    step = 1.0 / n_sub
    for k in range(n):
        lo, hi = 0.0, 0.0
        for i in range(n_sub + 1):
            dev = path[i, k] - (v[k] + (i * step) * (vi[k] - v[k]))
            lo, hi = min(lo, dev), max(hi, dev)
        exc_lo[k], exc_hi[k] = lo, hi
    return vi, qi, Sv
