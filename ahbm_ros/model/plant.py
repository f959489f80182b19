"""
Occupant plant kernels: muscles + passive joints + restraints + multibody, stepped in time.

The plant (MODEL.md 5-6) takes, each control period, the controllers' requests
``u`` (7,), the vehicle's longitudinal acceleration and the pre-tension command,
and advances: recruitment and co-contraction (Table A2), activation dynamics
(Östh 2014, Eq. A13-A14) over the period, then the multibody in ``substeps``
RK4 steps with activations and vehicle inputs held
(zero-order hold).  Everything here is numba so the loop stays live-fast.
"""
from collections import namedtuple

import numpy as np

from ahbm_ros.model._jit import njit
from ahbm_ros.model.activation import activation_step
from ahbm_ros.model.angles import included_angle_rad, segment_angle_rad
from ahbm_ros.model.body import kinematics, mass_matrix_and_bias, rotate_cs, solve_spd
from ahbm_ros.model.muscle import hill_force_into
from ahbm_ros.model.recruitment import recruit
from ahbm_ros.model.restraints import (belt_forces, belt_geometry, contact_forces, grip_forces,
                                       retractor_update)

GRAVITY_MPS2 = 9.81

Joints = namedtuple('Joints', ['neutral', 'k_lin', 'k_cubic', 'damping', 'rom_lo', 'rom_hi',
                               'k_stop', 'preload'])  # (n_bodies,), entry 0 (base) unused
Muscles = namedtuple('Muscles', [
    'coord', 'torque_sign', 'moment_arm_m', 'length0_m',  # (14,) joint coordinate and geometry
    'f_max_n', 'l_opt_m', 'v_max_mps', 'c_sh', 'c_short', 'c_leng', 'c_mvl', 'c_pe', 'pe_max',
    'dmp_ns_per_m2', 'area_m2'])
Recruitment = namedtuple('Recruitment', ['flexor_scale', 'extensor_scale', 't_ne', 't_naa',
                                         't_nad'])
#: Landmark and angle definitions: body index and local point / axis.
Sensors = namedtuple('Sensors', [
    'landmark_body', 'landmark_local',      # (3,), (3, 2): head CG, T1, sternum
    'angle_body', 'angle_axis',             # (7,), (7, 2): segment axis of each controlled angle
    'elbow_parent',                         # (7,) upper-arm body for elbow angles, -1 otherwise
])
Occupant = namedtuple('Occupant', ['tree', 'joints', 'muscles', 'recruitment', 'contacts',
                                   'grips', 'belt', 'sensors', 'belt_free_length0_m',
                                   'substeps', 'fixed_base'])
#: Mutable plant state (arrays updated in place).
PlantState = namedtuple('PlantState', ['q', 'qd', 'anchors', 'spool', 'n_e', 'n_a', 'u_s'])

#: Diagnostics written by every dynamics evaluation, in this order.
N_DIAG_FIXED = 4  # belt tension, belt payout, retractor locked, belt target
STOP_MARGIN_RAD = 0.5  # beyond a stop by this much the plant has diverged
MAX_RATE = 100.0  # m/s or rad/s: far above any braking response, so a blow-up


@njit(error_model='numpy')
def muscle_forces(muscles, q, qd, n_a, gen_force, force_out):
    """Lumped Hill groups acting on their joints; write group forces (N)."""
    n = muscles.coord.size
    length = np.empty(n)
    velocity = np.empty(n)
    for i in range(n):
        c = muscles.coord[i]
        # Positive torque_sign shortens the group as its joint coordinate grows.
        length[i] = muscles.length0_m[i] - muscles.torque_sign[i] * muscles.moment_arm_m[i] * q[c]
        velocity[i] = -muscles.torque_sign[i] * muscles.moment_arm_m[i] * qd[c]
    hill_force_into(n_a, length, velocity, muscles.f_max_n, muscles.l_opt_m, muscles.v_max_mps,
                    muscles.c_sh, muscles.c_short, muscles.c_leng, muscles.c_mvl, muscles.c_pe,
                    muscles.pe_max, muscles.dmp_ns_per_m2, muscles.area_m2, force_out)
    for i in range(n):
        c = muscles.coord[i]
        gen_force[c] += muscles.torque_sign[i] * muscles.moment_arm_m[i] * force_out[i]


