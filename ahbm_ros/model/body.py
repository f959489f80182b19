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
def forward_kinematics(tree, q, qd, phi, omega, origin, origin_vel, origin_acc):
    """
    Absolute angles, rates, joint origins, their velocities and qdd-free accelerations.

    ``origin_acc`` is the acceleration of each body origin with ``qdd = 0``
    (the ``dJ/dt qd`` part), used for the velocity-product term.
    """
    n = tree.parent.size
    phi[0] = q[2]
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
        omega[b] = omega[p] + qd[2 + b]
        rx, rz = rotate(phi[p], tree.joint_in_parent[b, 0], tree.joint_in_parent[b, 1])
        origin[b, 0] = origin[p, 0] + rx
        origin[b, 1] = origin[p, 1] + rz
        # d/dt R(phi) r = omega * (r_z, -r_x); second derivative at qdd=0: -omega^2 r.
        origin_vel[b, 0] = origin_vel[p, 0] + omega[p] * rz
        origin_vel[b, 1] = origin_vel[p, 1] - omega[p] * rx
        origin_acc[b, 0] = origin_acc[p, 0] - omega[p] * omega[p] * rx
        origin_acc[b, 1] = origin_acc[p, 1] - omega[p] * omega[p] * rz


@njit
def point_state(tree, phi, omega, origin, origin_vel, body, lx, lz):
    """Vehicle-frame position and velocity of a point fixed in a body (body -1: vehicle)."""
    if body < 0:
        return lx, lz, 0.0, 0.0
    rx, rz = rotate(phi[body], lx, lz)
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
def mass_matrix_and_bias(tree, phi, omega, origin, origin_acc, gx, gz, mass, bias, com):
    """
    Mass matrix M(q), bias = c(q, qd) - Q_gravity, and body centres of mass.

    ``(gx, gz)`` is the specific body force of gravity plus the vehicle's
    inertial load in the vehicle frame (m/s^2), applied at every centre of mass.
    """
    n = tree.parent.size
    nq = n + 2
    mass[:, :] = 0.0
    bias[:] = 0.0
    jac = np.zeros((2, nq))
    for b in range(n):
        rx, rz = rotate(phi[b], tree.com_local[b, 0], tree.com_local[b, 1])
        cx = origin[b, 0] + rx
        cz = origin[b, 1] + rz
        com[b, 0] = cx
        com[b, 1] = cz
        acc_x = origin_acc[b, 0] - omega[b] * omega[b] * rx
        acc_z = origin_acc[b, 1] - omega[b] * omega[b] * rz
        jac[:, :] = 0.0
        jac[0, 0] = 1.0
        jac[1, 1] = 1.0
        for a in range(b + 1):
            if tree.ancestor[b, a]:
                jac[0, 2 + a] = cz - origin[a, 1]
                jac[1, 2 + a] = -(cx - origin[a, 0])
        m = tree.mass_kg[b]
        inertia = tree.inertia_kgm2[b]
        for i in range(nq):
            ji0 = jac[0, i]
            ji1 = jac[1, i]
            wi = 1.0 if (i >= 2 and tree.ancestor[b, i - 2]) else 0.0
            bias[i] += m * (ji0 * (acc_x - gx) + ji1 * (acc_z - gz))
            for j in range(i, nq):
                wj = 1.0 if (j >= 2 and tree.ancestor[b, j - 2]) else 0.0
                mass[i, j] += m * (ji0 * jac[0, j] + ji1 * jac[1, j]) + inertia * wi * wj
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
