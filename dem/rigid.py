"""Rigid-body kinematics in Taichi: unit quaternions (w, x, y, z) and the free rotation.

The free rotation uses the symmetric splitting of Dullweber, Reich and Leimkuhler (1997,
"NO_SQUISH"): the rigid body's kinetic energy is split into one term per principal axis,
and the exact flow of each term — a rotation about that body axis at Lb_k / I_k — is
composed as x/2, y/2, z, y/2, x/2. Each sub-flow is exact, so the scheme is symplectic,
time-reversible, keeps the world angular momentum of a torque-free body exactly and its
energy to O(dt²) without drift; the quaternion stays unit up to round-off.
"""
import taichi as ti


@ti.func
def quat_mul(a, b):
    """Hamilton product a ⊗ b of two quaternions (w, x, y, z)."""
    return ti.Vector([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                      a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                      a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                      a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])


@ti.func
def quat_matrix(q):
    """Rotation matrix (body → world) of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.Matrix([[1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
                      [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
                      [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)]])


@ti.func
def _about_axis(q, lb, k: ti.template(), h, inv_inertia):
    """Exact flow of Lb_k²/(2 I_k) for time h: the body turns by φ = h Lb_k / I_k about its
    axis k, so the body-frame angular momentum turns by −φ about that axis."""
    phi = h * lb[k] * inv_inertia[k]
    c = ti.cos(phi)
    s = ti.sin(phi)
    a = ti.static((k + 1) % 3)
    b = ti.static((k + 2) % 3)
    out = lb
    out[a] = c * lb[a] + s * lb[b]
    out[b] = -s * lb[a] + c * lb[b]
    half = 0.5 * phi
    r = ti.Vector([ti.cos(half), 0.0, 0.0, 0.0])
    r[k + 1] = ti.sin(half)
    return quat_mul(q, r), out


@ti.func
def free_rotation(q, L, inv_inertia, dt):
    """Orientation after a torque-free rotation of dt (s) with world angular momentum L
    (kg·m²/s) and principal inverse moments inv_inertia (1/(kg·m²)) about body x, y, z."""
    lb = quat_matrix(q).transpose() @ L
    q1, lb1 = _about_axis(q, lb, 0, 0.5 * dt, inv_inertia)
    q2, lb2 = _about_axis(q1, lb1, 1, 0.5 * dt, inv_inertia)
    q3, lb3 = _about_axis(q2, lb2, 2, dt, inv_inertia)
    q4, lb4 = _about_axis(q3, lb3, 1, 0.5 * dt, inv_inertia)
    q5, lb5 = _about_axis(q4, lb4, 0, 0.5 * dt, inv_inertia)
    return q5.normalized()


@ti.func
def world_angular_velocity(q, L, inv_inertia):
    """ω (rad/s, world) = R I⁻¹ Rᵀ L for a body with orientation q and momentum L."""
    R = quat_matrix(q)
    return R @ (inv_inertia * (R.transpose() @ L))
