/* The fast engine's limited step: the traced command, the qp mechanism's two strict-priority QPs
 * under the constraint stack (with its relaxation by priority), and the traced plant, in one C
 * loop over the control steps (mobman_pin/sim/engine/limited_loop.py).
 *
 * This is QPLimiter.limit (mobman_pin/control/limits.py) step for step, on data the traced
 * function `mobman_limited` computes (the law's torque, the metric, the task's rows, the stack's
 * normalized rows); the QPs are solved by qp.c. Whatever the Python limiter would do beyond the
 * common path — a QP that fails, limits that cannot hold under the fallback "raise", a slack that
 * cannot be computed — ends the loop at that step with status DEFER: the runner does that step in
 * Python (the very QPLimiter) and comes back.
 *
 * Matrices are column-major.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mobman_layout.h" /* Spec and Collision, generated (mobman_pin/sim/engine/c_layout.py) */

typedef long long int casadi_int;
typedef double casadi_real;

int mm_qp(int n, const double *H, const double *f, int nc, int meq, const double *N, const double *b,
          double *x, double *w, int *iw);
long mm_qp_work(int n, int nc);
long mm_qp_iwork(int n, int nc);
int mm_cholesky(int n, const double *H, double *L);

int mobman_limited(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int mobman_limited_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int mobman_plant(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int mobman_plant_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
/* the plant with its own first stage (a plant that is not the controller's model), if compiled in */
__attribute__((weak)) int mobman_plant_own(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
                                           int mem);
__attribute__((weak)) int mobman_plant_own_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw,
                                                casadi_int *sz_w);

int mm_collision_rows(const Collision *c, const double *slots, int h, const double *dz, const double *Minv,
                      const double *CG, const double *A, int n, double *G, int ld, int row0, double *g,
                      double *min_distance, double *scratch);

enum { RELAX = 0, RAISE = 1, CLIP = 2 };
enum { QP = 0, SCALE = 1, NO_LIMITER = 2 }; /* limited.py's Mechanism */
enum { DONE = 0, DEFER = 1, BAD_TORQUE = 2, BAD_STATE = 3, PLANT_FAILED = 4 };

/* Spec, what the loop needs to know: generated from c_layout.py's SPEC_FIELDS. */

/* The stack's rows at one step: G (k × n, leading dimension ld), their bounds, priorities, limits. */
typedef struct {
    int k, ld;
    const double *G, *h;
    const int *priority, *owner;
} Rows;

typedef struct {
    double *w; /* mm_qp's */
    int *iw;
    double *H, *f, *N, *b, *x;          /* the QP being built (level 1, 2 or a slack QP) */
    double *H1, *f1, *P, *Pf, *JMi, *tau1, *bounds, *loose, *tmp, *tmp2, *eig;
    double *G_all, *h_all, *scratch; /* the rows with self-collision's (k + n_pairs) */
    int *priority_all, *owner_all;
} Work;

/* Eigenvalues of a symmetric n × n S, ascending (cyclic Jacobi; a copy is rotated). */
static void eigenvalues(int n, const double *S, double *a, double *out)
{
    memcpy(a, S, sizeof(double) * n * n);
    for (int sweep = 0; sweep < 60; sweep++) {
        double off = 0.0, diag = 0.0;
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double v = a[i + j * n] * a[i + j * n];
                if (i == j) diag += v;
                else off += v;
            }
        if (off <= 1e-32 * diag || off == 0.0) break;
        for (int p = 0; p < n - 1; p++)
            for (int q = p + 1; q < n; q++) {
                double apq = a[p + q * n];
                if (apq == 0.0) continue;
                double theta = (a[q + q * n] - a[p + p * n]) / (2.0 * apq);
                double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; k++) { /* columns p, q */
                    double akp = a[k + p * n], akq = a[k + q * n];
                    a[k + p * n] = c * akp - s * akq;
                    a[k + q * n] = s * akp + c * akq;
                }
                for (int k = 0; k < n; k++) { /* rows p, q */
                    double apk = a[p + k * n], aqk = a[q + k * n];
                    a[p + k * n] = c * apk - s * aqk;
                    a[q + k * n] = s * apk + c * aqk;
                }
            }
    }
    for (int i = 0; i < n; i++) out[i] = a[i + i * n];
    for (int i = 1; i < n; i++) /* insertion sort */
        for (int j = i; j > 0 && out[j] < out[j - 1]; j--) {
            double t = out[j];
            out[j] = out[j - 1], out[j - 1] = t;
        }
}

