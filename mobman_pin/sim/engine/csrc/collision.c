/* Self-collision rows inside the compiled loop: SelfCollisionLimit.rows
 * (mobman_pin/control/self_collision.py) on the joints' poses and motions the traced function gives.
 *
 * A pair gives a row when its hulls are closer than its reach, d_min + activation (the limit's
 * rule). Lower bounds on the distance settle most pairs without it: the bounding spheres' gap (as
 * rows() in Python), the oriented bounding boxes' (box_gap, as collision_geometry.box_gap), and GJK's
 * own, v·w / |v|, at each iteration. The distance is GJK's (Gilbert, Johnson, Keerthi 1988)
 * between the convex hulls' vertex sets, warm-started from the pair's last simplex, its supports
 * climbed along the hulls' edges, its simplex reduced by the smallest-norm face whose closest
 * point has positive barycentric coordinates (exact for simplices of up to four points), run to
 * 1e-12 relative: coal's GJK between the same hulls, to its tolerance. Overlapping hulls (no
 * separation to keep) return -1: the step is the Python limiter's.
 */
#include <math.h>
#include <string.h>

#include "mobman_layout.h" /* Collision, generated from c_layout.py's COLLISION_FIELDS */

#define WARM 7 /* ints per pair of Collision.warm: the simplex's size, its vertex pairs */

/* One joint slot of the traced data: R (3 × 3, column-major), o, v, ω, a, α (world axes), then
 * J (6 × h, column-major: linear rows, angular rows) with ż. */
#define SLOT_SIZE(h) (24 + 6 * (h))

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void to_world(const double *slot, const double *x, double *out)
{
    const double *R = slot, *o = slot + 9;
    for (int i = 0; i < 3; i++) out[i] = o[i] + R[i] * x[0] + R[i + 3] * x[1] + R[i + 6] * x[2];
}

/* R x for the rotation of a slot (column-major) and a vector x */
static void rotate(const double *R, const double *x, double *out)
{
    for (int i = 0; i < 3; i++) out[i] = R[i] * x[0] + R[i + 3] * x[1] + R[i + 6] * x[2];
}

/* A lower bound on the distance between two bodies' oriented boxes (collision_geometry.box_gap): the
 * largest gap between their projections on each box's 3 axes and the 9 unit cross products, in
 * the first box's axes (Gottschalk, Lin, Manocha 1996: C = AᵀB, T = Aᵀ(c_b − c_a)). */
static double box_gap(const Collision *c, int ia, int ib, const double *sa, const double *sb)
{
    double ca[3], cb[3], A[3][3], B[3][3], d[3], C[3][3], T[3], best = -INFINITY;
    const double *ha = c->box_half + 3 * ia, *hb = c->box_half + 3 * ib;
    to_world(sa, c->box_centre + 3 * ia, ca);
    to_world(sb, c->box_centre + 3 * ib, cb);
    for (int i = 0; i < 3; i++) {
        rotate(sa, c->box_axes + 9 * ia + 3 * i, A[i]);
        rotate(sb, c->box_axes + 9 * ib + 3 * i, B[i]);
        d[i] = cb[i] - ca[i];
    }
    for (int i = 0; i < 3; i++) {
        T[i] = dot3(A[i], d);
        for (int j = 0; j < 3; j++) C[i][j] = dot3(A[i], B[j]);
    }
    for (int i = 0; i < 3; i++) { /* A's axes */
        double gap = fabs(T[i]) - ha[i];
        for (int j = 0; j < 3; j++) gap -= hb[j] * fabs(C[i][j]);
        if (gap > best) best = gap;
    }
    for (int j = 0; j < 3; j++) { /* B's axes */
        double t = T[0] * C[0][j] + T[1] * C[1][j] + T[2] * C[2][j], gap = fabs(t) - hb[j];
        for (int i = 0; i < 3; i++) gap -= ha[i] * fabs(C[i][j]);
        if (gap > best) best = gap;
    }
    for (int i = 0; i < 3; i++) { /* A_i × B_j */
        int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        for (int j = 0; j < 3; j++) {
            int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
            double norm2 = 1.0 - C[i][j] * C[i][j];
            if (!(norm2 > 1e-12)) continue; /* parallel: the face axes cover it */
            double t = T[i2] * C[i1][j] - T[i1] * C[i2][j];
            double r = ha[i1] * fabs(C[i2][j]) + ha[i2] * fabs(C[i1][j]);
            r += hb[j1] * fabs(C[i][j2]) + hb[j2] * fabs(C[i][j1]);
            double gap = (fabs(t) - r) / sqrt(norm2);
            if (gap > best) best = gap;
        }
    }
    return best;
}

typedef struct {
    const double *slot, *pts;
    const int *nb_start, *nb; /* its vertices' neighbours (local indices) */
} Hull;

