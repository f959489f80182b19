"""
Planar multibody tree of the seated occupant (sagittal plane, vehicle frame).

A general planar-tree formulation (MODEL.md 6): body 0 is a floating base
(x, z, pitch) and every other body hangs from its parent by a revolute joint.
Generalised coordinates are ``q = [x, z, phi_0, q_1 .. q_{n-1}]`` where
``q_b`` is the relative angle of body b to its parent, so coordinate
``2 + b`` is the rotation of body b (``2`` is the base pitch).

Frames follow REP-103 (x forward, z up); a positive angle is a pitch about +y,
which tilts a body's local up axis toward +x (forward flexion).  The rotation
``R(phi)`` maps local (x, z) to vehicle (x, z).

Equations of motion: ``M(q) qdd = Q(q, qd) - c(q, qd)``, with the mass matrix
``M = sum_b m_b Jc_b^T Jc_b + I_b Jw_b^T Jw_b`` and the velocity-product term
``c = sum_b m_b Jc_b^T (dJc_b/dt qd)`` assembled from body Jacobians (the
composite formulation of Featherstone's planar case); nothing is expanded by hand
per segment, so any tree given by ``parent`` works.
"""
from collections import namedtuple

import numpy as np

from ahbm_ros.model._jit import njit

#: Immutable tree description (MuJoCo-style model/state split): arrays per body.
BodyTree = namedtuple('BodyTree', [
    'parent',           # int64 (n,), parent body index, -1 for the base
    'joint_in_parent',  # (n, 2) joint position in the parent's local frame, m
    'com_local',        # (n, 2) centre of mass in the body's local frame, m
    'mass_kg',          # (n,)
    'inertia_kgm2',     # (n,) pitch inertia about the centre of mass
    'ancestor',         # bool (n, n): ancestor[b, a] true if a is b or an ancestor of b
])


def make_tree(parent, joint_in_parent, com_local, mass_kg, inertia_kgm2):
    """Build a BodyTree, checking that parents precede children."""
    parent = np.asarray(parent, dtype=np.int64)
    n = parent.size
    if parent[0] != -1 or np.any(parent[1:] < 0) or np.any(parent[1:] >= np.arange(1, n)):
        raise ValueError('body tree: body 0 must be the base and parents must precede children')
    ancestor = np.zeros((n, n), dtype=np.bool_)
    for b in range(n):
        a = b
        while a >= 0:
            ancestor[b, a] = True
            a = parent[a]
    return BodyTree(parent, np.asarray(joint_in_parent, float).reshape(n, 2),
                    np.asarray(com_local, float).reshape(n, 2), np.asarray(mass_kg, float),
                    np.asarray(inertia_kgm2, float), ancestor)


@njit
def rotate(phi, lx, lz):
    """Rotate a local vector into the vehicle frame, R(phi) (x, z)."""
    c = np.cos(phi)
    s = np.sin(phi)
    return lx * c + lz * s, -lx * s + lz * c


@njit
def rotate_cs(cs, b, lx, lz):
    """Rotate a local vector of body b by its cached (cos, sin) pitch, cs (n, 2)."""
    return lx * cs[b, 0] + lz * cs[b, 1], -lx * cs[b, 1] + lz * cs[b, 0]


@njit
def forward_kinematics(tree, q, qd, phi, omega, origin, origin_vel, origin_acc, cs):
    """
    Absolute angles, rates, joint origins, their velocities and qdd-free accelerations.

    ``cs`` receives each body's (cos, sin) of its pitch, so later force laws
    rotate without recomputing trigonometry (the hot path runs 4000 times per s).

    ``origin_acc`` is the acceleration of each body origin with ``qdd = 0``
    (the ``dJ/dt qd`` part), used for the velocity-product term.
    """
    n = tree.parent.size
    phi[0] = q[2]
    cs[0, 0] = np.cos(q[2])
    cs[0, 1] = np.sin(q[2])
    omega[0] = qd[2]
    origin[0, 0] = q[0]
    origin[0, 1] = q[1]
    origin_vel[0, 0] = qd[0]
    origin_vel[0, 1] = qd[1]
    origin_acc[0, 0] = 0.0
    origin_acc[0, 1] = 0.0
    for b in range(1, n):
        p = tree.parent[b]
        phi[b] = phi[p] + q[2 + b]
        cs[b, 0] = np.cos(phi[b])
        cs[b, 1] = np.sin(phi[b])
        omega[b] = omega[p] + qd[2 + b]
        rx, rz = rotate_cs(cs, p, tree.joint_in_parent[b, 0], tree.joint_in_parent[b, 1])
        origin[b, 0] = origin[p, 0] + rx
        origin[b, 1] = origin[p, 1] + rz
        # d/dt R(phi) r = omega * (r_z, -r_x); second derivative at qdd=0: -omega^2 r.
        origin_vel[b, 0] = origin_vel[p, 0] + omega[p] * rz
        origin_vel[b, 1] = origin_vel[p, 1] - omega[p] * rx
        origin_acc[b, 0] = origin_acc[p, 0] - omega[p] * omega[p] * rx
        origin_acc[b, 1] = origin_acc[p, 1] - omega[p] * omega[p] * rz