/* P itself if positive definite beyond 1e-9 trace/n, else shifted to be (limits.py's _positive_definite). */
static void positive_definite(int n, double *P, Work *W)
{
    double tr = 0.0;
    for (int i = 0; i < n; i++) tr += P[i + i * n];
    double floor_ = 1e-9 * tr / n;
    memcpy(W->tmp, P, sizeof(double) * n * n);
    for (int i = 0; i < n; i++) W->tmp[i + i * n] -= floor_;
    if (!mm_cholesky(n, W->tmp, W->tmp2)) return; /* λ_min > floor */
    eigenvalues(n, P, W->tmp, W->eig);
    double lam = W->eig[0];
    if (lam > floor_) return;
    for (int i = 0; i < n; i++) P[i + i * n] += floor_ - lam;
}

/* Whether T is in the box and G T ≤ bounds (rows with a finite bound). */
static int admissible(const Spec *s, const double *T, const Rows *R, const double *bounds)
{
    for (int j = 0; j < s->n; j++)
        if (!(fabs(T[j]) <= s->lim[j])) return 0;
    for (int i = 0; i < R->k; i++) {
        double g = 0.0;
        for (int j = 0; j < s->n; j++) g += R->G[i + (long)j * R->ld] * T[j];
        if (!(g <= bounds[i])) return 0;
    }
    return 1;
}

/* Append the box and the rows i with use(i) and a finite bound to the constraints in normal form
 * (N_iᵀ x ≥ b_i) after the first nc; returns the new count. nv: variables (≥ n). */
static int add_box_and_rows(const Spec *s, Work *W, int nv, int nc, const Rows *R, const double *bounds,
                            const int *use, const double *slack_col)
{
    int n = s->n;
    for (int sign = 1; sign >= -1; sign -= 2)
        for (int j = 0; j < n; j++, nc++) {
            double *col = W->N + (long)nc * nv;
            memset(col, 0, sizeof(double) * nv);
            col[j] = sign;
            W->b[nc] = -s->lim[j];
        }
    for (int i = 0; i < R->k; i++) {
        if (use && !use[i]) continue;
        if (!isfinite(bounds[i])) continue;
        double *col = W->N + (long)nc * nv;
        memset(col, 0, sizeof(double) * nv);
        for (int j = 0; j < n; j++) col[j] = -R->G[i + (long)j * R->ld];
        if (slack_col && slack_col[i] >= 0) col[n + (int)slack_col[i]] = 1.0;
        W->b[nc++] = -bounds[i];
    }
    return nc;
}