/* The hull's vertex farthest along d (world), climbed from vertex `from` along the edges (on a
 * convex polytope, a vertex that no neighbour beats is a maximum); its world position in out. */
static int support(const Hull *H, const double *d, int from, double *out)
{
    const double *R = H->slot;
    double dl[3] = {R[0] * d[0] + R[1] * d[1] + R[2] * d[2], R[3] * d[0] + R[4] * d[1] + R[5] * d[2],
                    R[6] * d[0] + R[7] * d[1] + R[8] * d[2]}; /* Rᵀ d */
    int best = from;
    double top = dot3(H->pts + 3 * best, dl);
    for (int next = -1; next != best;) {
        next = best;
        for (int e = H->nb_start[next]; e < H->nb_start[next + 1]; e++) {
            double s = dot3(H->pts + 3 * H->nb[e], dl);
            if (s > top) top = s, best = H->nb[e];
        }
    }
    to_world(H->slot, H->pts + 3 * best, out);
    return best;
}

/* The point of the simplex W (m ≤ 4 points) closest to the origin: its barycentric weights lam
 * over the points kept (W, A, B compacted to them); returns their count. The closest point's
 * face holds the newest point W[m − 1] (GJK's property: else it would have stopped), so those
 * faces are searched first, and the others only if rounding leaves none of them; with any_face,
 * all at once (a simplex rebuilt from the last step's vertices). */
static int closest(double W[4][3], double A[4][3], double B[4][3], int *I, int m, double *lam, int any_face)
{
    double best = INFINITY, best_lam[4] = {0};
    int best_mask = 1, newest = 1 << (m - 1);
    for (int pass = 0; pass < 2 - any_face && best == INFINITY; pass++)
    for (int mask = 1; mask < (1 << m); mask++) {
        int with_newest = (mask & newest) != 0; /* pass 0: the faces with the newest point, 1: the others */
        if (!any_face && with_newest == pass) continue;
        int idx[4] = {0, 0, 0, 0}, k = 0;
        for (int i = 0; i < m; i++)
            if (mask & (1 << i)) idx[k++] = i;
        double D[3][3], g[3], mu[3] = {0, 0, 0};
        const double *w0 = W[idx[0]];
        for (int i = 1; i < k; i++)
            for (int c = 0; c < 3; c++) D[i - 1][c] = W[idx[i]][c] - w0[c];
        int q = k - 1, ok = 1;
        if (q > 0) { /* (Dᵀ D) μ = −Dᵀ w0, by Gaussian elimination with partial pivoting */
            double S[3][4];
            for (int i = 0; i < q; i++) {
                for (int j = 0; j < q; j++) S[i][j] = dot3(D[i], D[j]);
                S[i][q] = -dot3(D[i], w0);
                g[i] = S[i][i];
            }
            for (int c = 0; c < q && ok; c++) {
                int piv = c;
                for (int r = c + 1; r < q; r++)
                    if (fabs(S[r][c]) > fabs(S[piv][c])) piv = r;
                if (!(fabs(S[piv][c]) > 1e-13 * g[c])) ok = 0;
                for (int j = 0; j <= q && ok; j++) {
                    double t = S[c][j];
                    S[c][j] = S[piv][j], S[piv][j] = t;
                }
                for (int r = 0; r < q && ok; r++)
                    if (r != c) {
                        double f = S[r][c] / S[c][c];
                        for (int j = c; j <= q; j++) S[r][j] -= f * S[c][j];
                    }
            }
            if (!ok) continue;
            for (int i = 0; i < q; i++) mu[i] = S[i][q] / S[i][i];
        }
        double l0 = 1.0;
        for (int i = 0; i < q; i++) {
            if (!(mu[i] > 0.0)) ok = 0;
            l0 -= mu[i];
        }
        if (!ok || !(l0 > 0.0)) continue;
        double x[3];
        for (int c = 0; c < 3; c++) {
            x[c] = w0[c];
            for (int i = 0; i < q; i++) x[c] += mu[i] * D[i][c];
        }
        double nx = dot3(x, x);
        if (nx < best) {
            best = nx, best_mask = mask;
            best_lam[0] = l0;
            for (int i = 0; i < q; i++) best_lam[i + 1] = mu[i];
        }
    }
    int k = 0;
    for (int i = 0; i < m; i++)
        if (best_mask & (1 << i)) {
            memmove(W[k], W[i], sizeof W[0]), memmove(A[k], A[i], sizeof A[0]), memmove(B[k], B[i], sizeof B[0]);
            I[2 * k] = I[2 * i], I[2 * k + 1] = I[2 * i + 1];
            lam[k] = best_lam[k];
            k++;
        }
    return k;
}

