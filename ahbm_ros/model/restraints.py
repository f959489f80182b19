"""
Force laws of the seat, belt, retractor, pre-tensioner, steering wheel and hand contacts.

MODEL.md 6 (ours, parameters in config/plant.yaml with their sources):

- contact: a point of one body against a plane fixed to another body (or to the
  vehicle, body -1): compression-only penalty ``k_n·d + c_n·d'`` and elastic-plastic
  (stick-slip) friction, a tangential spring to a sliding anchor capped at
  ``mu·F_n``, so a seated occupant holds still instead of creeping;
- grip: a point-to-point spring-damper (driver's hands on the rim, knees on the
  lower-leg support) anchored at the settled posture;
- belt: one webbing from the retractor at the D-ring over via points on the
  torso to the buckle and over the pelvis to the outboard anchor, tension-only,
  the same tension along the whole webbing (frictionless via points);
- retractor: below the lock threshold it reels webbing in and out to hold
  ``max(comfort tension, pre-tension command)``; once locked (vehicle-sensitive,
  deceleration above the threshold) it pays out no more webbing, so only the
  webbing stretches, while the motorised pre-tensioner can still reel in.
"""
from collections import namedtuple

import numpy as np

from ahbm_ros.model._jit import njit
from ahbm_ros.model.body import add_point_force, point_state, rotate_cs

Contacts = namedtuple('Contacts', [
    'body', 'point_local',        # int (n,), (n, 2): the contacting point
    'plane_body', 'plane_point',  # int (n,), (n, 2): plane origin in its body's frame
    'plane_normal',               # (n, 2) unit normal in the plane body's frame, toward the point
    'k_n', 'c_n', 'k_t', 'c_t', 'mu',
])

Grips = namedtuple('Grips', ['body', 'point_local', 'anchor_body', 'anchor_local', 'k', 'c'])

Belt = namedtuple('Belt', [
    'body', 'point_local',  # int (n,), (n, 2): webbing path, first point is the D-ring
    'buckle_index',         # index of the buckle point (shoulder part before, lap part after)
    'stiffness_n',          # webbing stiffness EA per unit strain, N (T = EA * stretch / L0)
    'damping_ns_per_m',     # webbing damping on the stretch rate
    'comfort_n',            # retractor comfort tension
    'lock_accel_mps2',      # vehicle-sensitive lock threshold (deceleration magnitude)
])


@njit(error_model='numpy')
def contact_forces(contacts, tree, cs, omega, origin, origin_vel, anchors, dt, gen_force,
                   normal_out):
    """Apply every contact's force; update friction anchors; write normal forces (N)."""
    for i in range(contacts.body.size):
        b = contacts.body[i]
        pb = contacts.plane_body[i]
        px, pz, vx, vz = point_state(tree, cs, omega, origin, origin_vel, b,
                                     contacts.point_local[i, 0], contacts.point_local[i, 1])
        ox, oz, ovx, ovz = point_state(tree, cs, omega, origin, origin_vel, pb,
                                       contacts.plane_point[i, 0], contacts.plane_point[i, 1])
        if pb >= 0:
            nx, nz = rotate_cs(cs, pb, contacts.plane_normal[i, 0], contacts.plane_normal[i, 1])
            w = omega[pb]
        else:
            nx = contacts.plane_normal[i, 0]
            nz = contacts.plane_normal[i, 1]
            w = 0.0
        tx = nz
        tz = -nx
        gap = (px - ox) * nx + (pz - oz) * nz
        # Relative velocity of the point over the (possibly rotating) plane surface.
        rvx = vx - (ovx + w * (pz - oz))
        rvz = vz - (ovz - w * (px - ox))
        vn = rvx * nx + rvz * nz
        vt = rvx * tx + rvz * tz
        s = (px - ox) * tx + (pz - oz) * tz
        fn = 0.0
        ft = 0.0
        if gap < 0.0:
            fn = -contacts.k_n[i] * gap - contacts.c_n[i] * vn
            if fn < 0.0:
                fn = 0.0
            ft = -contacts.k_t[i] * (s - anchors[i]) - contacts.c_t[i] * vt
            cap = contacts.mu[i] * fn
            if abs(ft) > cap:
                ft = cap if ft > 0.0 else -cap
                # Slide: move the anchor so the spring alone carries the cap.
                anchors[i] = s + ft / contacts.k_t[i]
        else:
            anchors[i] = s
        fx = fn * nx + ft * tx
        fz = fn * nz + ft * tz
        add_point_force(tree, origin, b, px, pz, fx, fz, gen_force)
        add_point_force(tree, origin, pb, px, pz, -fx, -fz, gen_force)
        normal_out[i] = fn