/* relax(): bounds the torques can meet, the lowest priorities relaxed first. 0, or -1 (defer). */
static int relax(const Spec *s, Work *W, const Rows *R, double *out, int *relaxed)
{
    int n = s->n, k = R->k;
    const int *priority = R->priority;
    memcpy(out, R->h, sizeof(double) * k);
    *relaxed = 0;
    int done = 0; /* priorities are small positive ints: walk them in order */
    for (int p = 1; done < k; p++) {
        int ks = 0;
        for (int i = 0; i < k; i++) ks += priority[i] == p;
        if (!ks) continue;
        done += ks;
        int nv = n + ks;
        int *use = W->iw; /* hard rows: a higher priority */
        double *col = W->tmp2; /* each soft row's slack variable, or -1 */
        for (int i = 0, j = 0; i < k; i++) {
            use[i] = priority[i] <= p;
            col[i] = priority[i] == p ? j++ : -1;
        }
        memset(W->H, 0, sizeof(double) * nv * nv);
        for (int j = 0; j < nv; j++) W->H[j + (long)j * nv] = j < n ? 1e-9 : 1.0;
        memset(W->f, 0, sizeof(double) * nv);
        int nc = add_box_and_rows(s, W, nv, 0, R, out, use, col);
        if (mm_qp(nv, W->H, W->f, nc, 0, W->N, W->b, W->x, W->w, W->iw + k) != 0) return -1;
        for (int i = 0; i < k; i++) {
            if (priority[i] != p) continue;
            double sl = W->x[n + (int)col[i]];
            if (sl > 1e-9) {
                if (!*relaxed) *relaxed = p;
                out[i] += sl + 1e-9 * (1.0 + fabs(out[i]));
            }
        }
    }
    return 0;
}

static void record_active(const Spec *s, const Rows *R, const double *bounds, const double *T, double *active)
{
    for (int l = 0; l < s->nlim; l++) active[l] = 0.0;
    for (int i = 0; i < R->k; i++) {
        double g = 0.0;
        for (int j = 0; j < s->n; j++) g += R->G[i + (long)j * R->ld] * T[j];
        if (g >= bounds[i] - 1e-9 * (1.0 + fabs(bounds[i]))) active[R->owner[i]] = 1.0;
    }
}

static void clip(const Spec *s, double *T)
{
    for (int j = 0; j < s->n; j++) T[j] = T[j] > s->lim[j] ? s->lim[j] : (T[j] < -s->lim[j] ? -s->lim[j] : T[j]);
}

/* The metric of both levels in the QP's variables: P (pd), Pf = P τ_law, and J M⁻¹ (m × n);
 * in T on an over-actuated base (Aᵀ P A + δ (I − A⁺A), Aᵀ Pf, J M⁻¹ A). */
static void metric(const Spec *s, Work *W, const double *d)
{
    int n = s->n, h = s->h, m = s->m;
    double *P = W->P;
    memcpy(P, d + s->o_P, sizeof(double) * h * h);
    positive_definite(h, P, W);
    const double *tau = d + s->o_tau;
    double *Ptau = W->f; /* scratch */
    for (int i = 0; i < h; i++) {
        double v = 0.0;
        for (int j = 0; j < h; j++) v += P[i + j * h] * tau[j];
        Ptau[i] = v;
    }
    if (!s->A) {
        memcpy(W->JMi, d + s->o_JMi, sizeof(double) * m * h);
        memcpy(W->Pf, Ptau, sizeof(double) * h);
        return;
    }
    const double *A = s->A, *Jh = d + s->o_JMi;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < n; j++) {
            double v = 0.0;
            for (int l = 0; l < h; l++) v += Jh[i + l * m] * A[l + j * h];
            W->JMi[i + j * m] = v;
        }
    for (int j = 0; j < n; j++) {
        double v = 0.0;
        for (int l = 0; l < h; l++) v += A[l + j * h] * Ptau[l];
        W->Pf[j] = v;
    }
    double *PA = W->tmp2, *AtPA = W->H;
    for (int i = 0; i < h; i++)
        for (int j = 0; j < n; j++) {
            double v = 0.0;
            for (int l = 0; l < h; l++) v += P[i + l * h] * A[l + j * h];
            PA[i + j * h] = v;
        }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double v = 0.0;
            for (int l = 0; l < h; l++) v += A[l + i * h] * PA[l + j * h];
            AtPA[i + j * n] = v;
        }
    eigenvalues(n, AtPA, W->tmp, W->eig);
    double delta = s->internal_weight * W->eig[n - h];
    for (int i = 0; i < n * n; i++) P[i] = AtPA[i] + delta * s->internal[i];
}

