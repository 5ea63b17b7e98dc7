"""The compiled hot path: advance a batch of robots by one 1/60 s step, then sense.

Formulation (see ``voxel_model`` for the bodies): semi-implicit Euler over ``n_sub`` substeps.
Each substep (1) computes member positions and velocities from their rigid bodies, (2) applies
spring-damper forces, gravity and dyn4j's velocity damping explicitly, (3) resolves terrain
contacts and ropes with velocity-level impulses (speculative normal impulse, Coulomb friction
clamped by μ·j_n, Baumgarte push-out of penetrations; two Gauss-Seidel passes), (4) moves the
bodies. Springs are soft (ω ≈ 50-100 rad/s), so explicit forces are stable at h = 1/240 s; the
rigid parts (welds) are exact by construction and the stiff parts (contacts, ropes) are impulses,
which are unconditionally stable.

Layout: structure of arrays with the batch innermost (``px[body, robot]``), so the loops over
springs and bodies run over contiguous robots and LLVM vectorizes them (AVX). No fast-math: a
SIMD lane computes exactly what the scalar code does, and robots never interact, so a batch and
a lone robot give bit-identical trajectories. Body rotations are kept as (cos, sin) pairs and
advanced with a polynomial rotation, so the hot loop calls no trigonometric function. The
kernels :func:`advance` runs allocate nothing, so they are compiled without numba's reference
counting (:data:`vsr_sim_pkg.jit_cache.NO_REFCOUNTS`); :func:`sense` allocates nothing either
but keeps the counting, which measured faster for a batch (its loops vectorize differently).
The springs' and joints' loops over a batch (:func:`_explicit_springs_batch`,
:func:`_soft_joints_begin_batch`, :func:`_soft_joints_pass_batch`) are kernels of their own
whose array arguments are marked as not overlapping (:data:`vsr_sim_pkg.jit_cache.NO_ALIAS`), and
so is :func:`sense`: :func:`advance` passes them distinct rows of the state and of its scratch,
and so their loops over robots vectorize from 8 robots on instead of 24-32 (behind overlap
checks before), which a batch split over threads needs.

Sensor table layout per voxel (``SLOT_*``): area, touch, velocity x, velocity y, vision 0-4,
already soft-normalized to [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vsr_sim_pkg import jit_cache  # first: where the kernels are cached
from vsr_sim_pkg.arrays import aligned_zeros
from vsr_sim_pkg.numerics import tanh as _tanh

SLOT_AREA, SLOT_TOUCH, SLOT_VEL_X, SLOT_VEL_Y, SLOT_VISION = 0, 1, 2, 3, 4
N_SLOTS = 9
N_RAYS = 5

# Indices into the packed float64 parameter vector ``phys`` (one array keeps signatures short).
P_H, P_GRAVITY, P_LIN_DAMP, P_ANG_DAMP, P_MU, P_RESTITUTION, P_REST_THRESHOLD = 0, 1, 2, 3, 4, 5, 6
P_RADIUS, P_MARGIN, P_BAUMGARTE, P_MAX_PUSH, P_ROPE_MIN, P_K, P_C, P_VISION_RANGE = (
    7,
    8,
    9,
    10,
    11,
    12,
    13,
    14,
)
P_SIDE, P_MASS_HALF = 15, 16
# the spring model (SPRINGS_*) and the Gauss-Seidel passes per substep
P_SPRINGS, P_ITERATIONS = 17, 18
N_PHYS = 19
#: Explicit spring-damper forces, or dyn4j's soft distance joints solved among the impulses:
#: with each spring's own stiffness (soft), or with the stiffness dyn4j 3.3 gives a joint
#: between two corner squares at every step (dyn4j; :func:`_joint_geometry`).
SPRINGS_EXPLICIT, SPRINGS_SOFT, SPRINGS_DYN4J = 0.0, 1.0, 2.0
# Body state fields: state[S_*, body, robot] (one array keeps the kernels' signatures short).
S_PX, S_PY, S_VX, S_VY, S_OMEGA, S_COS, S_SIN = 0, 1, 2, 3, 4, 5, 6
N_STATE = 7
# A member closer than this (beyond its radius) gets a (speculative) contact in a substep.
CONTACT_MARGIN_M = 0.25
# Members farther than this above the terrain at the start of a 1/60 s step cannot reach it
# during the step (that would take > 18 m/s), so only the others are checked in the substeps.
STEP_MARGIN_M = 0.3
# Likewise two adjacent corner masses farther apart than rope_min + this cannot get closer than
# rope_min within one step (9 m/s relative speed); only the other ropes are checked. It is below
# the fully contracted rest length (1.44 m), so an actuated voxel does not make all its ropes
# candidates.
ROPE_SLACK_M = 0.15
# Gauss-Seidel passes over ropes and contacts per substep with explicit springs; with soft
# springs, dyn4j's default of 10 velocity iterations (Settings.velocityConstraintSolverIterations).
N_ITERATIONS = 2
N_ITERATIONS_SOFT = 10
#: Contacts one corner square can have in a substep: a disc has one; a box (the dyn4j springs'
#: model) its four corners against the terrain and up to two of the terrain's corners against
#: its faces.
BOX_CONTACTS = 6
#: Batches of this many robots or more run the per-spring, per-joint and per-window-slot loops
#: robot-innermost (the loop over robots vectorizes, four float64 lanes); smaller ones robot by
#: robot.
ROBOT_INNER_MIN = 4
#: Friction between two corner squares (the squares model's diagonal contacts): 10 each, mixed
#: as √(10·10).
SQUARES_FRICTION = 10.0


@njit(cache=True, error_model="numpy", inline="always")
def _unpack(state):
    """Views of the body state fields: position, velocity, angular velocity, rotation."""
    return (
        state[S_PX], state[S_PY], state[S_VX], state[S_VY], state[S_OMEGA],
        state[S_COS], state[S_SIN],
    )  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _locate(tx: np.ndarray, lo: int, hi: int, s: int, x: float) -> int:
    """Segment index j in [lo, hi - 1] with tx[j] <= x < tx[j + 1], walking from hint ``s``."""
    while s > lo and x < tx[s]:
        s -= 1
    while s < hi - 1 and x >= tx[s + 1]:
        s += 1
    return s


@njit(cache=True, error_model="numpy", inline="always")
def _window(tx, ty, lo, hi, s, x, reach):
    """Segments j0..j1 that overlap [x - reach, x + reach] and the highest point among them."""
    j0 = s
    while j0 > lo and tx[j0] > x - reach:
        j0 -= 1
    j1 = s
    while j1 < hi - 1 and tx[j1 + 1] < x + reach:
        j1 += 1
    top = ty[j0]
    for j in range(j0 + 1, j1 + 2):
        top = max(top, ty[j])
    return j0, j1, top


@njit(cache=True, error_model="numpy", inline="always")
def _terrain_contact(tx, ty, lo, hi, s, px, py, radius, margin):
    """(gap φ, normal x, normal y) of a disc of ``radius`` at (px, py) against the terrain.

    ``s`` is the segment under px. φ < 0 is penetration; φ = inf means "certainly no contact".
    """
    reach = radius + margin
    j0, j1, top = _window(tx, ty, lo, hi, s, px, reach)
    if py - reach > top:
        return math.inf, 0.0, 1.0
    best = math.inf
    qx = px
    qy = py
    for j in range(j0, j1 + 1):
        ax = tx[j]
        ay = ty[j]
        ex = tx[j + 1] - ax
        ey = ty[j + 1] - ay
        u = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
        u = min(1.0, max(0.0, u))
        cx = ax + u * ex
        cy = ay + u * ey
        d2 = (px - cx) * (px - cx) + (py - cy) * (py - cy)
        if d2 < best:
            best = d2
            qx = cx
            qy = cy
    d = math.sqrt(best)
    ex = tx[s + 1] - tx[s]
    ey = ty[s + 1] - ty[s]
    above = ex * (py - ty[s]) - ey * (px - tx[s]) >= 0.0
    if d < 1e-12:
        norm = math.sqrt(ex * ex + ey * ey)
        return -radius, -ey / norm, ex / norm
    if above:
        return d - radius, (px - qx) / d, (py - qy) / d
    return -d - radius, (qx - px) / d, (qy - py) / d


@njit(cache=True, error_model="numpy", inline="always")
def _add_contact(w_cont_i, w_cont, n_c, m, b, i, qx, qy, phi, nx, ny, inv_mass, inv_inertia,
                 v0x, v0y, om0, h, beta, max_push, e_thr, e_rest):  # fmt: skip
    """Append robot ``b``'s contact of member ``m`` (body ``i``) at lever (qx, qy) from the
    body's centre, gap ``phi`` (< 0: penetration) along the normal (nx, ny) pointing from the
    terrain into the body: its velocity target (close a gap within the substep; push out a
    penetration with Baumgarte's factor, at most ``max_push``; bounce an impact), its lever
    arms and effective masses, its impulses zeroed. Returns the new count."""
    vn0 = (v0x[i, b] - om0[i, b] * qy) * nx + (v0y[i, b] + om0[i, b] * qx) * ny
    if phi > 0.0:
        target = -phi / h
    else:
        target = min(beta * (-phi) / h, max_push)
        if vn0 < -e_thr:  # an impact: bounce back a fraction of its approach speed
            target = max(target, -e_rest * vn0)
    rn = qx * ny - qy * nx
    rt = qx * nx + qy * ny  # lever arm across the tangent t = (-ny, nx)
    w_cont_i[CI_MEMBER, n_c] = m
    w_cont_i[CI_ROBOT, n_c] = b
    w_cont_i[CI_BODY, n_c] = i
    w_cont[CF_NX, n_c] = nx
    w_cont[CF_NY, n_c] = ny
    w_cont[CF_QX, n_c] = qx
    w_cont[CF_QY, n_c] = qy
    w_cont[CF_RN, n_c] = rn
    w_cont[CF_RT, n_c] = rt
    w_cont[CF_KN, n_c] = 1.0 / (inv_mass[i] + rn * rn * inv_inertia[i])
    w_cont[CF_KT, n_c] = 1.0 / (inv_mass[i] + rt * rt * inv_inertia[i])
    w_cont[CF_TARGET, n_c] = target
    w_cont[CF_JN, n_c] = 0.0
    w_cont[CF_JT, n_c] = 0.0
    return n_c + 1


@njit(cache=True, error_model="numpy", inline="always")
def _box_contacts(tx, ty, lo, hi, sm, m, b, i, mx, my, lx0, ly0, c, sn, half, margin, w_cont_i,
                  w_cont, n_c, inv_mass, inv_inertia, v0x, v0y, om0, h, beta, max_push, e_thr,
                  e_rest):  # fmt: skip
    """Member ``m``'s square (centre (mx, my), lever (lx0, ly0) from its body's centre, turned
    by (c, sn), half-side ``half``) against the terrain, as dyn4j's polygons meet: each of its
    four corners against the polyline (a point: gap and normal as a disc of radius 0), then
    each convex corner of the terrain (a step's edge, a bump's top) that lies within
    ``margin`` of one of its faces, along that face's normal; at most two of those."""
    for corner in range(4):
        sx = half if corner == 1 or corner == 2 else -half
        sy = half if corner >= 2 else -half
        ox = c * sx - sn * sy
        oy = sn * sx + c * sy
        s = _locate(tx, lo, hi, sm, mx + ox)
        phi, nx, ny = _terrain_contact(tx, ty, lo, hi, s, mx + ox, my + oy, 0.0, margin)
        if phi < margin:
            n_c = _add_contact(w_cont_i, w_cont, n_c, m, b, i, lx0 + ox, ly0 + oy, phi, nx, ny,
                               inv_mass, inv_inertia, v0x, v0y, om0, h, beta, max_push, e_thr,
                               e_rest)  # fmt: skip
    j0, j1, _top = _window(tx, ty, lo, hi, sm, mx, half * math.sqrt(2.0) + margin)
    found = 0
    for v in range(max(j0, lo + 1), min(j1 + 1, hi - 1) + 1):
        e1x = tx[v] - tx[v - 1]
        e1y = ty[v] - ty[v - 1]
        e2x = tx[v + 1] - tx[v]
        e2y = ty[v + 1] - ty[v]
        if e1x * e2y - e1y * e2x >= 0.0 or found == BOX_CONTACTS - 4:
            continue  # a concave or straight vertex: the corners meet its segments
        dx = tx[v] - mx
        dy = ty[v] - my
        ux = c * dx + sn * dy  # in the square's frame
        uy = c * dy - sn * dx
        gap_x = abs(ux) - half  # > 0: outside the faces normal to x
        gap_y = abs(uy) - half
        if min(gap_x, gap_y) >= 0.0 or max(gap_x, gap_y) >= margin:
            continue  # beside a corner (the corners' contacts) or too far from every face
        if gap_x >= gap_y:  # the face the vertex is nearest to, or least deep behind
            fx = c if ux > 0.0 else -c
            fy = sn if ux > 0.0 else -sn
            phi = gap_x
        else:
            fx = -sn if uy > 0.0 else sn
            fy = c if uy > 0.0 else -c
            phi = gap_y
        n_c = _add_contact(w_cont_i, w_cont, n_c, m, b, i, lx0 + dx, ly0 + dy, phi, -fx, -fy,
                           inv_mass, inv_inertia, v0x, v0y, om0, h, beta, max_push, e_thr,
                           e_rest)  # fmt: skip
        found += 1
    return n_c


