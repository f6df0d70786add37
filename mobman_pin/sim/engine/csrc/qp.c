/* A dense strictly convex QP: the dual active-set method of Goldfarb and Idnani (Math. Prog. 27,
 * 1983), written for the fast engine's limited step (mobman_pin/sim/engine/limited_loop.py).
 *
 *     min ½ xᵀ H x − fᵀ x    s.t.  N_iᵀ x = b_i  (i < meq),   N_iᵀ x ≥ b_i  (meq ≤ i < nc)
 *
 * H is factored once, H = L Lᵀ; in y = Lᵀ x the objective is ½‖y − L⁻¹f‖² and constraint i has
 * the normal L⁻¹ N_i. The active normals are kept as Q R by Gram-Schmidt with one
 * reorthogonalization ("twice is enough"): appending a constraint is one projection, dropping
 * one rebuilds the factors (the sets here have at most n ≤ 20 members). Equalities are added
 * first and never dropped; then the most violated inequality is added, dropping the active
 * inequalities whose multipliers would turn negative, until none is violated (by more than
 * FEASIBLE relative to 1 + |b_i|): at that point x is the exact optimum, as quadprog's.
 *
 * All matrices are column-major (CasADi's layout): A[i + j * rows].
 */
#include <math.h>
#include <string.h>

#define QP_OK 0
#define QP_INFEASIBLE 1
#define QP_FAILED 2

/* A normal whose projection off the active normals is below this (relative to its norm) is in
 * their span. */
static const double DEPENDENT = 1e-10;
/* Violations below this, relative to 1 + |b_i|, are the arithmetic's. */
static const double FEASIBLE = 1e-12;

/* Doubles of workspace mm_qp needs for n variables and nc constraints. */
long mm_qp_work(int n, int nc) { return (long)n * n * 3 + (long)n * nc + 6L * n + 2L * nc + 8; }

/* Ints of workspace. */
long mm_qp_iwork(int n, int nc) { return n + nc + 2; }

/* L (lower) with L Lᵀ = ½ (H + Hᵀ); 0, or 1 if it is not positive definite. */
int mm_cholesky(int n, const double *H, double *L)
{
    for (int j = 0; j < n; j++) {
        double d = 0.5 * (H[j + j * n] + H[j + j * n]);
        for (int k = 0; k < j; k++) d -= L[j + k * n] * L[j + k * n];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        L[j + j * n] = d;
        for (int i = 0; i < j; i++) L[i + j * n] = 0.0;
        for (int i = j + 1; i < n; i++) {
            double v = 0.5 * (H[i + j * n] + H[j + i * n]);
            for (int k = 0; k < j; k++) v -= L[i + k * n] * L[j + k * n];
            L[i + j * n] = v / d;
        }
    }
    return 0;
}

static void lower_solve(int n, const double *L, double *b) /* b ← L⁻¹ b */
{
    for (int i = 0; i < n; i++) {
        double v = b[i];
        for (int k = 0; k < i; k++) v -= L[i + k * n] * b[k];
        b[i] = v / L[i + i * n];
    }
}

static void lower_transpose_solve(int n, const double *L, double *b) /* b ← L⁻ᵀ b */
{
    for (int i = n - 1; i >= 0; i--) {
        double v = b[i];
        for (int k = i + 1; k < n; k++) v -= L[k + i * n] * b[k];
        b[i] = v / L[i + i * n];
    }
}