/* QPLimiter.limit on one step's data d: 0 (the law's torque, admissible), 1 (limited), or -1
 * (defer the step to Python). T, the highest relaxed priority, the limits with an active row. */
static int limit(const Spec *s, Work *W, const double *d, const Rows *R, double *T, int *relaxed, double *active,
                 int *clipped)
{
    int n = s->n, h = s->h, m = s->m, k = R->k;
    const double *hb = R->h, *Tlaw = d + s->o_Tlaw;
    double *bounds = W->bounds;
    *relaxed = 0;
    if (admissible(s, Tlaw, R, hb)) {
        memcpy(T, Tlaw, sizeof(double) * n);
        record_active(s, R, hb, T, active);
        return 0;
    }
    metric(s, W, d);
    const double *JMi = W->JMi, *P = W->P, *bv = d + s->o_b;
    double tr = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double v = 0.0;
            for (int l = 0; l < m; l++) v += JMi[l + i * m] * JMi[l + j * m];
            W->H1[i + j * n] = v;
            tr += i == j ? v : 0.0;
        }
    double eps = 1e-9 * tr / h;
    for (int i = 0; i < n * n; i++) W->H1[i] += eps * P[i];
    for (int j = 0; j < n; j++) {
        double v = 0.0;
        for (int l = 0; l < m; l++) v += JMi[l + j * m] * bv[l];
        W->f1[j] = v + eps * W->Pf[j];
    }
    memcpy(bounds, hb, sizeof(double) * k);
    int nc = add_box_and_rows(s, W, n, 0, R, bounds, NULL, NULL);
    if (mm_qp(n, W->H1, W->f1, nc, 0, W->N, W->b, W->tau1, W->w, W->iw) != 0) {
        if (k == 0 || s->fallback == RAISE) return -1;
        if (s->fallback == RELAX) {
            if (relax(s, W, R, bounds, relaxed)) return -1;
        } else {
            ++*clipped;
            for (int i = 0; i < k; i++) bounds[i] = INFINITY;
        }
        nc = add_box_and_rows(s, W, n, 0, R, bounds, NULL, NULL);
        if (mm_qp(n, W->H1, W->f1, nc, 0, W->N, W->b, W->tau1, W->w, W->iw) != 0) return -1;
    }
    clip(s, W->tau1);
    /* level 2: J M⁻¹ T = J M⁻¹ T₁ and the rows loosened by the solver's tolerance */
    int neq = m;
    for (int i = 0; i < m; i++) {
        double v = 0.0;
        for (int j = 0; j < n; j++) {
            W->N[j + (long)i * n] = JMi[i + j * m];
            v += JMi[i + j * m] * W->tau1[j];
        }
        W->b[i] = v;
    }
    for (int i = 0; i < k; i++) W->loose[i] = bounds[i] + 1e-7 * (1.0 + fabs(bounds[i]));
    nc = add_box_and_rows(s, W, n, neq, R, W->loose, NULL, NULL);
    if (mm_qp(n, P, W->Pf, nc, neq, W->N, W->b, T, W->w, W->iw) != 0) return -1;
    clip(s, T);
    record_active(s, R, bounds, T, active);
    return 1;
}

/* largest_admissible_scale: the largest s in [0, 1] with |a + s d| ≤ lim, given |a| ≤ lim. */
static double largest_scale(int n, const double *a, const double *d, const double *lim)
{
    double s = 1.0;
    for (int i = 0; i < n; i++) {
        if (d[i] > 0.0) {
            double t = (lim[i] - a[i]) / d[i];
            s = t < s ? t : s;
        } else if (d[i] < 0.0) {
            double t = (-lim[i] - a[i]) / d[i];
            s = t < s ? t : s;
        }
    }
    return s > 0.0 ? s : 0.0;
}

static int in_box(const Spec *s, const double *T)
{
    for (int j = 0; j < s->n; j++)
        if (!(fabs(T[j]) <= s->lim[j])) return 0;
    return 1;
}