@njit(error_model='numpy')
def grip_forces(grips, tree, cs, omega, origin, origin_vel, gen_force, force_out):
    """Point-to-point spring-dampers; write each grip's force magnitude (N)."""
    for i in range(grips.body.size):
        px, pz, vx, vz = point_state(tree, cs, omega, origin, origin_vel, grips.body[i],
                                     grips.point_local[i, 0], grips.point_local[i, 1])
        ax, az, avx, avz = point_state(tree, cs, omega, origin, origin_vel,
                                       grips.anchor_body[i], grips.anchor_local[i, 0],
                                       grips.anchor_local[i, 1])
        fx = -grips.k[i] * (px - ax) - grips.c[i] * (vx - avx)
        fz = -grips.k[i] * (pz - az) - grips.c[i] * (vz - avz)
        add_point_force(tree, origin, grips.body[i], px, pz, fx, fz, gen_force)
        add_point_force(tree, origin, grips.anchor_body[i], px, pz, -fx, -fz, gen_force)
        force_out[i] = np.sqrt(fx * fx + fz * fz)


@njit(error_model='numpy')
def belt_geometry(belt, tree, cs, omega, origin, origin_vel, pts, vel):
    """Webbing points and velocities; return (length m, length rate m/s)."""
    n = belt.body.size
    for i in range(n):
        px, pz, vx, vz = point_state(tree, cs, omega, origin, origin_vel, belt.body[i],
                                     belt.point_local[i, 0], belt.point_local[i, 1])
        pts[i, 0] = px
        pts[i, 1] = pz
        vel[i, 0] = vx
        vel[i, 1] = vz
    length = 0.0
    rate = 0.0
    for i in range(n - 1):
        dx = pts[i + 1, 0] - pts[i, 0]
        dz = pts[i + 1, 1] - pts[i, 1]
        seg = np.sqrt(dx * dx + dz * dz)
        length += seg
        rate += (dx * (vel[i + 1, 0] - vel[i, 0]) + dz * (vel[i + 1, 1] - vel[i, 1])) / seg
    return length, rate


@njit(error_model='numpy')
def retractor_update(belt, length, free_length0, spool, vehicle_accel_x, pretension_n):
    """
    Update the retractor state ``spool = [payout_m, locked]``; return the target tension.

    Unlocked, the spool pays webbing in and out to hold the target tension
    ``max(comfort, pre-tension command)``.  Locked (vehicle deceleration above
    the threshold; it stays locked for the event), it pays out nothing more, so
    only the webbing stretches, while the motorised pre-tensioner may still
    reel in to reach its command.
    """
    target = belt.comfort_n if belt.comfort_n > pretension_n else pretension_n
    hold = length - free_length0 - target * free_length0 / belt.stiffness_n
    if spool[1] == 0.0 and -vehicle_accel_x >= belt.lock_accel_mps2:
        spool[1] = 1.0
    if spool[1] == 0.0 or hold < spool[0]:
        spool[0] = hold
    return target


@njit(error_model='numpy')
def belt_forces(belt, tree, origin, pts, length, rate, free_length0, spool, target, gen_force):
    """Apply the common webbing tension at every via point; return tension (N)."""
    if spool[1] == 0.0:
        tension = target
    else:
        stretch = length - free_length0 - spool[0]
        tension = 0.0
        if stretch > 0.0:
            tension = belt.stiffness_n * stretch / free_length0 + belt.damping_ns_per_m * rate
            if tension < 0.0:
                tension = 0.0
    n = belt.body.size
    for i in range(n):
        fx = 0.0
        fz = 0.0
        for j in (i - 1, i + 1):
            if 0 <= j < n:
                dx = pts[j, 0] - pts[i, 0]
                dz = pts[j, 1] - pts[i, 1]
                seg = np.sqrt(dx * dx + dz * dz)
                fx += tension * dx / seg
                fz += tension * dz / seg
        add_point_force(tree, origin, belt.body[i], pts[i, 0], pts[i, 1], fx, fz, gen_force)
    return tension
