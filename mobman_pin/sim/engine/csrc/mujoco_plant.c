/* The MuJoCo plant's step in C (mobman_pin/sim/mujoco_loop.py): MujocoPlant.step, its state
 * (MujocoPlant._read) and its diagnostics (MujocoPlant.diagnostics), line for line, on MuJoCo's
 * own mjModel and mjData, for the compiled limited loop (limited.c calls `mm_mujoco_step` in
 * place of the ideal plant). Compiled against the headers of the MuJoCo the Python package loads
 * and linked to its library, so that the model, the data and the warning handler are the ones
 * Python holds.
 *
 * A failure is not raised here: the step returns its code (Failure) and keeps what the message
 * needs (the time, the speed, the tilt); Python says it in MujocoPlant's words.
 */
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

enum Failure { OK = 0, RESET = 1, TOO_FAST = 2, TIPPED = 3 };

/* Mirrored by mujoco_loop.py's ctypes Structure (same order). */
typedef struct {
    const mjModel *m;
    mjData *d;
    int substeps, n_base, n_joints, n_wheels; /* MuJoCo steps per control step; ż's base entries; joints = wheels + arm */
    int root_q, root_v, root_body;               /* the chassis' free joint and body */
    const int *qadr, *vadr, *act;                /* (n_joints) each joint's qpos, qvel, actuator */
    double dt, max_speed, max_tilt;
    /* the diagnostics: tyres and supports, the floor, the arm-body pairs */
    int floor, n_geoms, n_supports, n_self, n_slip;
    const int *geom_wheel;         /* (n_geoms) the wheel of each geom, -1 - k for support k, or -2^30 */
    const int *self_a, *self_b;    /* (n_self) the geom pairs whose contacts are counted */
    const int *self_kind;          /* (n_self) 0: a self-contact, 1: a world contact */
    /* ż's base entries (n_base) and the slip (n_slip) as maps of the chassis' twist and the wheels'
     * rates [v_x, v_y, ω, θ̇_1 … θ̇_nw], row-major (the geometry's base_velocity_map, slip_map) */
    const double *base_map, *slip_map;
    double *diagnostics;           /* (steps × n_diag) the record, one row after each step */
    double *scratch;               /* (3 (n_wheels + n_supports)) the contact forces summed */
    int n_diag, row;               /* its width, and the next row written */
    /* the state between steps, and the failure's values */
    double yaw, time, speed, tilt;
    int failure;
} MjPlant;

static double yaw_of(const double *quat)
{
    double w = quat[0], qx = quat[1], qy = quat[2], qz = quat[3];
    return atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
}

static double tilt_of(const MjPlant *p)
{
    const double *qp = p->d->qpos + p->root_q;
    double qx = qp[4], qy = qp[5];
    double zz = 1.0 - 2.0 * (qx * qx + qy * qy);
    return acos(fmax(-1.0, fmin(1.0, zz)));
}

/* out (n) = A (n × (3 + nw), row-major) [twist; the wheels' rates qvel[vadr[0 … nw − 1]]]. */
static void affine_of_motion(const double *A, int n, int nw, const double *tw, const double *qvel,
                             const int *vadr, double *out)
{
    for (int i = 0; i < n; i++) {
        const double *a = A + i * (3 + nw);
        double acc = 0.0;
        for (int k = 0; k < 3; k++) acc += a[k] * tw[k];
        for (int k = 0; k < nw; k++) acc += a[3 + k] * qvel[vadr[k]];
        out[i] = acc;
    }
}

/* The package's (q, ż) of MuJoCo's state into x (MujocoPlant._read). */
static void read_state(MjPlant *p, double *x)
{
    const mjData *d = p->d;
    const double *qp = d->qpos + p->root_q, *bv = d->qvel + p->root_v;
    p->yaw += remainder(yaw_of(qp + 3) - p->yaw, 2.0 * M_PI); /* unwrapped between steps */
    int nq = 3 + p->n_joints, nj = p->n_joints, nw = p->n_wheels;
    x[0] = qp[0], x[1] = qp[1], x[2] = p->yaw;
    for (int j = 0; j < nj; j++) x[3 + j] = d->qpos[p->qadr[j]];
    double *dz = x + nq, c = cos(p->yaw), s = sin(p->yaw);
    const double *R = d->xmat + 9 * p->root_body;
    /* the chassis twist in its heading frame, then ż's base entries of it and the wheels' rates */
    double tw[3] = {c * bv[0] + s * bv[1], -s * bv[0] + c * bv[1], R[6] * bv[3] + R[7] * bv[4] + R[8] * bv[5]};
    affine_of_motion(p->base_map, p->n_base, nw, tw, d->qvel, p->vadr, dz);
    for (int j = nw; j < nj; j++) dz[p->n_base + j - nw] = d->qvel[p->vadr[j]]; /* the arm's rates */
}