/* ScaleLimiter.limit: 0 (the law's torque), 1 (scaled), -1 (the bias forces alone are not
 * admissible under "raise": the step is Python's, which raises). */
static int scale_limit(const Spec *s, const double *d, double *T, double *tmp)
{
    int n = s->n;
    const double *Tlaw = d + s->o_Tlaw, *CG = d + s->o_CGa, *ff = d + s->o_ff, *fb = d + s->o_fb, *N = d + s->o_N;
    if (in_box(s, Tlaw)) {
        memcpy(T, Tlaw, sizeof(double) * n);
        return 0;
    }
    double *base = tmp, *dd = tmp + n;
    for (int j = 0; j < n; j++) base[j] = ff[j] + fb[j];
    const double *a, *dir;
    if (in_box(s, base)) a = base, dir = N;
    else if (in_box(s, ff)) a = ff, dir = fb;
    else if (in_box(s, CG)) {
        for (int j = 0; j < n; j++) dd[j] = ff[j] - CG[j];
        a = CG, dir = dd;
    } else if (s->fallback == CLIP) {
        memcpy(T, CG, sizeof(double) * n);
        clip(s, T);
        return 1;
    } else
        return -1;
    double k = largest_scale(n, a, dir, s->lim);
    for (int j = 0; j < n; j++) T[j] = a[j] + k * dir[j];
    clip(s, T);
    return 1;
}

/* The loop's workspace (one block, freed by the caller). */
static Work *work_new(const Spec *s)
{
    int n = s->n, h = s->h, k = s->k + s->n_pairs, m = s->m;
    int g = n > h ? n : h, nv = n + k, nc = m + 2 * n + k;
    long sizes[] = {(long)nv * nv, nv, (long)nv * nc, nc, nv, (long)n * n, n, (long)g * g, g,
                    (long)m * g, n, k, k, (long)g * g + k, (long)g * g + k, g, mm_qp_work(nv, nc),
                    (long)k * n, k, 4L * h};
    int count = sizeof sizes / sizeof sizes[0];
    long total = 0;
    for (int i = 0; i < count; i++) total += sizes[i];
    Work *W = calloc(1, sizeof(Work));
    double *mem = calloc(total + 1, sizeof(double));
    int *imem = calloc(mm_qp_iwork(nv, nc) + 3 * k + 1, sizeof(int));
    if (!W || !mem || !imem) {
        free(W), free(mem), free(imem);
        return NULL;
    }
    double **slots[] = {&W->H, &W->f, &W->N, &W->b, &W->x, &W->H1, &W->f1, &W->P, &W->Pf,
                        &W->JMi, &W->tau1, &W->bounds, &W->loose, &W->tmp, &W->tmp2, &W->eig, &W->w,
                        &W->G_all, &W->h_all, &W->scratch};
    for (int i = 0; i < count; i++) *slots[i] = mem, mem += sizes[i];
    W->iw = imem;
    W->priority_all = imem + mm_qp_iwork(nv, nc) + k;
    W->owner_all = W->priority_all + k;
    for (int i = 0; i < k; i++) {
        W->priority_all[i] = i < s->k ? s->priority[i] : s->collision_priority;
        W->owner_all[i] = i < s->k ? s->owner[i] : s->collision_owner;
    }
    return W;
}

/* The step's rows: the traced stack's, and self-collision's near pairs after them. 0, or -1
 * (a pair overlaps: the step is Python's). */