@njit
def kinematics(tree, q, qd):
    """Allocate and fill (phi, omega, origin, origin_vel, origin_acc, cs) at (q, qd)."""
    n = tree.parent.size
    phi = np.empty(n)
    omega = np.empty(n)
    origin = np.empty((n, 2))
    origin_vel = np.empty((n, 2))
    origin_acc = np.empty((n, 2))
    cs = np.empty((n, 2))
    forward_kinematics(tree, q, qd, phi, omega, origin, origin_vel, origin_acc, cs)
    return phi, omega, origin, origin_vel, origin_acc, cs


@njit
def point_state(tree, cs, omega, origin, origin_vel, body, lx, lz):
    """Vehicle-frame position and velocity of a point fixed in a body (body -1: vehicle)."""
    if body < 0:
        return lx, lz, 0.0, 0.0
    rx, rz = rotate_cs(cs, body, lx, lz)
    return (origin[body, 0] + rx, origin[body, 1] + rz,
            origin_vel[body, 0] + omega[body] * rz, origin_vel[body, 1] - omega[body] * rx)


@njit
def add_point_force(tree, origin, body, px, pz, fx, fz, gen_force):
    """Map a force (fx, fz) at point (px, pz) of ``body`` to generalised forces: J^T F."""
    if body < 0:
        return
    gen_force[0] += fx
    gen_force[1] += fz
    for a in range(body + 1):
        if tree.ancestor[body, a]:
            # Torque about the rotation centre of coordinate 2+a (pitch about +y).
            gen_force[2 + a] += (pz - origin[a, 1]) * fx - (px - origin[a, 0]) * fz


@njit
def mass_matrix_and_bias(tree, cs, omega, origin, origin_acc, gx, gz, mass, bias, com):
    """
    Mass matrix M(q), bias = c(q, qd) - Q_gravity, and body centres of mass.

    ``(gx, gz)`` is the specific body force of gravity plus the vehicle's
    inertial load in the vehicle frame (m/s^2), applied at every centre of mass.
    """
    n = tree.parent.size
    nq = n + 2
    mass[:, :] = 0.0
    bias[:] = 0.0
    cols = np.empty(nq, np.int64)    # coordinates that move body b (its Jacobian's support)
    jx = np.empty(nq)
    jz = np.empty(nq)
    rot = np.empty(nq)
    for b in range(n):
        rx, rz = rotate_cs(cs, b, tree.com_local[b, 0], tree.com_local[b, 1])
        cx = origin[b, 0] + rx
        cz = origin[b, 1] + rz
        com[b, 0] = cx
        com[b, 1] = cz
        acc_x = origin_acc[b, 0] - omega[b] * omega[b] * rx
        acc_z = origin_acc[b, 1] - omega[b] * omega[b] * rz
        cols[0], jx[0], jz[0], rot[0] = 0, 1.0, 0.0, 0.0
        cols[1], jx[1], jz[1], rot[1] = 1, 0.0, 1.0, 0.0
        k = 2
        for a in range(b + 1):
            if tree.ancestor[b, a]:
                cols[k] = 2 + a
                jx[k] = cz - origin[a, 1]
                jz[k] = -(cx - origin[a, 0])
                rot[k] = 1.0
                k += 1
        m = tree.mass_kg[b]
        inertia = tree.inertia_kgm2[b]
        fx = m * (acc_x - gx)
        fz = m * (acc_z - gz)
        for u in range(k):
            i = cols[u]
            bias[i] += jx[u] * fx + jz[u] * fz
            for v in range(u, k):
                mass[i, cols[v]] += m * (jx[u] * jx[v] + jz[u] * jz[v]) + inertia * rot[u] * rot[v]
    for i in range(nq):
        for j in range(i):
            mass[i, j] = mass[j, i]


@njit
def solve_spd(a, b, first):
    """
    Solve a[first:, first:] x = b[first:] by Cholesky (x is 0 before ``first``).

    ``first = 3`` holds the base fixed (for tests and fixtures).
    """
    n = b.size
    m = n - first
    low = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = a[first + i, first + j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                low[i, i] = np.sqrt(s) if s > 0.0 else np.nan
            else:
                low[i, j] = s / low[j, j]
    y = np.zeros(m)
    for i in range(m):
        s = b[first + i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    x = np.zeros(n)
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= low[k, i] * x[first + k]
        x[first + i] = s / low[i, i]
    return x


def kinetic_energy(mass, qd):
    """Kinetic energy 0.5 qd^T M qd, J."""
    return 0.5 * float(qd @ mass @ qd)