@njit(error_model='numpy')
def passive_joint_torques(joints, q, qd, gen_force):
    """Nonlinear rotational spring-dampers with range-of-motion stops (MODEL.md 6)."""
    for b in range(1, joints.neutral.size):
        c = 2 + b
        d = q[c] - joints.neutral[b]
        tau = (joints.preload[b] - joints.k_lin[b] * d - joints.k_cubic[b] * d * d * d
               - joints.damping[b] * qd[c])
        if d > joints.rom_hi[b]:
            e = d - joints.rom_hi[b]
            tau -= joints.k_stop[b] * e * e
        elif d < joints.rom_lo[b]:
            e = joints.rom_lo[b] - d
            tau += joints.k_stop[b] * e * e
        gen_force[c] += tau


@njit(error_model='numpy')
def dynamics(occ, q, qd, anchors, spool, n_a, accel_x, pretension_n, dt, qdd, diag):
    """
    Generalised accelerations at (q, qd); updates friction anchors and the retractor.

    ``diag`` receives: belt tension, payout, locked, target tension, then the
    contact normal forces, the grip forces and the 14 group forces.
    """
    tree = occ.tree
    n = tree.parent.size
    nq = n + 2
    _phi, omega, origin, origin_vel, origin_acc, cs = kinematics(tree, q, qd)
    mass = np.empty((nq, nq))
    bias = np.empty(nq)
    com = np.empty((n, 2))
    # Vehicle frame: gravity plus the inertial load -a_vehicle on every body.
    mass_matrix_and_bias(tree, cs, omega, origin, origin_acc, -accel_x, -GRAVITY_MPS2,
                         mass, bias, com)
    gen = np.zeros(nq)
    passive_joint_torques(occ.joints, q, qd, gen)
    nc = occ.contacts.body.size
    ng = occ.grips.body.size
    k = N_DIAG_FIXED
    muscle_forces(occ.muscles, q, qd, n_a, gen, diag[k + nc + ng:])
    contact_forces(occ.contacts, tree, cs, omega, origin, origin_vel, anchors, dt, gen,
                   diag[k:k + nc])
    grip_forces(occ.grips, tree, cs, omega, origin, origin_vel, gen, diag[k + nc:k + nc + ng])
    npts = occ.belt.body.size
    pts = np.empty((npts, 2))
    vel = np.empty((npts, 2))
    length, rate = belt_geometry(occ.belt, tree, cs, omega, origin, origin_vel, pts, vel)
    target = retractor_update(occ.belt, length, occ.belt_free_length0_m, spool, accel_x,
                              pretension_n)
    diag[0] = belt_forces(occ.belt, tree, origin, pts, length, rate, occ.belt_free_length0_m,
                          spool, target, gen)
    diag[1] = spool[0]
    diag[2] = spool[1]
    diag[3] = target
    acc = solve_spd(mass, gen - bias, 3 if occ.fixed_base else 0)
    for i in range(nq):
        qdd[i] = acc[i]


@njit(error_model='numpy')
def plant_step(occ, st, u, co_contraction, accel_x, pretension_n, period_s, diag, first):
    """
    Advance the plant one control period (MODEL.md 1, loop step 4).

    Recruitment and activation dynamics update once per period; the multibody
    then takes ``occ.substeps`` classical Runge-Kutta (RK4) steps with inputs
    held.  The hysteretic states (friction anchors, retractor spool) advance at
    each sub-step's first stage only; the other stages work on copies, so a
    trial stage never slips a contact or locks the belt.  ``first`` receives
    the diagnostics at the start of the period (the row of t_k).
    """
    rec = occ.recruitment
    recruit(u, rec.flexor_scale, rec.extensor_scale, co_contraction, st.u_s)
    activation_step(st.n_e, st.n_a, st.u_s, period_s, rec.t_ne, rec.t_naa, rec.t_nad)
    h = period_s / occ.substeps
    nq = st.q.size
    a1 = np.empty(nq)
    a2 = np.empty(nq)
    a3 = np.empty(nq)
    a4 = np.empty(nq)
    qs = np.empty(nq)
    vs = np.empty(nq)
    anchors = np.empty_like(st.anchors)
    spool = np.empty_like(st.spool)
    for j in range(occ.substeps):
        dynamics(occ, st.q, st.qd, st.anchors, st.spool, st.n_a, accel_x, pretension_n, h,
                 a1, diag)
        if j == 0:
            first[:] = diag
        for stage in range(3):
            anchors[:] = st.anchors
            spool[:] = st.spool
            if stage == 0:    # k2 at the midpoint, from k1
                for i in range(nq):
                    vs[i] = st.qd[i] + 0.5 * h * a1[i]
                    qs[i] = st.q[i] + 0.5 * h * st.qd[i]
                dynamics(occ, qs, vs, anchors, spool, st.n_a, accel_x, pretension_n, h, a2,
                         diag)
            elif stage == 1:  # k3 at the midpoint, from k2
                for i in range(nq):
                    qs[i] = st.q[i] + 0.5 * h * vs[i]
                    vs[i] = st.qd[i] + 0.5 * h * a2[i]
                dynamics(occ, qs, vs, anchors, spool, st.n_a, accel_x, pretension_n, h, a3,
                         diag)
            else:             # k4 at the end, from k3
                for i in range(nq):
                    qs[i] = st.q[i] + h * vs[i]
                    vs[i] = st.qd[i] + h * a3[i]
                dynamics(occ, qs, vs, anchors, spool, st.n_a, accel_x, pretension_n, h, a4,
                         diag)
        for i in range(nq):
            v2 = st.qd[i] + 0.5 * h * a1[i]
            v3 = st.qd[i] + 0.5 * h * a2[i]
            v4 = st.qd[i] + h * a3[i]
            st.q[i] += h / 6.0 * (st.qd[i] + 2.0 * v2 + 2.0 * v3 + v4)
            st.qd[i] += h / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@njit(error_model='numpy')