static int step_rows(const Spec *s, Work *W, const double *d, const double *dz, Rows *R, double *min_distance)
{
    *R = (Rows){s->k, s->k, d + s->o_G, d + s->o_hb, s->priority, s->owner};
    if (!s->collision) return 0;
    int k = s->k, ld = s->k + s->n_pairs;
    for (int j = 0; j < s->n; j++)
        for (int i = 0; i < k; i++) W->G_all[i + (long)j * ld] = R->G[i + (long)j * k];
    memcpy(W->h_all, R->h, sizeof(double) * k);
    int kc = mm_collision_rows(s->collision, d + s->o_slots, s->h, dz, d + s->o_Minv, d + s->o_CG, s->A, s->n,
                               W->G_all, ld, k, W->h_all, min_distance, W->scratch);
    if (kc < 0) return -1;
    *R = (Rows){k + kc, ld, W->G_all, W->h_all, W->priority_all, W->owner_all};
    return 0;
}

static void work_free(Work *W)
{
    if (!W) return;
    free(W->H), free(W->iw), free(W);
}

/* Run up to `steps` control steps from x (nx: [q, ż, k, p]; updated to the state reached), each
 * recorded as one row of `record` (steps × n_row, row-major), carrying `obs` ([the observer's
 * state (n_obs) | the torque applied over the last period (n)]); `plant_last`: step the plant after
 * the last one. Returns the steps recorded; *status says why it stopped (DONE, DEFER: the next
 * step is Python's, BAD_TORQUE: the next step's torque (or the law's) is not finite, BAD_STATE: the state after
 * the last recorded step is not finite, PLANT_FAILED: the plant_step after the last recorded
 * step failed); *clipped counts the steps whose stack was dropped. */