/* The next start: the simplex's size and vertex pairs (WARM ints per pair). */
static void keep_warm(const int *I, int m, int *warm)
{
    warm[0] = m;
    for (int i = 0; i < 2 * m; i++) warm[1 + i] = I[i];
}

/* The distance between hulls a and b, and their closest points, from the last simplex's vertices
 * (warm: updated to this one's) where the bodies are now (a warm start); 0, 1 as soon as the
 * distance is known to be at least `reach`, or -1 if they overlap. dir: the last v, searched first
 * (a pair still as far as it was costs two supports). */
static int gjk(const Hull *a, const Hull *b, double reach, double *dist, double *pa, double *pb, int *warm,
               double *dir)
{
    double W[4][3], A[4][3], B[4][3], lam[4] = {1, 0, 0, 0}, v[3];
    int I[8] = {0}, m = warm[0] > 0 ? warm[0] : 1;
    if (warm[0] > 0)
        for (int i = 0; i < 2 * m; i++) I[i] = warm[1 + i];
    double dd = dot3(dir, dir);
    if (dd > 0.0) { /* the support along the last v: a bound, v̂·w */
        double nd[3] = {-dir[0], -dir[1], -dir[2]}, sa[3], sb[3], w[3];
        support(a, nd, I[0], sa), support(b, dir, I[1], sb);
        for (int c = 0; c < 3; c++) w[c] = sa[c] - sb[c];
        double dw = dot3(dir, w);
        if (dw > 0.0 && dw * dw >= reach * reach * dd) return 1;
    }
    for (int i = 0; i < m; i++) {
        to_world(a->slot, a->pts + 3 * I[2 * i], A[i]);
        to_world(b->slot, b->pts + 3 * I[2 * i + 1], B[i]);
        for (int c = 0; c < 3; c++) W[i][c] = A[i][c] - B[i][c];
    }
    m = closest(W, A, B, I, m, lam, 1); /* (the newest point is not special here) */
    for (int c = 0; c < 3; c++) {
        v[c] = 0.0;
        for (int i = 0; i < m; i++) v[c] += lam[i] * W[i][c];
    }
    int ia = I[0], ib = I[1];
    for (int iter = 0; iter < 100; iter++) {
        double nv[3] = {-v[0], -v[1], -v[2]}, sa[3], sb[3], w[3];
        ia = support(a, nv, ia, sa), ib = support(b, v, ib, sb);
        for (int c = 0; c < 3; c++) w[c] = sa[c] - sb[c];
        double vv = dot3(v, v), vw = dot3(v, w);
        if (vv <= 1e-24) return -1;
        if (vw > 0.0 && vw * vw >= reach * reach * vv) { /* v·w / |v| ≥ reach: far */
            keep_warm(I, m, warm);
            memcpy(dir, v, sizeof v);
            return 1;
        }
        if (vv - vw <= 1e-12 * vv) break;
        int seen = 0;
        for (int i = 0; i < m; i++)
            seen |= fabs(W[i][0] - w[0]) + fabs(W[i][1] - w[1]) + fabs(W[i][2] - w[2]) == 0.0;
        if (seen) break;
        memcpy(W[m], w, sizeof w), memcpy(A[m], sa, sizeof sa), memcpy(B[m], sb, sizeof sb);
        I[2 * m] = ia, I[2 * m + 1] = ib;
        m = closest(W, A, B, I, m + 1, lam, 0);
        if (m == 4) return -1;
        for (int c = 0; c < 3; c++) {
            v[c] = 0.0;
            for (int i = 0; i < m; i++) v[c] += lam[i] * W[i][c];
        }
    }
    for (int c = 0; c < 3; c++) {
        pa[c] = pb[c] = 0.0;
        for (int i = 0; i < m; i++) pa[c] += lam[i] * A[i][c], pb[c] += lam[i] * B[i][c];
    }
    keep_warm(I, m, warm);
    memcpy(dir, v, sizeof v);
    *dist = sqrt(dot3(v, v));
    return 0;
}

/* nᵀ J_p (h) and nᵀ a_p of a point p moving with a joint slot (SelfCollisionLimit._points_motion). */
static void point_motion(const double *slot, int h, const double *p, const double *n, double *nJ, double *na)
{
    const double *o = slot + 9, *v = slot + 12, *w = slot + 15, *a = slot + 18, *al = slot + 21, *J = slot + 24;
    double r[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]}, nr[3], t[3], u[3], acc[3];
    cross3(n, r, nr);
    for (int j = 0; j < h; j++) {
        const double *col = J + 6 * j;
        nJ[j] = dot3(n, col) - dot3(nr, col + 3);
    }
    cross3(w, r, t); /* a + α × r + ω × (v + ω × r) */
    for (int c = 0; c < 3; c++) t[c] += v[c];
    cross3(w, t, u);
    cross3(al, r, acc);
    for (int c = 0; c < 3; c++) acc[c] += a[c] + u[c];
    *na = dot3(n, acc);
}