@njit(cache=True, error_model="numpy", inline="always")
def _raycast(tx, ty, lo, hi, s, ox, oy, dx, dy, dmax):
    """Distance along the unit ray (o, d) to the terrain, or ``dmax`` when nothing is hit."""
    ex_ = ox + dx * dmax
    xmin = min(ox, ex_)
    xmax = max(ox, ex_)
    j = s
    while j > lo and tx[j] > xmin:
        j -= 1
    best = dmax
    while j <= hi - 1 and tx[j] <= xmax:
        ax = tx[j]
        ay = ty[j]
        sx = tx[j + 1] - ax
        sy = ty[j + 1] - ay
        den = dx * sy - dy * sx
        if den != 0.0:
            wx = ax - ox
            wy = ay - oy
            t = (wx * sy - wy * sx) / den
            u = (wx * dy - wy * dx) / den
            if 0.0 <= u <= 1.0 and 0.0 <= t < best:
                best = t
        j += 1
    return best


@njit(cache=True, error_model="numpy", inline="always")
def _spring_force(ca, sa, cb, sb, wa, wb, dpx, dpy, dvx0, dvy0, oax, oay, obx, oby, rest, k, c):
    """Force on body a (x, y) and the torques on a and b of one spring-damper between anchors.

    (ca, sa), (cb, sb): the bodies' rotations; dp, dv0: position and velocity of b's centre
    relative to a's; o*: the anchors in the bodies' frames. The force on b is the opposite.
    """
    rax = ca * oax - sa * oay
    ray = sa * oax + ca * oay
    rbx = cb * obx - sb * oby
    rby = sb * obx + cb * oby
    dx = dpx + rbx - rax
    dy = dpy + rby - ray
    length = math.sqrt(dx * dx + dy * dy)
    inv = 1.0 / length
    nx = dx * inv
    ny = dy * inv
    dvx = dvx0 - wb * rby + wa * ray
    dvy = dvy0 + wb * rbx - wa * rax
    f = k * (length - rest) + c * (dvx * nx + dvy * ny)
    return f * nx, f * ny, rax * (f * ny) - ray * (f * nx), rbx * (f * ny) - rby * (f * nx)


@njit(cache=True, error_model="numpy", inline="always")
def _spring_force_at(px, py, vx, vy, om, rc, rs, ia, ib, b, oax, oay, obx, oby, rest, k, c):
    """:func:`_spring_force` of robot ``b``'s spring from body ``ia`` to body ``ib``."""
    return _spring_force(
        rc[ia, b], rs[ia, b], rc[ib, b], rs[ib, b], om[ia, b], om[ib, b],
        px[ib, b] - px[ia, b], py[ib, b] - py[ia, b], vx[ib, b] - vx[ia, b], vy[ib, b] - vy[ia, b],
        oax, oay, obx, oby, rest, k, c,
    )  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _pair_force_at(px, py, vx, vy, om, rc, rs, ia, ib, b, o1, o2, rest, k, c):
    """The summed forces and torques of a side's two springs (anchors ``o1``, ``o2``: (ax, ay,
    bx, by)), which share their bodies and rest length, for robot ``b``."""
    f1x, f1y, t1a, t1b = _spring_force_at(
        px, py, vx, vy, om, rc, rs, ia, ib, b, o1[0], o1[1], o1[2], o1[3], rest, k, c
    )
    f2x, f2y, t2a, t2b = _spring_force_at(
        px, py, vx, vy, om, rc, rs, ia, ib, b, o2[0], o2[1], o2[2], o2[3], rest, k, c
    )
    return f1x + f2x, f1y + f2y, t1a + t2a, t1b + t2b


@njit(cache=True, error_model="numpy", inline="always")
def _anchors(s, spring_off_a, spring_off_b):
    """Spring ``s``'s anchors in its bodies' frames, (ax, ay, bx, by)."""
    return spring_off_a[s, 0], spring_off_a[s, 1], spring_off_b[s, 0], spring_off_b[s, 1]


@njit(cache=True, error_model="numpy", inline="always")
def _square_offsets(s, spring_off_a, spring_off_b):
    """Spring ``s``'s anchors' offsets from their corner squares' centres, (ax, ay, bx, by), in
    the bodies' frames (the dyn4j springs' lever arms: :func:`_joint_geometry`)."""
    return spring_off_a[s, 2], spring_off_a[s, 3], spring_off_b[s, 2], spring_off_b[s, 3]


@njit(cache=True, error_model="numpy", inline="always")
def _add_force(fx, fy, tq, ia, ib, b, gx, gy, ta, tb):
    """Robot ``b``'s spring force on body ``ia`` (and its opposite on ``ib``), with the torques."""
    fx[ia, b] += gx
    fy[ia, b] += gy
    tq[ia, b] += ta
    fx[ib, b] -= gx
    fy[ib, b] -= gy
    tq[ib, b] -= tb