int mobman_limited_roll(const Spec *s, double *x, double *obs, int steps, int plant_last, double *record,
                        int *status, int *clipped)
{
    casadi_int a1, r1, i1, w1, a2, r2, i2, w2;
    int own = s->p_plant != NULL;
    if (own && !mobman_plant_own) {
        *status = DEFER;
        return 0;
    }
    mobman_limited_work(&a1, &r1, &i1, &w1);
    (own ? mobman_plant_own_work : mobman_plant_work)(&a2, &r2, &i2, &w2);
    long na = a1 > a2 ? a1 : a2, nr = r1 > r2 ? r1 : r2, ni = i1 > i2 ? i1 : i2, nw = w1 > w2 ? w1 : w2;
    const casadi_real **arg = calloc(na + 1, sizeof(*arg));
    casadi_real **res = calloc(nr + 1, sizeof(*res));
    casadi_int *iw = calloc(ni + 1, sizeof(*iw));
    casadi_real *cw = calloc(nw + 1, sizeof(*cw));
    double *d = calloc(s->n_out + 1, sizeof(double)), *ddz = calloc(2 * s->h + 1, sizeof(double));
    double *ddzp = ddz + s->h, *xn = calloc(s->nqh + s->h + 1, sizeof(double));
    double *xp = own ? calloc(s->nqh + 1 + s->n_p, sizeof(double)) : x; /* [q, ż, k, p_plant] */
    if (own && xp) memcpy(xp + s->nqh + 1, s->p_plant, sizeof(double) * s->n_p);
    Work *W = work_new(s);
    int done = 0;
    *status = DONE;
    if (!arg || !res || !iw || !cw || !d || !ddz || !xn || !xp || !W) {
        *status = DEFER;
        goto out;
    }
    int n = s->n, h = s->h, m = s->m, nqh = s->nqh;
    for (; done < steps; done++) {
        double *row = record + (long)done * s->n_row, *T = row + nqh, *Tlaw = T + n, *flags = Tlaw + n;
        arg[0] = x, arg[1] = obs, res[0] = d;
        mobman_limited(arg, res, iw, cw, 0);
        int relaxed = 0, r = -1;
        Rows R;
        double min_distance[MAX_GROUPS];
        if (s->mechanism == NO_LIMITER) /* the law's torque, allocated */
            memcpy(T, d + s->o_Tlaw, sizeof(double) * s->n), r = 0;
        else if (s->mechanism == SCALE)
            r = scale_limit(s, d, T, W->tmp);
        else if (!step_rows(s, W, d, x + (nqh - h), &R, min_distance))
            r = limit(s, W, d, &R, T, &relaxed, flags + 3, clipped);
        if (r < 0) {
            *status = DEFER;
            break;
        }
        int finite = 1; /* the law's torque too: a limiter's clamp may hide a NaN command */
        for (int j = 0; j < n; j++) finite &= isfinite(T[j]) && isfinite(d[s->o_Tlaw + j]);
        if (!finite) {
            *status = BAD_TORQUE;
            break;
        }
        memcpy(row, x, sizeof(double) * nqh);
        memcpy(Tlaw, d + s->o_Tlaw, sizeof(double) * n);
        memcpy(obs + s->n_obs, T, sizeof(double) * n); /* carried: the torque applied over this period */
        /* z̈ = M⁻¹ (A T − C − G), and the task error it leaves, ‖J z̈ + J̇ż − u_T‖ (C + G compensated
         * by the observer's estimate: the controller's prediction); the plant's first stage has
         * the model's own C + G */
        const double *Minv = d + s->o_Minv, *CG = d + s->o_CG, *CGp = d + s->o_CGp, *J = d + s->o_J;
        double *gen = xn, *genp = xn + h; /* scratch */
        for (int i = 0; i < h; i++) {
            double v = 0.0;
            if (s->A)
                for (int j = 0; j < n; j++) v += s->A[i + j * h] * T[j];
            else
                v = T[i];
            gen[i] = v - CG[i];
            genp[i] = v - CGp[i];
            if (s->n_obs) obs[s->o_obs_tau + i] = v; /* the torque applied until the next measurement */
        }
        for (int i = 0; i < h; i++) {
            double v = 0.0, vp = 0.0;
            for (int j = 0; j < h; j++) v += Minv[i + j * h] * gen[j], vp += Minv[i + j * h] * genp[j];
            ddz[i] = v, ddzp[i] = vp;
        }
        double e2 = 0.0;
        for (int i = 0; i < m; i++) {
            double v = d[s->o_Jdz + i] - d[s->o_uT + i];
            for (int j = 0; j < h; j++) v += J[i + j * m] * ddz[j];
            e2 += v * v;
        }
        flags[0] = r, flags[1] = sqrt(e2), flags[2] = relaxed;
        if (s->n_obs) { /* the observer's next state, with the torque just applied */
            const double *nxt = d + s->o_obs;
            for (int j = 0; j < s->n_obs; j++)
                if (j < s->o_obs_tau || j >= s->o_obs_tau + h) obs[j] = nxt[j];
        }
        memcpy(flags + 3 + s->nlim, d + s->o_extra, sizeof(double) * s->n_extra);
        if (s->collision)
            for (int gi = 0; gi < s->collision->n_groups; gi++) flags[3 + s->nlim + s->n_extra + gi] = min_distance[gi];
        if (done == steps - 1 && !plant_last) {
            done++;
            break;
        }
        if (s->plant_step) {
            if (s->plant_step(s->plant_ctx, T, x)) {
                x[nqh] += 1.0;
                *status = PLANT_FAILED;
                done++;
                break;
            }
            memcpy(xn, x, sizeof(double) * nqh);
        } else {
            if (own) memcpy(xp, x, sizeof(double) * (s->nqh + 1));
            arg[0] = xp, arg[1] = T, arg[2] = ddzp, res[0] = xn;
            (own ? mobman_plant_own : mobman_plant)(arg, res, iw, cw, 0);
        }
        for (int j = 0; j < nqh; j++) finite &= isfinite(xn[j]) != 0;
        memcpy(x, xn, sizeof(double) * nqh);
        x[nqh] += 1.0; /* the step index k */
        if (!finite) {
            *status = BAD_STATE;
            done++;
            break;
        }
    }
out:
    if (own) free(xp);
    free(arg), free(res), free(iw), free(cw), free(d), free(ddz), free(xn);
    work_free(W);
    return done;
}