static double dot(int n, const double *a, const double *b)
{
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

typedef struct {
    int n, q;
    double *Q, *R; /* Q: n × n (its first q columns orthonormal); R: n × n upper (q × q used) */
} Factors;

/* z = v less its projection on Q's q columns, c = Qᵀ v (twice). */
static void project(const Factors *F, const double *v, double *z, double *c)
{
    int n = F->n;
    memcpy(z, v, sizeof(double) * n);
    for (int j = 0; j < F->q; j++) c[j] = 0.0;
    for (int pass = 0; pass < 2; pass++)
        for (int j = 0; j < F->q; j++) {
            const double *qj = F->Q + (long)j * n;
            double cj = dot(n, qj, z);
            c[j] += cj;
            for (int i = 0; i < n; i++) z[i] -= cj * qj[i];
        }
}

static void append(Factors *F, const double *z, const double *c, double zn)
{
    int n = F->n, q = F->q;
    for (int i = 0; i < n; i++) F->Q[i + (long)q * n] = z[i] / zn;
    for (int j = 0; j < q; j++) F->R[j + (long)q * n] = c[j];
    F->R[q + (long)q * n] = zn;
    F->q = q + 1;
}

static void r_solve(const Factors *F, const double *c, double *r) /* r = R⁻¹ c */
{
    int n = F->n;
    for (int i = F->q - 1; i >= 0; i--) {
        double v = c[i];
        for (int k = i + 1; k < F->q; k++) v -= F->R[i + (long)k * n] * r[k];
        r[i] = v / F->R[i + (long)i * n];
    }
}

/* The factors of the active normals Nt[:, act[0..q)], from scratch. 0, or 1 if one is dependent. */
static int rebuild(Factors *F, const double *Nt, const int *act, int q, const double *nrm, double *z, double *c)
{
    int n = F->n;
    F->q = 0;
    for (int j = 0; j < q; j++) {
        project(F, Nt + (long)act[j] * n, z, c);
        double zn = sqrt(dot(n, z, z));
        if (!(zn > DEPENDENT * nrm[act[j]])) return 1;
        append(F, z, c, zn);
    }
    return 0;
}

/* The QP above; x (n) is its solution when it returns QP_OK. w, iw: mm_qp_work, mm_qp_iwork. */
int mm_qp(int n, const double *H, const double *f, int nc, int meq, const double *N, const double *b,
          double *x, double *w, int *iw)
{
    double *L = w, *Q = L + (long)n * n, *Nt = Q + (long)n * n;
    double *R = Nt + (long)n * nc; /* n × n, shares nothing */
    double *y = R + (long)n * n, *z = y + n, *c = z + n, *r = c + n, *u = r + n;
    double *nrm = u + n + 1, *slack = nrm + nc;
    int *act = iw, *is_active = act + n + 1;
    Factors F = {n, 0, Q, R};
    (void)slack;
    if (n <= 0) return QP_OK;
    if (mm_cholesky(n, H, L)) return QP_FAILED;
    for (int i = 0; i < nc; i++) {
        double *col = Nt + (long)i * n;
        memcpy(col, N + (long)i * n, sizeof(double) * n);
        lower_solve(n, L, col);
        nrm[i] = sqrt(dot(n, col, col));
        is_active[i] = 0;
    }
    memcpy(y, f, sizeof(double) * n);
    lower_solve(n, L, y);
    int q = 0;
    for (int i = 0; i < meq; i++) { /* the equalities, each a full step */
        const double *ni = Nt + (long)i * n;
        project(&F, ni, z, c);
        double zn2 = dot(n, z, z);
        if (!(sqrt(zn2) > DEPENDENT * nrm[i])) return QP_FAILED;
        double t = -(dot(n, ni, y) - b[i]) / zn2;
        r_solve(&F, c, r);
        for (int k = 0; k < n; k++) y[k] += t * z[k];
        for (int j = 0; j < q; j++) u[j] -= t * r[j];
        u[q] = t;
        append(&F, z, c, sqrt(zn2));
        act[q++] = i;
        is_active[i] = 1;
    }
    int max_iter = 10 * (nc + n) + 100;
    for (int iter = 0;; iter++) {
        if (iter > max_iter) return QP_FAILED;
        int p = -1;
        double worst = 0.0;
        for (int i = meq; i < nc; i++) {
            if (is_active[i] || nrm[i] == 0.0) continue;
            double s = (dot(n, Nt + (long)i * n, y) - b[i]) / (1.0 + fabs(b[i]));
            if (s < -FEASIBLE && s < worst) worst = s, p = i;
        }
        if (p < 0) break;
        const double *np_ = Nt + (long)p * n;
        double up = 0.0;
        for (int inner = 0;; inner++) {
            if (inner > max_iter) return QP_FAILED;
            project(&F, np_, z, c);
            r_solve(&F, c, r);
            double t1 = INFINITY, t2 = INFINITY;
            int k = -1;
            for (int j = 0; j < q; j++)
                if (act[j] >= meq && r[j] > 0.0 && u[j] / r[j] < t1) t1 = u[j] / r[j], k = j;
            double zn2 = dot(n, z, z);
            if (sqrt(zn2) > DEPENDENT * nrm[p]) t2 = -(dot(n, np_, y) - b[p]) / zn2;
            double t = t1 < t2 ? t1 : t2;
            if (isinf(t)) return QP_INFEASIBLE;
            for (int j = 0; j < q; j++) u[j] -= t * r[j];
            up += t;
            if (!isinf(t2)) for (int i = 0; i < n; i++) y[i] += t * z[i];
            if (t2 <= t1) { /* a full step: p joins the active set */
                u[q] = up;
                append(&F, z, c, sqrt(zn2));
                act[q++] = p;
                is_active[p] = 1;
                break;
            }
            is_active[act[k]] = 0; /* a partial step: k leaves it */
            for (int j = k; j < q - 1; j++) act[j] = act[j + 1], u[j] = u[j + 1];
            q--;
            if (rebuild(&F, Nt, act, q, nrm, z, c)) return QP_FAILED;
        }
    }
    memcpy(x, y, sizeof(double) * n);
    lower_transpose_solve(n, L, x);
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return QP_FAILED;
    return QP_OK;
}