/* The near pairs' rows G T ≤ g (normalized, in the QP's variables: composed with A (h × n) if
 * given), written from row `row0` of G (leading dimension ld); the count written, or -1 (a pair
 * overlaps). min_distance (n_groups): each group's smallest distance (a far pair's: its reach, or
 * the spheres' gap beyond it). */
int mm_collision_rows(const Collision *c, const double *slots, int h, const double *dz, const double *Minv,
                      const double *CG, const double *A, int n, double *G, int ld, int row0, double *g,
                      double *min_distance, double *scratch)
{
    int k = 0;
    for (int gi = 0; gi < c->n_groups; gi++) min_distance[gi] = INFINITY;
    double *nJa = scratch, *nJb = nJa + h, *Jd = nJb + h, *row = Jd + h;
    for (int b = 0; b < c->n_bodies; b++)
        to_world(slots + (long)SLOT_SIZE(h) * c->slot[b], c->centre + 3 * b, c->centre_w + 3 * b);
    for (int pi = 0; pi < c->n_pairs; pi++) {
        int ia = c->pair_a[pi], ib = c->pair_b[pi];
        double *lowest = min_distance + c->pair_group[pi];
        const double *sa = slots + (long)SLOT_SIZE(h) * c->slot[ia], *sb = slots + (long)SLOT_SIZE(h) * c->slot[ib];
        const double *ca = c->centre_w + 3 * ia, *cb = c->centre_w + 3 * ib;
        double dc[3] = {ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]}, d2 = dot3(dc, dc);
        double rr = c->radius[ia] + c->radius[ib], reach = c->dmin[pi] + c->activation;
        /* a pair surely beyond its reach whose gap surely is not its group's lowest: skipped
         * without its square root (the margin 1e-12 keeps every other pair's arithmetic as is) */
        double far_at = reach + rr, low_at = *lowest + rr;
        if (far_at > 0.0 && d2 > far_at * far_at * (1.0 + 1e-12) && low_at > 0.0 &&
            d2 > low_at * low_at * (1.0 + 1e-12))
            continue;
        double gap = sqrt(d2) - c->radius[ia] - c->radius[ib];
        if (!(gap < reach)) {
            if (gap < *lowest) *lowest = gap;
            continue;
        }
        if (reach < *lowest) *lowest = reach; /* known: at least this far, or (below) nearer */
        if (!(box_gap(c, ia, ib, sa, sb) < reach)) continue;
        Hull ha = {sa, c->points + 3 * c->offset[ia], c->nb_start + c->offset[ia] + ia, c->nb};
        Hull hb = {sb, c->points + 3 * c->offset[ib], c->nb_start + c->offset[ib] + ib, c->nb};
        double dist, pa[3], pb[3];
        int far = gjk(&ha, &hb, reach, &dist, pa, pb, c->warm + WARM * pi, c->dir + 3 * pi);
        if (far < 0 || (far == 0 && !(dist > 0.0))) return -1;
        if (far || !(dist < reach)) continue;
        if (dist < *lowest) *lowest = dist;
        double nrm[3] = {(pb[0] - pa[0]) / dist, (pb[1] - pa[1]) / dist, (pb[2] - pa[2]) / dist}, aa, ab;
        point_motion(sa, h, pa, nrm, nJa, &aa);
        point_motion(sb, h, pb, nrm, nJb, &ab);
        double rate = 0.0, bias = 0.0;
        for (int j = 0; j < h; j++) Jd[j] = nJb[j] - nJa[j], rate += Jd[j] * dz[j];
        for (int j = 0; j < h; j++) { /* Jd M⁻¹ */
            double s = 0.0;
            for (int l = 0; l < h; l++) s += Jd[l] * Minv[l + j * h];
            row[j] = s;
            bias += s * CG[j];
        }
        double al = c->alpha;
        double hh = (ab - aa) - bias + 2.0 * al * rate + al * al * (dist - c->dmin[pi]);
        double *out = G + row0 + k, norm2 = 0.0; /* the row −Jd M⁻¹ (A) */
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            if (A)
                for (int l = 0; l < h; l++) s -= row[l] * A[l + j * h];
            else
                s = -row[j];
            out[(long)j * ld] = s;
            norm2 += s * s;
        }
        double norm = norm2 > 0.0 ? sqrt(norm2) : 1.0;
        for (int j = 0; j < n; j++) out[(long)j * ld] /= norm;
        g[row0 + k] = hh / norm;
        k++;
    }
    return k;
}