@njit(cache=True, error_model="numpy", inline="always")
def _explicit_springs(
    px, py, vx, vy, om, rc, rs, fx, fy, tq, rest, spring_body_a, spring_off_a, spring_body_b,
    spring_off_b, spring_k, spring_c, n_paired, buf_fx, buf_fy, buf_ta, buf_tb,
):  # fmt: skip
    """Add every explicit spring-damper's forces and torques to ``fx``, ``fy``, ``tq``.

    The side springs go two at a time (a pair shares its bodies and rest length), then the
    others one by one; each robot's body receives its springs' contributions in spring order.
    A batch of at least :data:`ROBOT_INNER_MIN` robots runs robot-innermost, so that the loop
    over robots vectorizes (through the force buffers ``buf_*[robot]``); fewer robots run
    robot by robot, where that loop's set-up per spring would cost more than the forces (one
    robot's springs 2.6× faster). The arithmetic and the order are the same, so are the bits.
    The batch runs in :func:`_explicit_springs_batch`.
    """
    n_batch = px.shape[1]
    n_spr = spring_body_a.shape[0]
    if n_batch < ROBOT_INNER_MIN:
        for b in range(n_batch):
            for q in range(n_paired // 2):
                s = 2 * q
                ia, ib, oax, oay, obx, oby, k, c = _spring_row(
                    s, spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_k, spring_c
                )
                gx, gy, ta, tb = _pair_force_at(
                    px, py, vx, vy, om, rc, rs, ia, ib, b, (oax, oay, obx, oby),
                    _anchors(s + 1, spring_off_a, spring_off_b), rest[s, b], k, c,
                )  # fmt: skip
                _add_force(fx, fy, tq, ia, ib, b, gx, gy, ta, tb)
            for s in range(n_paired, n_spr):
                ia, ib, oax, oay, obx, oby, k, c = _spring_row(
                    s, spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_k, spring_c
                )
                gx, gy, ta, tb = _spring_force_at(
                    px, py, vx, vy, om, rc, rs, ia, ib, b, oax, oay, obx, oby, rest[s, b], k, c
                )
                _add_force(fx, fy, tq, ia, ib, b, gx, gy, ta, tb)
        return
    _explicit_springs_batch(
        px, py, vx, vy, om, rc, rs, fx, fy, tq, rest, spring_body_a, spring_off_a, spring_body_b,
        spring_off_b, spring_k, spring_c, n_paired, buf_fx, buf_fy, buf_ta, buf_tb,
    )  # fmt: skip


@njit(cache=True, error_model="numpy", **jit_cache.NO_ALIAS, **jit_cache.NO_REFCOUNTS)
def _explicit_springs_batch(
    px, py, vx, vy, om, rc, rs, fx, fy, tq, rest, spring_body_a, spring_off_a, spring_body_b,
    spring_off_b, spring_k, spring_c, n_paired, buf_fx, buf_fy, buf_ta, buf_tb,
):  # fmt: skip
    """:func:`_explicit_springs` for a batch, robot-innermost: a kernel of its own whose arrays
    must not overlap (:data:`~vsr_sim_pkg.jit_cache.NO_ALIAS`), so that its loops over robots
    vectorize from 8 robots on; fewer robots stay inlined (one robot's step was 1.14x
    slower through the call)."""
    n_batch = px.shape[1]
    n_spr = spring_body_a.shape[0]
    for q in range(n_paired // 2):
        s = 2 * q
        ia, ib, oax, oay, obx, oby, k, c = _spring_row(
            s, spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_k, spring_c
        )
        o1 = (oax, oay, obx, oby)
        o2 = _anchors(s + 1, spring_off_a, spring_off_b)
        for b in range(n_batch):
            buf_fx[b], buf_fy[b], buf_ta[b], buf_tb[b] = _pair_force_at(
                px, py, vx, vy, om, rc, rs, ia, ib, b, o1, o2, rest[s, b], k, c
            )
        _accumulate(fx, fy, tq, ia, ib, buf_fx, buf_fy, buf_ta, buf_tb)
    for s in range(n_paired, n_spr):
        ia, ib, oax, oay, obx, oby, k, c = _spring_row(
            s, spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_k, spring_c
        )
        for b in range(n_batch):
            buf_fx[b], buf_fy[b], buf_ta[b], buf_tb[b] = _spring_force_at(
                px, py, vx, vy, om, rc, rs, ia, ib, b, oax, oay, obx, oby, rest[s, b], k, c
            )
        _accumulate(fx, fy, tq, ia, ib, buf_fx, buf_fy, buf_ta, buf_tb)


@njit(cache=True, error_model="numpy", inline="always")
def _accumulate(fx, fy, tq, ia, ib, buf_fx, buf_fy, buf_ta, buf_tb):
    """Add a spring's force buffers to body a and subtract them from body b (two clean loops)."""
    for b in range(buf_fx.shape[0]):
        fx[ia, b] += buf_fx[b]
        fy[ia, b] += buf_fy[b]
        tq[ia, b] += buf_ta[b]
    for b in range(buf_fx.shape[0]):
        fx[ib, b] -= buf_fx[b]
        fy[ib, b] -= buf_fy[b]
        tq[ib, b] -= buf_tb[b]


@njit(cache=True, error_model="numpy", inline="always")
def _spring_row(s, spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_k, spring_c):
    """Spring ``s``'s bodies, anchors in their frames (:func:`_anchors`), stiffness, damping."""
    oax, oay, obx, oby = _anchors(s, spring_off_a, spring_off_b)
    return spring_body_a[s], spring_body_b[s], oax, oay, obx, oby, spring_k[s], spring_c[s]


@njit(cache=True, error_model="numpy", inline="always")
def _push_body(vx, vy, om, i, b, j, im, ii, nx, ny, cr):
    """Robot ``b``'s body ``i`` takes the impulse ``j`` along (nx, ny), with lever ``cr`` = r×n."""
    vx[i, b] += nx * j * im
    vy[i, b] += ny * j * im
    om[i, b] += cr * j * ii


@njit(cache=True, error_model="numpy", inline="always")
def _apply_joint_impulse(vx, vy, om, i, sign, im, ii, j_nx, j_ny, j_cr, sp, lam):
    """Body ``i`` takes ``sign``·λ along each robot's joint direction (and its torque).

    One body per loop, so the loop over robots reads and writes one row of each array and
    vectorizes; the two bodies of a joint are updated in two such loops.
    """
    for b in range(lam.shape[0]):
        _push_body(vx, vy, om, i, b, sign * lam[b], im, ii, j_nx[sp, b], j_ny[sp, b], j_cr[sp, b])


@njit(cache=True, error_model="numpy", inline="always")
def _joint_geometry(px, py, rc, rs, ia, ib, b, sp, anchors, squares, rest, h, k, c, lever,
                    ima, iia, imb, iib, j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias,
                    j_mass):  # fmt: skip
    """Robot ``b``'s joint ``sp`` for the substep: direction, r×n, γ, bias and soft mass.

    ``lever`` > 0 (the dyn4j springs): k and c are scaled as dyn4j 3.3's ``DistanceJoint``
    scales them, by the joint's effective mass 1/(J M⁻¹ Jᵀ) between its two corner squares at
    this step over the nominal m/2 of translation: 1/(1 + lever·((r_a×n)² + (r_b×n)²)), with
    r the anchor's offset from its square's centre (``squares``: a's and b's, in the bodies'
    frames; ``anchors``: the anchors in the bodies' frames) and lever = m/(2I) = 3/s² for a
    square of side s. A joint between square centres keeps k; one at the squares' corners is
    softer, and more so as the squares turn. The anchors come as scalars, read once per joint
    outside the loop over robots, as before the dyn4j springs (the soft springs' loop is meant
    to stay what it was; alternated benchmarks could not tell it from 3ea0e3b's:
    docs/performance.md).
    """
    oax, oay, obx, oby = anchors
    rax = rc[ia, b] * oax - rs[ia, b] * oay
    ray = rs[ia, b] * oax + rc[ia, b] * oay
    rbx = rc[ib, b] * obx - rs[ib, b] * oby
    rby = rs[ib, b] * obx + rc[ib, b] * oby
    dx = px[ib, b] + rbx - px[ia, b] - rax
    dy = py[ib, b] + rby - py[ia, b] - ray
    length = math.sqrt(dx * dx + dy * dy)
    nx = dx / length
    ny = dy / length
    can = rax * ny - ray * nx
    cbn = rbx * ny - rby * nx
    if lever > 0.0:
        qax, qay, qbx, qby = squares
        sax = rc[ia, b] * qax - rs[ia, b] * qay
        say = rs[ia, b] * qax + rc[ia, b] * qay
        sbx = rc[ib, b] * qbx - rs[ib, b] * qby
        sby = rs[ib, b] * qbx + rc[ib, b] * qby
        ca = sax * ny - say * nx
        cb = sbx * ny - sby * nx
        scale = 1.0 / (1.0 + lever * (ca * ca + cb * cb))
        k = k * scale
        c = c * scale
    gamma = 1.0 / (h * (c + h * k))
    j_nx[sp, b] = nx
    j_ny[sp, b] = ny
    j_can[sp, b] = can
    j_cbn[sp, b] = cbn
    j_gamma[sp, b] = gamma
    j_bias[sp, b] = (length - rest[sp, b]) * h * k * gamma
    j_mass[sp, b] = 1.0 / (ima + iia * can * can + imb + iib * cbn * cbn + gamma)


@njit(cache=True, error_model="numpy", inline="always")
def _soft_joints_begin(
    px, py, vx, vy, om, rc, rs, inv_mass, inv_inertia, spring_body_a, spring_off_a, spring_body_b,
    spring_off_b, spring_k, spring_c, rest, h, lever, impulse,
    j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam,
):  # fmt: skip
    """Each soft joint's geometry for the substep, and its warm start.

    As dyn4j's ``DistanceJoint.initializeConstraints`` with a frequency: the direction n from
    anchor a to anchor b, the lever arms' cross products r×n, the constraint-force mixing
    γ = 1/(h(c + hk)), the bias (length − rest)·h·k·γ and the soft effective mass
    1/(J M⁻¹ Jᵀ + γ); then the accumulated impulse of the last substep is applied again. k and c
    are the springs' own (as the explicit forces use), so the statics are the same in both
    models; or, with ``lever`` > 0, dyn4j's, from the joint's effective mass at this step
    (:func:`_joint_geometry`). Robot-innermost for a batch, robot by robot below
    :data:`ROBOT_INNER_MIN` (as :func:`_explicit_springs`; each robot sees its joints in the
    same order either way); the batch in :func:`_soft_joints_begin_batch`.
    """
    n_batch = px.shape[1]
    if n_batch < ROBOT_INNER_MIN:
        for b in range(n_batch):
            for sp in range(spring_k.shape[0]):
                ia = spring_body_a[sp]
                ib = spring_body_b[sp]
                ima = inv_mass[ia]
                iia = inv_inertia[ia]
                imb = inv_mass[ib]
                iib = inv_inertia[ib]
                _joint_geometry(px, py, rc, rs, ia, ib, b, sp,
                                _anchors(sp, spring_off_a, spring_off_b),
                                _square_offsets(sp, spring_off_a, spring_off_b), rest, h,
                                spring_k[sp], spring_c[sp], lever, ima, iia, imb, iib, j_nx,
                                j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass)  # fmt: skip
                j = impulse[sp, b]
                _push_body(vx, vy, om, ia, b, -j, ima, iia, j_nx[sp, b], j_ny[sp, b],
                           j_can[sp, b])  # fmt: skip
                _push_body(vx, vy, om, ib, b, j, imb, iib, j_nx[sp, b], j_ny[sp, b],
                           j_cbn[sp, b])  # fmt: skip
        return
    _soft_joints_begin_batch(
        px, py, vx, vy, om, rc, rs, inv_mass, inv_inertia, spring_body_a, spring_off_a,
        spring_body_b, spring_off_b, spring_k, spring_c, rest, h, lever, impulse,
        j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam,
    )  # fmt: skip


@njit(cache=True, error_model="numpy", **jit_cache.NO_ALIAS, **jit_cache.NO_REFCOUNTS)
def _soft_joints_begin_batch(
    px, py, vx, vy, om, rc, rs, inv_mass, inv_inertia, spring_body_a, spring_off_a, spring_body_b,
    spring_off_b, spring_k, spring_c, rest, h, lever, impulse,
    j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam,
):  # fmt: skip
    """:func:`_soft_joints_begin` for a batch, robot-innermost: a kernel of its own, as
    :func:`_explicit_springs_batch` (its arrays must not overlap)."""
    n_batch = px.shape[1]
    for sp in range(spring_k.shape[0]):
        ia = spring_body_a[sp]
        ib = spring_body_b[sp]
        k = spring_k[sp]
        c = spring_c[sp]
        ima = inv_mass[ia]
        iia = inv_inertia[ia]
        imb = inv_mass[ib]
        iib = inv_inertia[ib]
        anchors = _anchors(sp, spring_off_a, spring_off_b)
        squares = _square_offsets(sp, spring_off_a, spring_off_b)
        if lever > 0.0:
            for b in range(n_batch):
                _joint_geometry(
                    px, py, rc, rs, ia, ib, b, sp, anchors, squares, rest, h, k, c, lever,
                    ima, iia, imb, iib, j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass,
                )  # fmt: skip
                lam[b] = impulse[sp, b]
        else:  # a literal 0: the scaling compiles out, γ is loop-invariant (_soft_joints_pass)
            for b in range(n_batch):
                _joint_geometry(
                    px, py, rc, rs, ia, ib, b, sp, anchors, squares, rest, h, k, c, 0.0,
                    ima, iia, imb, iib, j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass,
                )  # fmt: skip
                lam[b] = impulse[sp, b]
        _apply_joint_impulse(vx, vy, om, ia, -1.0, ima, iia, j_nx, j_ny, j_can, sp, lam)
        _apply_joint_impulse(vx, vy, om, ib, 1.0, imb, iib, j_nx, j_ny, j_cbn, sp, lam)


@njit(cache=True, error_model="numpy", inline="always")
def _joint_lambda(vx, vy, om, ia, ib, b, sp, gamma, impulse, j_nx, j_ny, j_can, j_cbn, j_bias,
                  j_mass):  # fmt: skip
    """Robot ``b``'s impulse increment λ for joint ``sp`` in this pass."""
    jv = (vx[ib, b] - vx[ia, b]) * j_nx[sp, b] + (vy[ib, b] - vy[ia, b]) * j_ny[sp, b]
    jv += om[ib, b] * j_cbn[sp, b] - om[ia, b] * j_can[sp, b]
    return -j_mass[sp, b] * (jv + j_bias[sp, b] + gamma * impulse[sp, b])


@njit(cache=True, error_model="numpy", inline="always")
def _soft_joint_impulse(vx, vy, om, inv_mass, inv_inertia, spring_body_a, spring_body_b, impulse,
                        j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, sp, b):  # fmt: skip
    """Robot ``b``'s soft joint ``sp`` in one Gauss-Seidel pass (see :func:`_soft_joints_pass`)."""
    ia = spring_body_a[sp]
    ib = spring_body_b[sp]
    j = _joint_lambda(vx, vy, om, ia, ib, b, sp, j_gamma[sp, b], impulse, j_nx, j_ny, j_can, j_cbn,
                      j_bias, j_mass)  # fmt: skip
    impulse[sp, b] += j
    _push_body(vx, vy, om, ia, b, -j, inv_mass[ia], inv_inertia[ia], j_nx[sp, b], j_ny[sp, b],
               j_can[sp, b])  # fmt: skip
    _push_body(vx, vy, om, ib, b, j, inv_mass[ib], inv_inertia[ib], j_nx[sp, b], j_ny[sp, b],
               j_cbn[sp, b])  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _soft_joints_pass(
    vx, vy, om, inv_mass, inv_inertia, spring_body_a, spring_body_b, impulse,
    j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam, lever,
):  # fmt: skip
    """One Gauss-Seidel pass over the soft joints (dyn4j's ``solveVelocityConstraints``):
    λ = −m_soft·(J v + bias + γ·Σλ), accumulated into ``impulse``, with
    J v = (v_b − v_a)·n + ω_b (r_b×n) − ω_a (r_a×n). Robot by robot below
    :data:`ROBOT_INNER_MIN` robots (the pass runs ten times a substep: there the loop set-up
    per joint was most of one robot's time). γ is each robot's with ``lever`` > 0 (the dyn4j
    springs), else the joint's own, the same for every robot: read once per joint. The soft
    springs keep a loop of their own with γ hoisted (and :func:`_soft_joints_begin` one with a
    literal 0 for ``lever``): one loop for both models, each robot's γ read and ``lever``
    tested per robot, made :func:`advance` of 48 soft-spring robots 1.11× slower and of 8
    robots 1.5× (in-process A/B of advance alone, 9 alternated rounds of 600 steps, twice
    each; the same bits). The batch runs in :func:`_soft_joints_pass_batch`."""
    n_batch = vx.shape[1]
    n_joints = spring_body_a.shape[0]
    if n_batch < ROBOT_INNER_MIN:
        for b in range(n_batch):
            for sp in range(n_joints):
                _soft_joint_impulse(vx, vy, om, inv_mass, inv_inertia, spring_body_a,
                                    spring_body_b, impulse, j_nx, j_ny, j_can, j_cbn, j_gamma,
                                    j_bias, j_mass, sp, b)  # fmt: skip
        return
    _soft_joints_pass_batch(
        vx, vy, om, inv_mass, inv_inertia, spring_body_a, spring_body_b, impulse,
        j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam, lever,
    )  # fmt: skip


@njit(cache=True, error_model="numpy", **jit_cache.NO_ALIAS, **jit_cache.NO_REFCOUNTS)
def _soft_joints_pass_batch(
    vx, vy, om, inv_mass, inv_inertia, spring_body_a, spring_body_b, impulse,
    j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam, lever,
):  # fmt: skip
    """:func:`_soft_joints_pass` for a batch, robot-innermost: a kernel of its own, as
    :func:`_explicit_springs_batch` (its arrays must not overlap)."""
    n_batch = vx.shape[1]
    n_joints = spring_body_a.shape[0]
    for sp in range(n_joints):
        ia = spring_body_a[sp]
        ib = spring_body_b[sp]
        if lever > 0.0:
            for b in range(n_batch):
                lam[b] = _joint_lambda(vx, vy, om, ia, ib, b, sp, j_gamma[sp, b], impulse, j_nx,
                                       j_ny, j_can, j_cbn, j_bias, j_mass)  # fmt: skip
                impulse[sp, b] += lam[b]
        else:
            gamma = j_gamma[sp, 0]
            for b in range(n_batch):
                lam[b] = _joint_lambda(vx, vy, om, ia, ib, b, sp, gamma, impulse, j_nx, j_ny,
                                       j_can, j_cbn, j_bias, j_mass)  # fmt: skip
                impulse[sp, b] += lam[b]
        _apply_joint_impulse(
            vx, vy, om, ia, -1.0, inv_mass[ia], inv_inertia[ia], j_nx, j_ny, j_can, sp, lam
        )
        _apply_joint_impulse(
            vx, vy, om, ib, 1.0, inv_mass[ib], inv_inertia[ib], j_nx, j_ny, j_cbn, sp, lam
        )


# Rows of advance_work()'s scratch that advance and its solver passes index directly: the contact
# candidates' and contacts' integer rows (w_cont_i) and float rows (w_cont), the rope candidates'
# and taut ropes' (w_rope_i, w_rope), the members' lever arms (w_mem), the squares model's welds
# for the substep (w_weld). Whole arrays, not row views: chosen while advance still counted
# references (a view cost a count where it was made and one where it died, ~215 a step, ~6 ns
# each); compiled without counting (jit_cache.NO_REFCOUNTS) neither costs a count, and the named
# rows stay the clearer layout.
CI_CAND_M, CI_CAND_B, CI_MEMBER, CI_ROBOT, CI_BODY = range(5)
CF_QX, CF_QY, CF_RN, CF_RT, CF_KN, CF_KT, CF_NX, CF_NY, CF_TARGET, CF_JN, CF_JT = range(11)
RI_CAND, RI_CAND_ROBOT, RI_A, RI_B, RI_ROBOT, RI_SLOT = range(6)
RF_NX, RF_NY, RF_K, RF_TARGET = 0, 1, 2, 3
M_RX, M_RY = 2, 3
WW_RX, WW_RY, WW_BX, WW_BY, WW_BW = range(5)
WW_C11, WW_C12, WW_C13, WW_C22, WW_C23, WW_C33, WW_DET = range(5, 12)


@njit(cache=True, error_model="numpy", inline="always")
def _rope_impulses(state, inv_mass, inv_inertia, member_body, w_mem, q0, q1, w_rope_i, w_rope):
    """Taut ropes ``q0``..``q1 - 1`` (of :func:`advance`'s list), one after the other, in one
    pass: each only pushes its two members apart, to its target speed."""
    for q in range(q0, q1):
        ma = w_rope_i[RI_A, q]
        mb = w_rope_i[RI_B, q]
        b = w_rope_i[RI_ROBOT, q]
        ia = member_body[ma]
        ib = member_body[mb]
        nx = w_rope[RF_NX, q]
        ny = w_rope[RF_NY, q]
        rxa = w_mem[M_RX, ma, b]
        rya = w_mem[M_RY, ma, b]
        rxb = w_mem[M_RX, mb, b]
        ryb = w_mem[M_RY, mb, b]
        vax = state[S_VX, ia, b] - state[S_OMEGA, ia, b] * rya
        vay = state[S_VY, ia, b] + state[S_OMEGA, ia, b] * rxa
        vbx = state[S_VX, ib, b] - state[S_OMEGA, ib, b] * ryb
        vby = state[S_VY, ib, b] + state[S_OMEGA, ib, b] * rxb
        vrel = (vbx - vax) * nx + (vby - vay) * ny
        target = w_rope[RF_TARGET, q]
        if vrel < target:
            j = (target - vrel) * w_rope[RF_K, q]
            ra = rxa * ny - rya * nx
            rb = rxb * ny - ryb * nx
            state[S_VX, ia, b] -= j * nx * inv_mass[ia]
            state[S_VY, ia, b] -= j * ny * inv_mass[ia]
            state[S_OMEGA, ia, b] -= j * ra * inv_inertia[ia]
            state[S_VX, ib, b] += j * nx * inv_mass[ib]
            state[S_VY, ib, b] += j * ny * inv_mass[ib]
            state[S_OMEGA, ib, b] += j * rb * inv_inertia[ib]


@njit(cache=True, error_model="numpy", inline="always")
def _contact_impulses(state, inv_mass, inv_inertia, mu, q0, q1, w_cont_i, w_cont):
    """Terrain contacts ``q0``..``q1 - 1`` (of :func:`advance`'s list), one after the other, in
    one pass: each one's accumulated normal impulse stays >= 0, then Coulomb friction |j_t| <=
    mu j_n."""
    for q in range(q0, q1):
        b = w_cont_i[CI_ROBOT, q]
        i = w_cont_i[CI_BODY, q]
        im = inv_mass[i]
        ii = inv_inertia[i]
        nx = w_cont[CF_NX, q]
        ny = w_cont[CF_NY, q]
        qx = w_cont[CF_QX, q]
        qy = w_cont[CF_QY, q]
        wvx = state[S_VX, i, b] - state[S_OMEGA, i, b] * qy
        wvy = state[S_VY, i, b] + state[S_OMEGA, i, b] * qx
        jn_old = w_cont[CF_JN, q]
        jn_new = max(jn_old + (w_cont[CF_TARGET, q] - (wvx * nx + wvy * ny)) * w_cont[CF_KN, q],
                     0.0)  # fmt: skip
        dj = jn_new - jn_old
        w_cont[CF_JN, q] = jn_new
        state[S_VX, i, b] += dj * nx * im
        state[S_VY, i, b] += dj * ny * im
        state[S_OMEGA, i, b] += dj * w_cont[CF_RN, q] * ii
        wvx = state[S_VX, i, b] - state[S_OMEGA, i, b] * qy
        wvy = state[S_VY, i, b] + state[S_OMEGA, i, b] * qx
        bound = mu * jn_new
        jt_old = w_cont[CF_JT, q]
        jt = jt_old - (wvy * nx - wvx * ny) * w_cont[CF_KT, q]
        jt_new = min(max(jt, -bound), bound)
        dj = jt_new - jt_old
        w_cont[CF_JT, q] = jt_new
        state[S_VX, i, b] -= dj * ny * im
        state[S_VY, i, b] += dj * nx * im
        state[S_OMEGA, i, b] += dj * w_cont[CF_RT, q] * ii


# --------------------------------------------------------------------------- the squares model
# Every corner square its own body, as in 2D-VSR-Sim: the welds are joints, the diagonal squares
# at a grid vertex collide, and each robot's constraints are solved in dyn4j's island order.


@njit(cache=True, error_model="numpy", inline="always")
def _weld_lever(rc, rs, island, w, b):
    """Weld ``w``'s lever arm from body a's centre to the anchor (b's centre), world frame."""
    lx = island[2][w, 0]
    ly = island[2][w, 1]
    ia = island[0][w]
    return rc[ia, b] * lx - rs[ia, b] * ly, rs[ia, b] * lx + rc[ia, b] * ly


@njit(cache=True, error_model="numpy", inline="always")
def _apply_pair(vx, vy, om, inv_mass, inv_inertia, ia, ib, b, jx, jy, jw, rax, ray, rbx, rby):
    """Body b takes the impulse (jx, jy) at lever (rbx, rby) and the torque jw, body a their
    opposites at (rax, ray): a weld (b's lever 0) or a diagonal contact (no torque)."""
    vx[ia, b] -= jx * inv_mass[ia]
    vy[ia, b] -= jy * inv_mass[ia]
    om[ia, b] -= (rax * jy - ray * jx + jw) * inv_inertia[ia]
    vx[ib, b] += jx * inv_mass[ib]
    vy[ib, b] += jy * inv_mass[ib]
    om[ib, b] += (rbx * jy - rby * jx + jw) * inv_inertia[ib]


@njit(cache=True, error_model="numpy", **jit_cache.NO_REFCOUNTS)
def _welds_begin(vx, vy, om, rc, rs, inv_mass, inv_inertia, island, impulse):
    """Warm start: each weld's accumulated impulse of the last substep, applied again (its three
    rows follow the springs' in ``impulse``)."""
    n_spr = impulse.shape[0] - 3 * island[0].shape[0]
    for w in range(island[0].shape[0]):
        row = n_spr + 3 * w
        for b in range(vx.shape[1]):
            rax, ray = _weld_lever(rc, rs, island, w, b)
            jx, jy, jw = impulse[row, b], impulse[row + 1, b], impulse[row + 2, b]
            _apply_pair(vx, vy, om, inv_mass, inv_inertia, island[0][w], island[1][w], b,
                        jx, jy, jw, rax, ray, 0.0, 0.0)  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _weld_geometry(px, py, rc, rs, inv_mass, inv_inertia, island, b, beta, h, w_weld):
    """Robot ``b``'s welds for the substep, as the passes read them (:func:`_weld_impulse`): the
    lever arm, the Baumgarte biases of the position and angle errors, the 3x3 effective mass's
    cofactors and determinant. The positions do not move during the passes, so these are
    computed once a substep instead of once a pass (the atan2 of the angle error was a tenth of
    a squares-model step); the same floats, so the same bits."""
    for w in range(island[0].shape[0]):
        ia = island[0][w]
        ib = island[1][w]
        rax, ray = _weld_lever(rc, rs, island, w, b)
        ima = inv_mass[ia]
        imb = inv_mass[ib]
        iia = inv_inertia[ia]
        iib = inv_inertia[ib]
        ex = px[ib, b] - (px[ia, b] + rax)
        ey = py[ib, b] - (py[ia, b] + ray)
        ew = math.atan2(rs[ib, b] * rc[ia, b] - rc[ib, b] * rs[ia, b],
                        rc[ib, b] * rc[ia, b] + rs[ib, b] * rs[ia, b])  # fmt: skip
        k11 = ima + imb + ray * ray * iia
        k12 = -ray * rax * iia
        k13 = -ray * iia
        k22 = ima + imb + rax * rax * iia
        k23 = rax * iia
        k33 = iia + iib
        c11 = k22 * k33 - k23 * k23
        c12 = k13 * k23 - k12 * k33
        c13 = k12 * k23 - k13 * k22
        c22 = k11 * k33 - k13 * k13
        c23 = k12 * k13 - k11 * k23
        c33 = k11 * k22 - k12 * k12
        det = k11 * c11 + k12 * c12 + k13 * c13
        rows = (rax, ray, beta * ex / h, beta * ey / h, beta * ew / h,
                c11, c12, c13, c22, c23, c33, det)  # fmt: skip
        for row, value in enumerate(rows):  # WW_RX .. WW_DET
            w_weld[row, w] = value


@njit(cache=True, error_model="numpy", inline="always")
def _weld_impulse(vx, vy, om, inv_mass, inv_inertia, island, impulse, w, b, w_weld):
    """Weld ``w`` of robot ``b`` in one pass: the 3x3 point-and-angle constraint of dyn4j's
    ``WeldJoint`` (anchor at b's centre), its drift corrected by a Baumgarte bias; its geometry
    is the substep's (:func:`_weld_geometry`)."""
    ia = island[0][w]
    ib = island[1][w]
    rax = w_weld[WW_RX, w]
    ray = w_weld[WW_RY, w]
    r1 = -(vx[ib, b] - vx[ia, b] + om[ia, b] * ray + w_weld[WW_BX, w])
    r2 = -(vy[ib, b] - vy[ia, b] - om[ia, b] * rax + w_weld[WW_BY, w])
    r3 = -(om[ib, b] - om[ia, b] + w_weld[WW_BW, w])
    c11 = w_weld[WW_C11, w]
    c12 = w_weld[WW_C12, w]
    c13 = w_weld[WW_C13, w]
    c22 = w_weld[WW_C22, w]
    c23 = w_weld[WW_C23, w]
    c33 = w_weld[WW_C33, w]
    det = w_weld[WW_DET, w]
    jx = (c11 * r1 + c12 * r2 + c13 * r3) / det
    jy = (c12 * r1 + c22 * r2 + c23 * r3) / det
    jw = (c13 * r1 + c23 * r2 + c33 * r3) / det
    row = impulse.shape[0] - 3 * island[0].shape[0] + 3 * w
    impulse[row, b] += jx
    impulse[row + 1, b] += jy
    impulse[row + 2, b] += jw
    _apply_pair(vx, vy, om, inv_mass, inv_inertia, ia, ib, b, jx, jy, jw, rax, ray, 0.0, 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _box_extent(rc, rs, i, b, ux, uy, half):
    """Half the extent of body ``i``'s square along the unit axis (ux, uy)."""
    return half * (abs(rc[i, b] * ux + rs[i, b] * uy) + abs(rc[i, b] * uy - rs[i, b] * ux))


@njit(cache=True, error_model="numpy", **jit_cache.NO_REFCOUNTS)
def _diagonal_contacts(px, py, rc, rs, v0x, v0y, om0, inv_mass, inv_inertia, island, phys, b,
                       w_isl_i, w_isl):  # fmt: skip
    """Robot ``b``'s overlapping diagonal squares (separating axes of two squares: the axis of
    least overlap is the normal, from a to b; the point is b's corner deepest in a), as contacts
    with the mixed friction of two squares; returns their number."""
    half = phys[P_MASS_HALF]
    h = phys[P_H]
    n = 0
    for d in range(island[3].shape[0]):
        ia = island[3][d]
        ib = island[4][d]
        dx = px[ib, b] - px[ia, b]
        dy = py[ib, b] - py[ia, b]
        depth = math.inf
        nx = 1.0
        ny = 0.0
        for k in range(4):
            i = ia if k < 2 else ib
            ux = rc[i, b] if k % 2 == 0 else -rs[i, b]
            uy = rs[i, b] if k % 2 == 0 else rc[i, b]
            along = dx * ux + dy * uy
            overlap = (_box_extent(rc, rs, ia, b, ux, uy, half)
                       + _box_extent(rc, rs, ib, b, ux, uy, half) - abs(along))  # fmt: skip
            if overlap < depth:
                depth = overlap
                sign = 1.0 if along >= 0.0 else -1.0
                nx = sign * ux
                ny = sign * uy
        if depth <= 0.0:
            continue
        # the point: b's corner deepest along -n; of two as deep (a face along n), the one
        # nearer a's centre, which is the corner inside a
        cx = 0.0
        cy = 0.0
        low = math.inf
        near = math.inf
        for k in range(4):
            sx = half if k == 1 or k == 2 else -half
            sy = half if k >= 2 else -half
            qx = px[ib, b] + rc[ib, b] * sx - rs[ib, b] * sy
            qy = py[ib, b] + rs[ib, b] * sx + rc[ib, b] * sy
            along = qx * nx + qy * ny
            d2 = (qx - px[ia, b]) ** 2 + (qy - py[ia, b]) ** 2
            if along < low - 1e-9 or (along < low + 1e-9 and d2 < near):
                low = min(low, along)
                near = d2
                cx = qx
                cy = qy
        rax = cx - px[ia, b]
        ray = cy - py[ia, b]
        rbx = cx - px[ib, b]
        rby = cy - py[ib, b]
        ran = rax * ny - ray * nx
        rbn = rbx * ny - rby * nx
        rat = rax * nx + ray * ny
        rbt = rbx * nx + rby * ny
        kn = inv_mass[ia] + inv_mass[ib] + ran * ran * inv_inertia[ia] + rbn * rbn * inv_inertia[ib]
        kt = inv_mass[ia] + inv_mass[ib] + rat * rat * inv_inertia[ia] + rbt * rbt * inv_inertia[ib]
        vn0 = ((v0x[ib, b] - om0[ib, b] * rby) - (v0x[ia, b] - om0[ia, b] * ray)) * nx
        vn0 += ((v0y[ib, b] + om0[ib, b] * rbx) - (v0y[ia, b] + om0[ia, b] * rax)) * ny
        target = min(phys[P_BAUMGARTE] * depth / h, phys[P_MAX_PUSH])
        if vn0 < -phys[P_REST_THRESHOLD]:
            target = max(target, -phys[P_RESTITUTION] * vn0)
        w_isl_i[6, n] = ia
        w_isl_i[7, n] = ib
        w_isl_i[8, n] = 0  # not on the island yet
        for row, value in enumerate((nx, ny, rax, ray, rbx, rby, 1.0 / kn, 1.0 / kt, target,
                                     0.0, 0.0)):  # fmt: skip
            w_isl[row, n] = value
        n += 1
    return n


@njit(cache=True, error_model="numpy", inline="always")
def _relative_velocity(vx, vy, om, ia, ib, b, w_isl, q):
    """Velocity of diagonal contact ``q``'s point on b relative to a."""
    vrx = (vx[ib, b] - om[ib, b] * w_isl[5, q]) - (vx[ia, b] - om[ia, b] * w_isl[3, q])
    vry = (vy[ib, b] + om[ib, b] * w_isl[4, q]) - (vy[ia, b] + om[ia, b] * w_isl[2, q])
    return vrx, vry


@njit(cache=True, error_model="numpy", inline="always")
def _diagonal_impulse(vx, vy, om, inv_mass, inv_inertia, mu, q, b, w_isl_i, w_isl):
    """Diagonal contact ``q`` in one pass: normal impulse >= 0, then Coulomb friction."""
    ia = w_isl_i[6, q]
    ib = w_isl_i[7, q]
    nx = w_isl[0, q]
    ny = w_isl[1, q]
    vrx, vry = _relative_velocity(vx, vy, om, ia, ib, b, w_isl, q)
    jn = max(w_isl[9, q] + (w_isl[8, q] - (vrx * nx + vry * ny)) * w_isl[6, q], 0.0)
    dj = jn - w_isl[9, q]
    w_isl[9, q] = jn
    _apply_pair(vx, vy, om, inv_mass, inv_inertia, ia, ib, b, dj * nx, dj * ny, 0.0,
                w_isl[2, q], w_isl[3, q], w_isl[4, q], w_isl[5, q])  # fmt: skip
    vrx, vry = _relative_velocity(vx, vy, om, ia, ib, b, w_isl, q)
    bound = mu * jn
    jt = min(max(w_isl[10, q] - (vry * nx - vrx * ny) * w_isl[7, q], -bound), bound)
    dj = jt - w_isl[10, q]
    w_isl[10, q] = jt
    _apply_pair(vx, vy, om, inv_mass, inv_inertia, ia, ib, b, -dj * ny, dj * nx, 0.0,
                w_isl[2, q], w_isl[3, q], w_isl[4, q], w_isl[5, q])  # fmt: skip


@njit(cache=True, error_model="numpy", **jit_cache.NO_REFCOUNTS)
def _island_order(n_bodies, island, b, c_rob, c_body, c_lo, c_hi, n_diag, w_isl_i):
    """Robot ``b``'s constraints in dyn4j's island order (``World.step``): a depth-first walk
    (LIFO stack) from its first body, each body's contact edges (terrain contacts, then its
    diagonal contacts) before its joint edges, in the order they were added; a body is marked
    when pushed. Writes the joint order to row 0 and the contact order to row 2 (terrain
    contacts as their index, diagonal ones after ``c_hi``); returns the two counts."""
    ptr, joints, other = island[5], island[6], island[7]
    jorder, jdone, corder, marked, stack = (w_isl_i[0], w_isl_i[1], w_isl_i[2], w_isl_i[3],
                                            w_isl_i[4])  # fmt: skip
    jdone[:] = 0
    marked[:n_bodies] = 0
    n_j = 0
    n_co = 0
    for seed in range(n_bodies):
        if marked[seed]:
            continue
        marked[seed] = 1
        stack[0] = seed
        top = 1
        while top > 0:
            top -= 1
            body = stack[top]
            for q in range(c_lo, c_hi):
                if c_body[q] == body:
                    corder[n_co] = q
                    n_co += 1
            for q in range(n_diag):
                if w_isl_i[8, q] == 0 and (w_isl_i[6, q] == body or w_isl_i[7, q] == body):
                    w_isl_i[8, q] = 1
                    corder[n_co] = c_hi + q
                    n_co += 1
                    peer = w_isl_i[7, q] if w_isl_i[6, q] == body else w_isl_i[6, q]
                    if not marked[peer]:
                        marked[peer] = 1
                        stack[top] = peer
                        top += 1
            for e in range(ptr[body], ptr[body + 1]):
                u = joints[e]
                if jdone[u]:
                    continue
                jdone[u] = 1
                jorder[n_j] = u
                n_j += 1
                if not marked[other[e]]:
                    marked[other[e]] = 1
                    stack[top] = other[e]
                    top += 1
    return n_j, n_co


@njit(cache=True, error_model="numpy", **jit_cache.NO_REFCOUNTS)
def _island_passes(
    state, w_mem, px, py, vx, vy, om, rc, rs, v0x, v0y, om0, inv_mass, inv_inertia, member_body,
    spring_body_a, spring_body_b, impulse, j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass,
    rx, ry, n_rope, island, phys, n_iter, w_rope_i, w_rope, n_r, w_cont_i, w_cont, n_c,
    w_isl_i, w_isl, w_weld,
):  # fmt: skip
    """The Gauss-Seidel passes of the squares model, robot by robot, in dyn4j's island order
    (:func:`_island_order`): each pass the joints (springs, taut ropes, welds), then the
    contacts (terrain and diagonal squares), as ``Island.solve``. Joint ids: springs, then
    ropes, then welds (:func:`vsr_sim_pkg.voxel_model.build_robot_model`)."""
    n_bodies, n_batch = px.shape
    n_spr = spring_body_a.shape[0]
    mu = phys[P_MU]
    beta = phys[P_BAUMGARTE]
    c_rob = w_cont_i[3]
    c_body = w_cont_i[4]
    rope_slot = w_isl_i[5]
    c_lo = 0
    q_r = 0
    for b in range(n_batch):
        c_hi = c_lo
        while c_hi < n_c and c_rob[c_hi] == b:  # the contacts are robot-major
            c_hi += 1
        rope_slot[:n_rope] = -1
        while q_r < n_r and w_rope_i[4, q_r] == b:  # so are the taut ropes
            rope_slot[w_rope_i[5, q_r]] = q_r
            q_r += 1
        n_diag = _diagonal_contacts(px, py, rc, rs, v0x, v0y, om0, inv_mass, inv_inertia,
                                    island, phys, b, w_isl_i, w_isl)  # fmt: skip
        n_j, n_co = _island_order(n_bodies, island, b, c_rob, c_body, c_lo, c_hi, n_diag,
                                  w_isl_i)  # fmt: skip
        _weld_geometry(px, py, rc, rs, inv_mass, inv_inertia, island, b, beta, phys[P_H], w_weld)
        for _it in range(n_iter):
            for k in range(n_j):
                u = w_isl_i[0, k]
                if u < n_spr:
                    _soft_joint_impulse(vx, vy, om, inv_mass, inv_inertia, spring_body_a,
                                        spring_body_b, impulse, j_nx, j_ny, j_can, j_cbn,
                                        j_gamma, j_bias, j_mass, u, b)  # fmt: skip
                elif u < n_spr + n_rope:
                    q = rope_slot[u - n_spr]
                    if q >= 0:
                        _rope_impulses(state, inv_mass, inv_inertia, member_body, w_mem, q,
                                       q + 1, w_rope_i, w_rope)  # fmt: skip
                else:
                    _weld_impulse(vx, vy, om, inv_mass, inv_inertia, island, impulse,
                                  u - n_spr - n_rope, b, w_weld)  # fmt: skip
            for k in range(n_co):
                q = w_isl_i[2, k]
                if q < c_hi:
                    _contact_impulses(state, inv_mass, inv_inertia, mu, q, q + 1, w_cont_i,
                                      w_cont)  # fmt: skip
                else:
                    _diagonal_impulse(vx, vy, om, inv_mass, inv_inertia, SQUARES_FRICTION,
                                      q - c_hi, b, w_isl_i, w_isl)  # fmt: skip
        c_lo = c_hi


@njit(cache=True, inline="always")
def contact_room(n_members, n_batch, boxes):
    """How many contacts a step of ``n_batch`` robots can hold: one a member, or
    :data:`BOX_CONTACTS` where the corner squares are boxes (the dyn4j springs). Compiled, so
    that :func:`advance_work` (which allocates the room) and :func:`advance` (which checks it)
    share it."""
    return (BOX_CONTACTS if boxes else 1) * n_members * n_batch


def advance_work(n_bodies: int, n_members: int, n_springs: int, n_ropes: int, n_batch: int,
                 n_joints: int = 0, n_diagonals: int = 0, boxes: bool = False,
                 n_welds: int = 0):  # fmt: skip
    """:func:`advance`'s scratch arrays, allocated once per world: allocating them in every call
    cost a tenth of one robot's step. One array per shape, its rows the scratch fields (as
    :func:`advance` names them): fewer arguments, fewer words passed at each call.
    ``n_joints``, ``n_diagonals`` and ``n_welds``: the squares model's (:func:`_island_passes`);
    ``boxes``: room for :data:`BOX_CONTACTS` contacts a member (the dyn4j springs), else one."""
    width = max(n_joints, n_members + n_diagonals, n_bodies, n_ropes, 1)
    n_contacts = contact_room(n_members, n_batch, boxes)
    return (
        aligned_zeros((7, n_springs, n_batch)),  # rest lengths; the soft joints' n, r×n, bias, mass
        aligned_zeros((n_springs, n_batch)),  # the soft joints' γ
        aligned_zeros((5, n_batch)),  # the robot-innermost spring force buffers
        aligned_zeros((6, n_ropes * n_batch), dtype=np.int64),  # the ropes that may be taut
        aligned_zeros((4, n_ropes * n_batch)),  # and the taut ones' normals, masses, targets
        aligned_zeros((4, n_members, n_batch)),  # member positions and lever arms
        aligned_zeros((6, n_bodies, n_batch)),  # forces, torques, start-of-substep velocities
        aligned_zeros((5, n_contacts), dtype=np.int64),  # contact candidates and contacts
        aligned_zeros((11, n_contacts)),  # the contacts' geometry and impulses
        aligned_zeros((9, width), dtype=np.int64),  # the island's order and its diagonal contacts
        aligned_zeros((11, max(n_diagonals, 1))),  # the diagonal contacts' geometry and impulses
        aligned_zeros((12, max(n_welds, 1))),  # one robot's welds for the substep (WW_*)
    )


@njit(cache=True, error_model="numpy", **jit_cache.NO_REFCOUNTS)
def advance(
    state, seg, touched, actuation,
    member_body, member_offset, inv_mass, inv_inertia,
    spring_body_a, spring_off_a, spring_body_b, spring_off_b, spring_voxel, spring_len,
    spring_k, spring_c, n_paired, rope_a, rope_b, island, tx, ty, t_lo, t_hi, phys, n_sub,
    impulse, work,
):  # fmt: skip
    """Advance every robot of the batch by one control step (``n_sub`` substeps).

    ``state[S_*, body, robot]`` is updated in place; ``actuation[robot, voxel]`` is clipped to
    [-1, 1] (+1 contracts); ``touched[member, robot]`` becomes 1 for members that received a
    contact impulse during the step. Returns -1, or the flat index of the first non-finite
    actuation value (then nothing was changed).

    ``phys[P_SPRINGS]`` chooses the springs: explicit forces (the default), or dyn4j's soft
    distance joints (2D-VSR-Sim's ``DistanceJoint`` with a frequency): velocity constraints with
    constraint-force mixing, solved with the ropes and contacts in ``phys[P_ITERATIONS]``
    Gauss-Seidel passes and warm-started from ``impulse[spring, robot]`` (each spring's
    accumulated impulse of the last substep, kept by the world). Solved to convergence that is
    implicit Euler for the spring-damper, whose numerical damping at h = 1/60 s 2D-VSR-Sim's
    gaits have.

    ``island`` is the squares model's (weld_a, weld_b, weld_anchor, diagonal_a, diagonal_b,
    joint_ptr, joint_list, joint_other) of :class:`~vsr_sim_pkg.voxel_model.RobotModel`; when
    ``joint_ptr`` is not empty (one body per corner square, soft springs only) each robot's
    passes run in dyn4j's island order (:func:`_island_passes`), the welds' accumulated
    impulses in ``impulse``'s rows after the springs'. Empty arrays otherwise.

    ``work`` is the scratch of :func:`advance_work` (nothing in it outlives a call).
    """
    px, py, vx, vy, om, rc, rs = _unpack(state)
    n_bodies, n_batch = px.shape
    n_mem = member_body.shape[0]
    n_spr = spring_body_a.shape[0]
    n_rope = rope_a.shape[0]
    h = phys[P_H]
    g = phys[P_GRAVITY]
    lin = min(max(1.0 - h * phys[P_LIN_DAMP], 0.0), 1.0)
    ang = min(max(1.0 - h * phys[P_ANG_DAMP], 0.0), 1.0)
    mu = phys[P_MU]
    e_rest = phys[P_RESTITUTION]
    e_thr = phys[P_REST_THRESHOLD]
    radius = phys[P_RADIUS]
    margin = phys[P_MARGIN]
    beta = phys[P_BAUMGARTE]
    max_push = phys[P_MAX_PUSH]
    rope_min = phys[P_ROPE_MIN]
    soft = phys[P_SPRINGS] != SPRINGS_EXPLICIT
    boxes = phys[P_SPRINGS] == SPRINGS_DYN4J  # its corner squares meet the terrain as boxes
    # the dyn4j springs' stiffness from each joint's effective mass: m/(2I) = 3/s² of a square
    lever = (
        0.75 / (phys[P_MASS_HALF] * phys[P_MASS_HALF]) if phys[P_SPRINGS] == SPRINGS_DYN4J else 0.0
    )
    n_iter = int(phys[P_ITERATIONS])

    (w_spr, j_gamma, w_buf, w_rope_i, w_rope, w_mem, w_body, w_cont_i, w_cont, w_isl_i, w_isl,
     w_weld) = work  # fmt: skip
    in_island_order = island[5].shape[0] > 0  # the squares model: welds are joints
    if in_island_order and not soft:
        raise ValueError("physics.advance: the squares model needs the soft springs")
    if (w_spr.shape[1:] != (n_spr, n_batch) or w_cont.shape[1] < contact_room(n_mem, n_batch, boxes)
            or w_weld.shape[1] < island[0].shape[0]):  # fmt: skip
        raise ValueError("physics.advance: work is not advance_work() of this model and batch")
    rest, j_nx, j_ny, j_can, j_cbn, j_bias, j_mass = (
        w_spr[0], w_spr[1], w_spr[2], w_spr[3], w_spr[4], w_spr[5], w_spr[6],
    )  # fmt: skip
    lam, buf_fx, buf_fy, buf_ta, buf_tb = w_buf[0], w_buf[1], w_buf[2], w_buf[3], w_buf[4]
    wx, wy, rx, ry = w_mem[0], w_mem[1], w_mem[2], w_mem[3]  # wx, wy: at the start of the step
    fx, fy, tq, v0x, v0y, om0 = w_body[0], w_body[1], w_body[2], w_body[3], w_body[4], w_body[5]
    # the fields that every body and robot update alike, flat: one loop over bodies × robots
    # (a loop over one robot per body costs more in set-up than in work)
    n_flat = n_bodies * n_batch
    fpx, fpy, fvx, fvy, fom, frc, frs = _unpack(state.reshape(N_STATE, n_flat))
    f0x = v0x.reshape(n_flat)
    f0y = v0y.reshape(n_flat)
    fom0 = om0.reshape(n_flat)

    n_vox = actuation.shape[1]
    for b in range(n_batch):
        for v in range(n_vox):
            f = actuation[b, v]
            if not (-math.inf < f < math.inf):
                return b * n_vox + v  # reject non-finite actuation before touching the state
    for s in range(n_spr):
        r_min = spring_len[s, 0]
        r0 = spring_len[s, 1]
        r_max = spring_len[s, 2]
        v = spring_voxel[s]
        for b in range(n_batch):
            f = min(1.0, max(-1.0, actuation[b, v]))
            if f >= 0.0:
                rest[s, b] = r0 - (r0 - r_min) * f
            else:
                rest[s, b] = r0 + (r_max - r0) * (-f)
    touched[:, :] = 0.0
    for m in range(n_mem):
        i = member_body[m]
        ox = member_offset[m, 0]
        oy = member_offset[m, 1]
        for b in range(n_batch):
            wx[m, b] = px[i, b] + rc[i, b] * ox - rs[i, b] * oy
            wy[m, b] = py[i, b] + rs[i, b] * ox + rc[i, b] * oy
    # members that may touch the terrain during this step (robot-major: per-robot order fixed);
    # first one bound for the whole robot, then a precise one for the members below it
    reach = radius + STEP_MARGIN_M
    n_cand = 0
    for b in range(n_batch):
        lo = t_lo[b]
        hi = t_hi[b]
        xmin = wx[0, b]
        xmax = wx[0, b]
        for m in range(1, n_mem):
            xmin = min(xmin, wx[m, b])
            xmax = max(xmax, wx[m, b])
        s0 = _locate(tx, lo, hi, seg[0, b], xmin)
        top = _window(tx, ty, lo, hi, s0, xmin, reach)[2]
        s1 = s0
        while s1 < hi - 1 and tx[s1 + 1] < xmax + reach:
            s1 += 1
            top = max(top, ty[s1 + 1])
        for m in range(n_mem):
            if wy[m, b] - reach <= top:
                sm = _locate(tx, lo, hi, seg[m, b], wx[m, b])
                seg[m, b] = sm
                if wy[m, b] - reach <= _window(tx, ty, lo, hi, sm, wx[m, b], reach)[2]:
                    w_cont_i[CI_CAND_M, n_cand] = m
                    w_cont_i[CI_CAND_B, n_cand] = b
                    n_cand += 1

    # ropes that may become taut during this step (distances change by far less than this)
    n_rc = 0
    slack2 = (rope_min + ROPE_SLACK_M) * (rope_min + ROPE_SLACK_M)
    for b in range(n_batch):
        for r in range(n_rope):
            dx = wx[rope_b[r], b] - wx[rope_a[r], b]
            dy = wy[rope_b[r], b] - wy[rope_a[r], b]
            if dx * dx + dy * dy < slack2:
                w_rope_i[RI_CAND, n_rc] = r
                w_rope_i[RI_CAND_ROBOT, n_rc] = b
                n_rc += 1

    for _sub in range(n_sub):
        # (1) member offsets in the world frame
        for m in range(n_mem):
            i = member_body[m]
            ox = member_offset[m, 0]
            oy = member_offset[m, 1]
            for b in range(n_batch):
                rx[m, b] = rc[i, b] * ox - rs[i, b] * oy
                ry[m, b] = rs[i, b] * ox + rc[i, b] * oy
        # the velocities the substep starts with: an impact's approach speed, for restitution.
        # After the explicit forces below a resting foot corner approaches the ground at more
        # than the 1 m/s threshold (it carries a quarter of the robot); judged on that, it
        # bounced every other substep and kept a phantom ±0.14 m/s in its stored velocity
        for j in range(n_flat):
            f0x[j] = fvx[j]
            f0y[j] = fvy[j]
            fom0[j] = fom[j]
        # (2) explicit spring-damper forces between anchor points on the bodies
        for i in range(n_bodies):  # element by element (a slice fill needs no view)
            for b in range(n_batch):
                fx[i, b] = 0.0
                fy[i, b] = 0.0
                tq[i, b] = 0.0
        if not soft:
            _explicit_springs(
                px, py, vx, vy, om, rc, rs, fx, fy, tq, rest, spring_body_a, spring_off_a,
                spring_body_b, spring_off_b, spring_k, spring_c, n_paired,
                buf_fx, buf_fy, buf_ta, buf_tb,
            )  # fmt: skip
        for i in range(n_bodies):
            im = inv_mass[i]
            ii = inv_inertia[i]
            for b in range(n_batch):
                vx[i, b] = (vx[i, b] + h * fx[i, b] * im) * lin
                vy[i, b] = (vy[i, b] + h * (fy[i, b] * im - g)) * lin
                om[i, b] = (om[i, b] + h * tq[i, b] * ii) * ang
        # (3a) contacts of the candidates (positions at the start of the substep); the
        # geometry (lever arms, effective masses) is fixed for the substep, so it is computed once
        n_c = 0
        for q in range(n_cand):
            m = w_cont_i[CI_CAND_M, q]
            b = w_cont_i[CI_CAND_B, q]
            i = member_body[m]
            lo = t_lo[b]
            hi = t_hi[b]
            mx = px[i, b] + rx[m, b]
            my = py[i, b] + ry[m, b]
            sm = _locate(tx, lo, hi, seg[m, b], mx)
            seg[m, b] = sm
            if not boxes:
                phi, nx, ny = _terrain_contact(tx, ty, lo, hi, sm, mx, my, radius, margin)
                if phi < margin:
                    n_c = _add_contact(w_cont_i, w_cont, n_c, m, b, i, rx[m, b] - radius * nx,
                                       ry[m, b] - radius * ny, phi, nx, ny, inv_mass,
                                       inv_inertia, v0x, v0y, om0, h, beta, max_push, e_thr,
                                       e_rest)  # fmt: skip
                continue
            n_c = _box_contacts(tx, ty, lo, hi, sm, m, b, i, mx, my, rx[m, b], ry[m, b],
                                rc[i, b], rs[i, b], radius, margin, w_cont_i, w_cont, n_c,
                                inv_mass, inv_inertia, v0x, v0y, om0, h, beta, max_push, e_thr,
                                e_rest)  # fmt: skip
        # ropes that are taut now (adjacent corner masses of a voxel closer than rope_min)
        n_r = 0
        for q in range(n_rc):
            ma = rope_a[w_rope_i[RI_CAND, q]]
            mb = rope_b[w_rope_i[RI_CAND, q]]
            b = w_rope_i[RI_CAND_ROBOT, q]
            ia = member_body[ma]
            ib = member_body[mb]
            dx = px[ib, b] + rx[mb, b] - px[ia, b] - rx[ma, b]
            dy = py[ib, b] + ry[mb, b] - py[ia, b] - ry[ma, b]
            d2 = dx * dx + dy * dy
            if d2 < rope_min * rope_min:
                length = math.sqrt(d2)
                nx = dx / length
                ny = dy / length
                ra = rx[ma, b] * ny - ry[ma, b] * nx
                rb = rx[mb, b] * ny - ry[mb, b] * nx
                kk = inv_mass[ia] + ra * ra * inv_inertia[ia]
                kk += inv_mass[ib] + rb * rb * inv_inertia[ib]
                w_rope_i[RI_A, n_r] = ma
                w_rope_i[RI_B, n_r] = mb
                w_rope_i[RI_ROBOT, n_r] = b
                w_rope_i[RI_SLOT, n_r] = w_rope_i[RI_CAND, q]
                w_rope[RF_NX, n_r] = nx
                w_rope[RF_NY, n_r] = ny
                w_rope[RF_K, n_r] = 1.0 / kk
                w_rope[RF_TARGET, n_r] = min(beta * (rope_min - length) / h, max_push)
                n_r += 1
        if soft:
            _soft_joints_begin(
                px, py, vx, vy, om, rc, rs, inv_mass, inv_inertia, spring_body_a, spring_off_a,
                spring_body_b, spring_off_b, spring_k, spring_c, rest, h, lever, impulse,
                j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam,
            )  # fmt: skip
        if in_island_order:
            _welds_begin(vx, vy, om, rc, rs, inv_mass, inv_inertia, island, impulse)
            _island_passes(
                state, w_mem, px, py, vx, vy, om, rc, rs, v0x, v0y, om0, inv_mass, inv_inertia,
                member_body, spring_body_a, spring_body_b, impulse, j_nx, j_ny, j_can, j_cbn,
                j_gamma, j_bias, j_mass, rx, ry, n_rope, island, phys, n_iter, w_rope_i, w_rope,
                n_r, w_cont_i, w_cont, n_c, w_isl_i, w_isl, w_weld,
            )  # fmt: skip
        else:
            # (3b) Gauss-Seidel passes over the taut ropes and the contacts: ropes only push
            # apart; normal impulse >= 0, then Coulomb friction |j_t| <= mu j_n (accumulated)
            for _it in range(n_iter):
                if soft:  # dyn4j's order: joints (springs, then ropes), then contacts
                    _soft_joints_pass(
                        vx, vy, om, inv_mass, inv_inertia, spring_body_a, spring_body_b, impulse,
                        j_nx, j_ny, j_can, j_cbn, j_gamma, j_bias, j_mass, lam, lever,
                    )  # fmt: skip
                # ropes first, so that the terrain (next) has the last word in each pass
                _rope_impulses(state, inv_mass, inv_inertia, member_body, w_mem, 0, n_r,
                               w_rope_i, w_rope)  # fmt: skip
                _contact_impulses(state, inv_mass, inv_inertia, mu, 0, n_c, w_cont_i, w_cont)
        for q in range(n_c):
            if w_cont[CF_JN, q] > 0.0:
                touched[w_cont_i[CI_MEMBER, q], w_cont_i[CI_ROBOT, q]] = 1.0
        # (4) move; rotate (cos, sin) by δ = ω·h with a 5th-order polynomial, then renormalize
        for j in range(n_flat):
            fpx[j] += h * fvx[j]
            fpy[j] += h * fvy[j]
            d = h * fom[j]
            d2 = d * d
            cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0))
            sd = d * (1.0 - d2 * ((1.0 / 6.0) - d2 * (1.0 / 120.0)))
            c0 = frc[j]
            s0 = frs[j]
            c1 = c0 * cd - s0 * sd
            s1 = s0 * cd + c0 * sd
            inv = 1.0 / math.sqrt(c1 * c1 + s1 * s1)
            frc[j] = c1 * inv
            frs[j] = s1 * inv
    return -1


def sense_work(n_members: int, n_batch: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sense`'s scratch, allocated once per world: the corner positions and velocities
    ``[4, member, robot]``, and the voxel axis and velocity sums ``[4, robot]``."""
    return aligned_zeros((4, n_members, n_batch)), aligned_zeros((4, n_batch))


@njit(cache=True, error_model="numpy", **jit_cache.NO_ALIAS, **jit_cache.WITH_REFCOUNTS)
def sense(state, seg, touched, sensing, step, obs_index, obs):
    """Read the sensors after control step ``step`` into the table, and the readings into
    ``obs[B, n]``: what the world and every compiled loop call after :func:`advance`.

    ``sensing`` is ``(member_body, member_offset, tx, ty, t_lo, t_hi, phys, voxel_sensors,
    ray_dirs, vel_hist, touch_hist, table, corner_w, vcentre, centre, w_corner, w_robot)``: every
    array this reads or writes, in one tuple (each array passed costs a reference count at every
    call: this kernel counts them); the last two are scratch, :func:`sense_work` (allocating them
    in every call cost a quarter of one robot's sensing).
    ``table[v, slot, b]`` gets every needed reading of every voxel, normalized to [0, 1];
    ``voxel_sensors[v, kind]`` (area, touch, velocity, vision) says which are needed: the others
    are left as they are. Also written: the outer corner of every corner square
    ``corner_w[xy, member, b]`` (it turns with its body), the voxel centres ``vcentre[xy, v, b]``
    and the robot centre ``centre[xy, b]`` (the mean of the voxel centres). ``vel_hist[v, k,
    xy, b]`` and ``touch_hist[v, k, b]`` are ring buffers for the moving averages, advancing
    with ``step``; ``ray_dirs[r]`` are the vision directions as unit vectors in the voxel frame.
    ``obs_index`` holds flat indices into the ``[voxel, slot]`` table, in the centralized input
    order. Batch-innermost like ``advance``. Its arrays must be distinct allocations (compiled
    :data:`~vsr_sim_pkg.jit_cache.NO_ALIAS`, and it counts references through each: the
    world's are, ``tests/test_world.py``): its loops over robots then vectorize without overlap
    checks (8 robots 0.77 of the time, 24 robots 0.67, 48 robots 0.88; one robot the same).
    """
    (
        member_body, member_offset, tx, ty, t_lo, t_hi, phys,
        voxel_sensors, ray_dirs, vel_hist, touch_hist, table, corner_w, vcentre, centre,
        w_corner, w_robot,
    ) = sensing  # fmt: skip
    n_vel = vel_hist.shape[1]
    hist_slot = step % n_vel
    hist_count = min(step + 1, n_vel)
    touch_slot = step % touch_hist.shape[1]
    touch_count = min(step + 1, touch_hist.shape[1])
    px, py, vx, vy, om, rc, rs = _unpack(state)
    n_mem = member_body.shape[0]
    n_batch = px.shape[1]
    n_vox = table.shape[0]
    half = phys[P_MASS_HALF]
    area0 = phys[P_SIDE] * phys[P_SIDE]
    vrange = phys[P_VISION_RANGE]
    n_touch = touch_hist.shape[1]
    qx, qy, qvx, qvy = w_corner[0], w_corner[1], w_corner[2], w_corner[3]
    ux, uy, sum_x, sum_y = w_robot[0], w_robot[1], w_robot[2], w_robot[3]
    for m in range(n_mem):
        i = member_body[m]
        ox = member_offset[m, 0]
        oy = member_offset[m, 1]
        q = m % 4
        sgx = -half if (q == 0 or q == 3) else half
        sgy = -half if q < 2 else half
        for b in range(n_batch):
            rx = rc[i, b] * ox - rs[i, b] * oy
            ry = rs[i, b] * ox + rc[i, b] * oy
            qx[m, b] = px[i, b] + rx
            qy[m, b] = py[i, b] + ry
            qvx[m, b] = vx[i, b] - om[i, b] * ry
            qvy[m, b] = vy[i, b] + om[i, b] * rx
            corner_w[0, m, b] = qx[m, b] + rc[i, b] * sgx - rs[i, b] * sgy
            corner_w[1, m, b] = qy[m, b] + rs[i, b] * sgx + rc[i, b] * sgy
    centre[:, :] = 0.0
    for v in range(n_vox):
        m0 = 4 * v
        for b in range(n_batch):
            cx = 0.25 * (qx[m0, b] + qx[m0 + 1, b] + qx[m0 + 2, b] + qx[m0 + 3, b])
            cy = 0.25 * (qy[m0, b] + qy[m0 + 1, b] + qy[m0 + 2, b] + qy[m0 + 3, b])
            vcentre[0, v, b] = cx
            vcentre[1, v, b] = cy
            centre[0, b] += cx
            centre[1, b] += cy
            # voxel frame: mean direction of the bottom (BL->BR) and top (TL->TR) sides
            ax = (qx[m0 + 1, b] - qx[m0, b]) + (qx[m0 + 2, b] - qx[m0 + 3, b])
            ay = (qy[m0 + 1, b] - qy[m0, b]) + (qy[m0 + 2, b] - qy[m0 + 3, b])
            inv = 1.0 / math.sqrt(ax * ax + ay * ay)
            ux[b] = ax * inv
            uy[b] = ay * inv
        if voxel_sensors[v, 0]:  # area of the outer corners' polygon (shoelace)
            for b in range(n_batch):
                area2 = 0.0
                for q in range(4):
                    q2 = (q + 1) % 4
                    area2 += corner_w[0, m0 + q, b] * corner_w[1, m0 + q2, b]
                    area2 -= corner_w[0, m0 + q2, b] * corner_w[1, m0 + q, b]
                ratio = 0.5 * area2 / area0
                table[v, SLOT_AREA, b] = 0.5 + 0.5 * _tanh(4.0 * (ratio - 1.0))
        if voxel_sensors[v, 1]:  # touch, optionally averaged over a window
            for b in range(n_batch):
                touch = max(
                    max(touched[m0, b], touched[m0 + 1, b]),
                    max(touched[m0 + 2, b], touched[m0 + 3, b]),
                )
                if n_touch == 1:
                    table[v, SLOT_TOUCH, b] = touch
                else:
                    touch_hist[v, touch_slot, b] = touch
                    acc = 0.0
                    for k in range(touch_count):
                        acc += touch_hist[v, k, b]
                    table[v, SLOT_TOUCH, b] = acc / touch_count
        if voxel_sensors[v, 2]:  # velocity of the voxel centre in its frame, window-averaged
            for b in range(n_batch):
                cvx = 0.25 * (qvx[m0, b] + qvx[m0 + 1, b] + qvx[m0 + 2, b] + qvx[m0 + 3, b])
                cvy = 0.25 * (qvy[m0, b] + qvy[m0 + 1, b] + qvy[m0 + 2, b] + qvy[m0 + 3, b])
                vel_hist[v, hist_slot, 0, b] = cvx * ux[b] + cvy * uy[b]
                vel_hist[v, hist_slot, 1, b] = -cvx * uy[b] + cvy * ux[b]
            # the window sums, in slot order: robot-innermost (vectorized) for a batch, robot
            # by robot below ROBOT_INNER_MIN, where a loop over one robot per slot costs more
            if n_batch < ROBOT_INNER_MIN:
                for b in range(n_batch):
                    sx = 0.0
                    sy = 0.0
                    for k in range(hist_count):
                        sx += vel_hist[v, k, 0, b]
                        sy += vel_hist[v, k, 1, b]
                    sum_x[b] = sx
                    sum_y[b] = sy
            else:
                sum_x[:] = 0.0
                sum_y[:] = 0.0
                for k in range(hist_count):
                    for b in range(n_batch):
                        sum_x[b] += vel_hist[v, k, 0, b]
                        sum_y[b] += vel_hist[v, k, 1, b]
            for b in range(n_batch):
                table[v, SLOT_VEL_X, b] = 0.5 + 0.5 * _tanh(sum_x[b] / hist_count / 4.0)
                table[v, SLOT_VEL_Y, b] = 0.5 + 0.5 * _tanh(sum_y[b] / hist_count / 4.0)
        if voxel_sensors[v, 3]:  # vision rays from the voxel centre, relative to its x-axis
            for b in range(n_batch):
                cx = vcentre[0, v, b]
                cy = vcentre[1, v, b]
                s = _locate(tx, t_lo[b], t_hi[b], seg[m0, b], cx)
                for r in range(ray_dirs.shape[0]):
                    dx = ux[b] * ray_dirs[r, 0] - uy[b] * ray_dirs[r, 1]
                    dy = uy[b] * ray_dirs[r, 0] + ux[b] * ray_dirs[r, 1]
                    d = _raycast(tx, ty, t_lo[b], t_hi[b], s, cx, cy, dx, dy, vrange)
                    table[v, SLOT_VISION + r, b] = d / vrange
    for b in range(n_batch):
        centre[0, b] /= n_vox
        centre[1, b] /= n_vox
    rows = table.reshape(n_vox * table.shape[1], n_batch)  # row v·n_slots + slot: no division
    for i in range(obs_index.shape[0]):
        row = obs_index[i]
        for b in range(n_batch):
            obs[b, i] = rows[row, b]


@njit(cache=True, error_model="numpy", **jit_cache.WITH_REFCOUNTS)
def member_gaps(state, seg, member_body, member_offset, tx, ty, t_lo, t_hi, radius):
    """Signed distance of each corner-mass disc to the terrain ``[member, robot]`` (< 0: sunk).

    A diagnostic for tests and validation; values above ``radius`` are reported as ``inf``.
    """
    px, py, _vx, _vy, _om, rc, rs = _unpack(state)
    n_mem = member_body.shape[0]
    n_batch = px.shape[1]
    out = np.empty((n_mem, n_batch))
    for b in range(n_batch):
        for m in range(n_mem):
            i = member_body[m]
            ox = member_offset[m, 0]
            oy = member_offset[m, 1]
            mx = px[i, b] + rc[i, b] * ox - rs[i, b] * oy
            my = py[i, b] + rs[i, b] * ox + rc[i, b] * oy
            s = _locate(tx, t_lo[b], t_hi[b], seg[m, b], mx)
            out[m, b] = _terrain_contact(tx, ty, t_lo[b], t_hi[b], s, mx, my, radius, radius)[0]
    return out