def observe(occ, st, angle_ref, landmarks, angles, rates):
    """
    Landmark positions (3, 2), controlled angles relative to ``angle_ref`` and rates (7,).

    Angles follow Östh 2014 Eq. A7 (segments: atan(u_x/u_z) of the segment axis)
    and Eq. A8 (elbows: angle between the humerus and forearm axes).  With a
    reference of NaN the raw angles are returned.
    """
    _phi, omega, origin, _vel, _acc, cs = kinematics(occ.tree, st.q, st.qd)
    sen = occ.sensors
    for i in range(sen.landmark_body.size):
        b = sen.landmark_body[i]
        rx, rz = rotate_cs(cs, b, sen.landmark_local[i, 0], sen.landmark_local[i, 1])
        landmarks[i, 0] = origin[b, 0] + rx
        landmarks[i, 1] = origin[b, 1] + rz
    for i in range(sen.angle_body.size):
        b = sen.angle_body[i]
        ux, uz = rotate_cs(cs, b, sen.angle_axis[i, 0], sen.angle_axis[i, 1])
        p = sen.elbow_parent[i]
        if p < 0:
            raw = segment_angle_rad(ux, uz)
            rates[i] = omega[b]
        else:
            ax, az = rotate_cs(cs, p, sen.angle_axis[i, 0], sen.angle_axis[i, 1])
            raw = included_angle_rad(ax, az, ux, uz)
            # Flexion rate; the forearm turns against its local pitch when it flexes.
            rates[i] = -(omega[b] - omega[p])
        if np.isnan(angle_ref[i]):
            angles[i] = raw
            continue
        d = raw - angle_ref[i]
        if p < 0:
            # atan is pi-periodic: wrap the difference into (-pi/2, pi/2].
            while d > 0.5 * np.pi:
                d -= np.pi
            while d <= -0.5 * np.pi:
                d += np.pi
        angles[i] = d


@njit(error_model='numpy')
def check_state(occ, st, stop_margin_rad):
    """
    Return 0 if the state is sane, else a fault code naming the quantity.

    1 + i: coordinate i (or its rate) is not finite; 200 + i: its rate is
    beyond ``MAX_RATE`` (an energy blow-up: no braking occupant moves so fast);
    100 + b: joint of body b is more than ``stop_margin_rad`` beyond its stop.
    """
    for i in range(st.q.size):
        if not (np.isfinite(st.q[i]) and np.isfinite(st.qd[i])):
            return 1 + i
        if abs(st.qd[i]) > MAX_RATE:
            return 200 + i
    j = occ.joints
    for b in range(1, j.neutral.size):
        d = st.q[2 + b] - j.neutral[b]
        if d > j.rom_hi[b] + stop_margin_rad or d < j.rom_lo[b] - stop_margin_rad:
            return 100 + b
    return 0


def describe_fault(code, coords):
    """Human-readable name of a :func:`check_state` fault code."""
    if code >= 200:
        return f'energy blow-up: rate of {coords[code - 200]} above {MAX_RATE:g} (m or rad)/s'
    if code >= 100:
        return f'joint {coords[2 + code - 100]} beyond its range-of-motion stop'
    return f'non-finite {coords[code - 1]}'


def n_diag(occ):
    """Length of the diagnostics vector written by :func:`dynamics`."""
    return N_DIAG_FIXED + occ.contacts.body.size + occ.grips.body.size + occ.muscles.coord.size


def copy_state(st):
    """Deep copy of a PlantState."""
    return PlantState(*(np.array(a, copy=True) for a in st))


def body_origins(occ, st):
    """Return the (n_bodies, 2) joint positions in the vehicle frame, m (stick figure)."""
    return kinematics(occ.tree, st.q, st.qd)[2]