/* The diagnostics row (MujocoPlant.diagnostics): ground_forces (n_wheels × 3), support_loads
 * (n_supports), slip (n_slip), tilt, lift_off (n_wheels), self_contacts, world_contacts. The state at
 * x. */
void mm_mujoco_diagnostics(const MjPlant *p, const double *x, double *row)
{
    const mjModel *m = p->m;
    const mjData *d = p->d;
    int nw = p->n_wheels, ns = p->n_supports;
    (void)x; /* the state: the slip reads MuJoCo's own rates */
    double *tyres = p->scratch, *supports = tyres + 3 * nw, f6[6];
    memset(tyres, 0, sizeof(double) * 3 * (nw + ns));
    for (int i = 0; i < d->ncon; i++) {
        const mjContact *c = d->contact + i;
        int g1 = c->geom[0], g2 = c->geom[1];
        if (g1 != p->floor && g2 != p->floor) continue;
        int other = g1 == p->floor ? g2 : g1;
        if (other < 0 || other >= p->n_geoms) continue;
        int slot = p->geom_wheel[other];
        if (slot < -(1 << 29)) continue;
        mj_contactForce(m, d, i, f6);
        double sign = other == g1 ? -1.0 : 1.0, *f = slot >= 0 ? tyres + 3 * slot : supports + 3 * (-1 - slot);
        for (int k = 0; k < 3; k++) /* frame's rows: normal (geom 1 to 2), tangents; world frame */
            f[k] += sign * (c->frame[k] * f6[0] + c->frame[3 + k] * f6[1] + c->frame[6 + k] * f6[2]);
    }
    double cy = cos(p->yaw), sy = sin(p->yaw), *out = row;
    for (int i = 0; i < nw; i++) { /* in the platform frame */
        const double *t = tyres + 3 * i;
        out[3 * i] = cy * t[0] + sy * t[1];
        out[3 * i + 1] = -sy * t[0] + cy * t[1];
        out[3 * i + 2] = t[2];
    }
    double *loads = out + 3 * nw, *slip = loads + ns;
    for (int k = 0; k < ns; k++) loads[k] = supports[3 * k + 2];
    const double *bv = d->qvel + p->root_v, *R = d->xmat + 9 * p->root_body, *w = bv + 3;
    double vb[3];
    for (int a = 0; a < 3; a++) vb[a] = R[a] * bv[0] + R[3 + a] * bv[1] + R[6 + a] * bv[2]; /* Rᵀ v */
    double tw[3] = {vb[0], vb[1], w[2]}; /* the rolling constraints' residual, chassis frame */
    affine_of_motion(p->slip_map, p->n_slip, nw, tw, d->qvel, p->vadr, slip);
    double *rest = slip + p->n_slip;
    rest[0] = tilt_of(p);
    for (int i = 0; i < nw; i++) rest[1 + i] = out[3 * i + 2] <= 0.0 ? 1.0 : 0.0;
    int touching[2] = {0, 0}; /* self-contacts, world contacts */
    for (int i = 0; i < d->ncon; i++) {
        int g1 = d->contact[i].geom[0], g2 = d->contact[i].geom[1];
        for (int k = 0; k < p->n_self; k++)
            if ((g1 == p->self_a[k] && g2 == p->self_b[k]) || (g1 == p->self_b[k] && g2 == p->self_a[k])) {
                touching[p->self_kind[k]]++;
                break;
            }
    }
    rest[1 + nw] = touching[0];
    rest[2 + nw] = touching[1];
}

/* The state after reset (MujocoPlant.reset has placed and settled the robot): x's (q, ż). */
void mm_mujoco_read(MjPlant *p, double *x) { read_state(p, x); }

/* One control step under the actuators' torques T (MujocoPlant.step): x's (q, ż) updated, a
 * diagnostics row recorded; returns OK or the failure (its values kept in p). */
int mm_mujoco_step(void *ctx, const double *T, double *x)
{
    MjPlant *p = ctx;
    const mjModel *m = p->m;
    mjData *d = p->d;
    for (int j = 0; j < p->n_joints; j++) d->ctrl[p->act[j]] = T[j];
    for (int k = 0; k < p->substeps; k++) {
        double before = d->time;
        mj_step(m, d);
        if (!(d->time > before)) return p->failure = RESET;
    }
    p->time += p->dt;
    double speed = 0.0;
    int finite = 1;
    for (int i = 0; i < m->nv; i++) {
        double v = fabs(d->qvel[i]);
        finite &= isfinite(v) != 0;
        speed = v > speed ? v : speed;
    }
    p->speed = finite ? speed : NAN;
    if (!finite || speed > p->max_speed) return p->failure = TOO_FAST;
    p->tilt = tilt_of(p);
    if (p->tilt > p->max_tilt) return p->failure = TIPPED;
    read_state(p, x);
    if (p->diagnostics) mm_mujoco_diagnostics(p, x, p->diagnostics + (long)p->row++ * p->n_diag);
    return OK;
}
