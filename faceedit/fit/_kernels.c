/* Compiled inner loops of the fitter (faceedit.fit): the contour rounds' vertex normals and
 * convex hull, contact points and nearest visible candidates, and the energy with its gradient.
 *
 * Plain C over the buffer protocol (no numpy headers: it builds with only Python's headers and a
 * C compiler, at `pip install`; see setup.py), like faceedit/render/_kernels.c.  Optional: every
 * caller keeps its numpy code as the reference and the fall-back (faceedit/fit/kernels.py,
 * FACEEDIT_NO_KERNELS=1 forces it); tests/test_fit_kernels.py compares the two.
 *
 * These calls are short (10-100 us, dozens per fit), so unlike the renderer's kernels they keep
 * the GIL: releasing it costs little, but taking it back can wait a whole switch interval (5 ms)
 * behind a busy Python thread, e.g. the editor's UI thread during a live refit.
 * Built with -ffp-contract=off so no multiply-add is fused differently from numpy.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "../_buffers.h"

/* vertex_normals(vertices f64 (V*3), triangles i64 (F*3), out f64 (V*3)) -> None
 * faceedit.fit.contour.vertex_normals: face normals cross(b - a, c - a) (np.cross's formula),
 * summed per vertex in np.bincount's order (corner 0 of every face, then corner 1, then 2),
 * divided by their length (sqrt((x*x + y*y) + z*z)); zero where the sum has zero length. */
static PyObject *vertex_normals(PyObject *self, PyObject *args) {
    PyObject *o_v, *o_t, *o_o;
    if (!PyArg_ParseTuple(args, "OOO", &o_v, &o_t, &o_o)) return NULL;
    Py_buffer vb, tb, ob;
    vb.obj = tb.obj = ob.obj = NULL;
    int ok = get_buffer(o_v, &vb, 0, 8, -1, "vertices", 0) == 0 && get_buffer(o_t, &tb, 0, 8, -1, "triangles", 0) == 0;
    Py_ssize_t nv = ok ? vb.len / 24 : 0, nf = ok ? tb.len / 24 : 0;
    ok = ok && vb.len == nv * 24 && tb.len == nf * 24 && get_buffer(o_o, &ob, 1, 8, 3 * nv, "out", 0) == 0;
    if (!ok) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "vertex_normals: arrays must be (n, 3)");
        release(&vb); release(&tb); release(&ob);
        return NULL;
    }
    const double *V = vb.buf;
    const int64_t *T = tb.buf;
    double *N = ob.buf;
    double *fn = PyMem_Malloc((size_t)(nf > 0 ? nf : 1) * 3 * sizeof(double));
    if (fn == NULL) {
        release(&vb); release(&tb); release(&ob);
        return PyErr_NoMemory();
    }
    int bad = 0;
    for (Py_ssize_t f = 0; f < nf && !bad; f++) {
        int64_t i0 = T[3 * f], i1 = T[3 * f + 1], i2 = T[3 * f + 2];
        if (i0 < 0 || i1 < 0 || i2 < 0 || i0 >= nv || i1 >= nv || i2 >= nv) { bad = 1; break; }
        const double *a = V + 3 * i0, *b = V + 3 * i1, *c = V + 3 * i2;
        double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
        double wx = c[0] - a[0], wy = c[1] - a[1], wz = c[2] - a[2];
        fn[3 * f] = uy * wz - uz * wy;
        fn[3 * f + 1] = uz * wx - ux * wz;
        fn[3 * f + 2] = ux * wy - uy * wx;
    }
    if (!bad) {
        memset(N, 0, (size_t)nv * 3 * sizeof(double));
        for (int k = 0; k < 3; k++)
            for (Py_ssize_t f = 0; f < nf; f++) {
                double *n = N + 3 * T[3 * f + k];
                n[0] += fn[3 * f];
                n[1] += fn[3 * f + 1];
                n[2] += fn[3 * f + 2];
            }
        for (Py_ssize_t i = 0; i < nv; i++) {
            double *n = N + 3 * i;
            double len = sqrt((n[0] * n[0] + n[1] * n[1]) + n[2] * n[2]);
            if (len > 0) {
                n[0] /= len; n[1] /= len; n[2] /= len;
            } else {
                n[0] = n[1] = n[2] = 0.0;
            }
        }
    }
    PyMem_Free(fn);
    release(&vb); release(&tb); release(&ob);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "vertex_normals: vertex index out of range");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* -- convex hull ----------------------------------------------------------------------------- */

static const double *hull_points; /* for the qsort comparator (the GIL is held: one caller at a time) */

static int by_x_then_y(const void *pa, const void *pb) {
    const double *a = hull_points + 2 * *(const int64_t *)pa, *b = hull_points + 2 * *(const int64_t *)pb;
    if (a[0] < b[0]) return -1;
    if (a[0] > b[0]) return 1;
    if (a[1] < b[1]) return -1;
    if (a[1] > b[1]) return 1;
    return *(const int64_t *)pa < *(const int64_t *)pb ? -1 : 1;
}

static double cross3(const double *o, const double *a, const double *b) {
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
}

/* convex_hull(points f64 (n*2), out i64 (n,)) -> H
 * The vertices of the 2D convex hull of the points, counter-clockwise in (x, y) axes (as
 * scipy.spatial.ConvexHull(points).vertices; collinear and repeated points are not vertices),
 * starting at the smallest x (then y).  Andrew's monotone chain, after dropping the points strictly
 * inside the octagon of the extreme points in x, y, x + y and x - y (Akl-Toussaint).  Returns the
 * number H written to out (< 3: degenerate, all points on a line). */
static PyObject *convex_hull(PyObject *self, PyObject *args) {
    PyObject *o_p, *o_o;
    if (!PyArg_ParseTuple(args, "OO", &o_p, &o_o)) return NULL;
    Py_buffer pb, ob;
    pb.obj = ob.obj = NULL;
    if (get_buffer(o_p, &pb, 0, 8, -1, "points", 0) < 0) return NULL;
    Py_ssize_t n = pb.len / 16;
    if (pb.len != n * 16 || get_buffer(o_o, &ob, 1, 8, n, "out", 0) < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "convex_hull: points must be (n, 2)");
        release(&pb);
        return NULL;
    }
    const double *P = pb.buf;
    int64_t *out = ob.buf;
    for (Py_ssize_t i = 0; i < 2 * n; i++)
        if (!isfinite(P[i])) {
            release(&pb); release(&ob);
            PyErr_SetString(PyExc_ValueError, "convex_hull: points must be finite");
            return NULL;
        }
    int64_t *idx = PyMem_Malloc((size_t)(3 * n + 2) * sizeof(int64_t)); /* n sorted + a chain of <= 2n */
    if (idx == NULL) {
        release(&pb); release(&ob);
        return PyErr_NoMemory();
    }
    int64_t *chain = idx + n;
    Py_ssize_t m = 0, h = 0;
    if (n > 0) {
        /* the octagon: extremes in the order a counter-clockwise walk meets them */
        Py_ssize_t ext[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (Py_ssize_t i = 1; i < n; i++) {
            double x = P[2 * i], y = P[2 * i + 1];
            const double *e;
            e = P + 2 * ext[0]; if (x < e[0] || (x == e[0] && y < e[1])) ext[0] = i;              /* min x */
            e = P + 2 * ext[1]; if (x + y < e[0] + e[1]) ext[1] = i;                              /* min x+y */
            e = P + 2 * ext[2]; if (y < e[1] || (y == e[1] && x > e[0])) ext[2] = i;              /* min y */
            e = P + 2 * ext[3]; if (x - y > e[0] - e[1]) ext[3] = i;                              /* max x-y */
            e = P + 2 * ext[4]; if (x > e[0] || (x == e[0] && y > e[1])) ext[4] = i;              /* max x */
            e = P + 2 * ext[5]; if (x + y > e[0] + e[1]) ext[5] = i;                              /* max x+y */
            e = P + 2 * ext[6]; if (y > e[1] || (y == e[1] && x < e[0])) ext[6] = i;              /* max y */
            e = P + 2 * ext[7]; if (x - y < e[0] - e[1]) ext[7] = i;                              /* min x-y */
        }
        double scale = 0.0;
        for (Py_ssize_t i = 0; i < 2 * n; i++) scale = fmax(scale, fabs(P[i]));
        double tol = 1e-9 * (scale > 1.0 ? scale * scale : 1.0);
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *p = P + 2 * i;
            int inside = 1, edges = 0;
            for (int k = 0; k < 8 && inside; k++) {
                const double *a = P + 2 * ext[k], *b = P + 2 * ext[(k + 1) % 8];
                if (a[0] == b[0] && a[1] == b[1]) continue;
                edges++;
                if (!(cross3(a, b, p) > tol)) inside = 0;
            }
            if (!(inside && edges >= 3)) idx[m++] = i;
        }
        hull_points = P;
        qsort(idx, (size_t)m, sizeof(int64_t), by_x_then_y);
        /* lower chain left to right, then upper chain right to left; collinear points dropped */
        for (Py_ssize_t i = 0; i < m; i++) {
            while (h >= 2 && cross3(P + 2 * chain[h - 2], P + 2 * chain[h - 1], P + 2 * idx[i]) <= 0) h--;
            chain[h++] = idx[i];
        }
        Py_ssize_t lower = h + 1;
        for (Py_ssize_t i = m - 2; i >= 0; i--) {
            while (h >= lower && cross3(P + 2 * chain[h - 2], P + 2 * chain[h - 1], P + 2 * idx[i]) <= 0) h--;
            chain[h++] = idx[i];
        }
        h -= 1; /* the first point closes the chain */
        if (h < 0) h = 0;
        memcpy(out, chain, (size_t)h * sizeof(int64_t));
    }
    PyMem_Free(idx);
    release(&pb); release(&ob);
    return PyLong_FromSsize_t(h);
}

/* -- the energy of faceedit.fit.energy.LandmarkEnergy and the solver's change of variables -- */

/* The plan of an energy (LandmarkEnergy._plan, f64): a header n, K, k_id, 0, then neutral (3n),
 * weights (n), base = reference translation - targets (n, 2), P R0 (2, 3), and s0, size,
 * 1/size^2, lambda_id, lambda_exp.  The shape matrix (3n, K) row-major is passed beside it. */
#define PLAN_HEADER 4
static Py_ssize_t plan_size(Py_ssize_t n) { return PLAN_HEADER + 3 * n + n + 2 * n + 6 + 5; }

static void mat3(const double *a, const double *b, double *out) { /* (3,3) @ (3,3) */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) out[3 * i + j] = (a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j]) + a[3 * i + 2] * b[6 + j];
}

static void mat23(const double *a, const double *b, double *out) { /* (2,3) @ (3,3) */
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 3; j++) out[3 * i + j] = (a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j]) + a[3 * i + 2] * b[6 + j];
}

static double dot6(const double *a, const double *b) {
    double s = 0.0;
    for (int i = 0; i < 6; i++) s += a[i] * b[i];
    return s;
}

/* energy(plan f64, shape_matrix f64 (3n*K), theta f64 (6 + K,), grad f64 (6 + K,) out) -> E
 * LandmarkEnergy.value_and_grad: the same formulas as the numpy code (rotation Rx Ry Rz about
 * the reference, log scale, translation in face sizes; data term / size^2, ridge on identity, L1 on
 * expression) with the sums in another order (agree to round-off, not bit for bit). */
static PyObject *energy(PyObject *self, PyObject *args) {
    PyObject *o_plan, *o_S, *o_theta, *o_grad;
    if (!PyArg_ParseTuple(args, "OOOO", &o_plan, &o_S, &o_theta, &o_grad)) return NULL;
    Py_buffer pb, mb, tb, gb;
    pb.obj = mb.obj = tb.obj = gb.obj = NULL;
    if (get_buffer(o_plan, &pb, 0, 8, -1, "plan", 0) < 0) return NULL;
    const double *plan = pb.buf;
    Py_ssize_t len = pb.len / 8;
    Py_ssize_t n = len >= PLAN_HEADER ? (Py_ssize_t)plan[0] : -1, K = len >= PLAN_HEADER ? (Py_ssize_t)plan[1] : -1;
    Py_ssize_t k_id = len >= PLAN_HEADER ? (Py_ssize_t)plan[2] : -1;
    if (n < 1 || K < 0 || k_id < 0 || k_id > K || plan_size(n) != len) {
        release(&pb);
        PyErr_SetString(PyExc_ValueError, "energy: malformed plan");
        return NULL;
    }
    Py_ssize_t np_ = 6 + K;
    if (get_buffer(o_S, &mb, 0, 8, 3 * n * K, "shape_matrix", 0) < 0 || get_buffer(o_theta, &tb, 0, 8, np_, "theta", 0) < 0 ||
        get_buffer(o_grad, &gb, 1, 8, np_, "grad", 0) < 0) {
        release(&pb); release(&mb); release(&tb);
        return NULL;
    }
    const double *th = tb.buf;
    double *g = gb.buf;
    const double *neutral = plan + PLAN_HEADER, *w = neutral + 3 * n, *base = w + n, *S = mb.buf;
    const double *PR0 = base + 2 * n, *sc_ = PR0 + 6;
    double s0 = sc_[0], size = sc_[1], inv = sc_[2], pid = sc_[3], pexp = sc_[4];
    double *V = PyMem_Malloc((size_t)(3 * n + 2 * n + 3 * n) * sizeof(double));
    if (V == NULL) {
        release(&pb); release(&mb); release(&tb); release(&gb);
        return PyErr_NoMemory();
    }
    double *cr2 = V + 3 * n, *u = cr2 + 2 * n;
    double ca = cos(th[0]), sa = sin(th[0]), cb = cos(th[1]), sb = sin(th[1]), cc = cos(th[2]), sc = sin(th[2]);
    const double Rx[9] = {1.0, 0.0, 0.0, 0.0, ca, sa, 0.0, -sa, ca};
    const double dRx[9] = {0.0, 0.0, 0.0, 0.0, -sa, ca, 0.0, -ca, -sa};
    const double Ry[9] = {cb, 0.0, -sb, 0.0, 1.0, 0.0, sb, 0.0, cb};
    const double dRy[9] = {-sb, 0.0, -cb, 0.0, 0.0, 0.0, cb, 0.0, -sb};
    const double Rz[9] = {cc, sc, 0.0, -sc, cc, 0.0, 0.0, 0.0, 1.0};
    const double dRz[9] = {-sc, cc, 0.0, -cc, -sc, 0.0, 0.0, 0.0, 0.0};
    double s = s0 * exp(th[3]);
    double A[6], B[9], M[6], T1[6], T2[9], T3[6];
    mat23(PR0, Rx, A);
    mat3(Ry, Rz, B);
    mat23(A, B, M);
    for (int i = 0; i < 6; i++) M[i] *= s;
    const double *shape = th + 6;
    /* V = neutral + S @ shape: four partial sums per row */
    for (Py_ssize_t i = 0; i < 3 * n; i++) {
        const double *row = S + i * K;
        double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;
        Py_ssize_t k = 0;
        for (; k + 4 <= K; k += 4) {
            a0 += row[k] * shape[k];
            a1 += row[k + 1] * shape[k + 1];
            a2 += row[k + 2] * shape[k + 2];
            a3 += row[k + 3] * shape[k + 3];
        }
        for (; k < K; k++) a0 += row[k] * shape[k];
        V[i] = neutral[i] + ((a0 + a1) + (a2 + a3));
    }
    double tx = size * th[4], ty = size * th[5];
    double data = 0.0, gx = 0.0, gy = 0.0;
    double dM[6] = {0, 0, 0, 0, 0, 0};
    for (Py_ssize_t v = 0; v < n; v++) {
        const double *p = V + 3 * v;
        double rx = ((p[0] * M[0] + p[1] * M[1]) + p[2] * M[2]) + (base[2 * v] + tx);
        double ry = ((p[0] * M[3] + p[1] * M[4]) + p[2] * M[5]) + (base[2 * v + 1] + ty);
        double cx = rx * w[v], cy = ry * w[v];
        data += cx * rx + cy * ry;
        cx *= 2.0 * inv;
        cy *= 2.0 * inv;
        cr2[2 * v] = cx;
        cr2[2 * v + 1] = cy;
        gx += cx;
        gy += cy;
        for (int c = 0; c < 3; c++) {
            dM[c] += cx * p[c];
            dM[3 + c] += cy * p[c];
            u[3 * v + c] = cx * M[c] + cy * M[3 + c];
        }
    }
    double ridge = 0.0, l1 = 0.0;
    for (Py_ssize_t k = 0; k < k_id; k++) ridge += shape[k] * shape[k];
    for (Py_ssize_t k = k_id; k < K; k++) l1 += shape[k];
    double e = inv * data + pid * ridge + pexp * l1;
    /* grad of the shape weights: u @ S, row by row (vectorizable) */
    double *gs = g + 6;
    for (Py_ssize_t k = 0; k < K; k++) gs[k] = 0.0;
    for (Py_ssize_t i = 0; i < 3 * n; i++) {
        const double *row = S + i * K;
        double ui = u[i];
        for (Py_ssize_t k = 0; k < K; k++) gs[k] += ui * row[k];
    }
    for (Py_ssize_t k = 0; k < k_id; k++) gs[k] += (2.0 * pid) * shape[k];
    for (Py_ssize_t k = k_id; k < K; k++) gs[k] += pexp;
    double Kd[6];
    for (int i = 0; i < 6; i++) Kd[i] = dM[i] * s;
    mat23(PR0, dRx, T1);
    mat23(T1, B, T3);
    g[0] = dot6(Kd, T3);
    mat23(A, dRy, T1);
    mat23(T1, Rz, T3);
    g[1] = dot6(Kd, T3);
    mat3(Ry, dRz, T2);
    mat23(A, T2, T3);
    g[2] = dot6(Kd, T3);
    g[3] = dot6(dM, M);
    g[4] = gx * size;
    g[5] = gy * size;
    PyMem_Free(V);
    release(&pb); release(&mb); release(&tb); release(&gb);
    return PyFloat_FromDouble(e);
}

/* -- contact points and the nearest visible candidate (Algorithm 1, steps 4 and 6) --------- */

/* nearest_on_polygon of faceedit.fit.contour for one point: the nearest point of the boundary. */
static void nearest_on_polygon1(const double *p, const double *a, Py_ssize_t H, double *out) {
    double best = INFINITY, bx = p[0], by = p[1];
    for (Py_ssize_t h = 0; h < H; h++) {
        const double *a0 = a + 2 * h, *a1 = a + 2 * ((h + 1) % H);
        double ex = a1[0] - a0[0], ey = a1[1] - a0[1];
        double ee = ex * ex + ey * ey;
        if (!(ee >= 1e-300)) ee = 1e-300;
        double mu = ((p[0] - a0[0]) * ex + (p[1] - a0[1]) * ey) / ee;
        mu = mu < 0.0 ? 0.0 : (mu > 1.0 ? 1.0 : mu);
        double qx = a0[0] + mu * ex, qy = a0[1] + mu * ey;
        double dx = qx - p[0], dy = qy - p[1];
        double d = dx * dx + dy * dy;
        if (d < best || h == 0) {
            best = d; bx = qx; by = qy;
        }
    }
    out[0] = bx;
    out[1] = by;
}

/* contact_points(points f64 (n*2), normals f64 (n*2), polygon f64 (H*2), max_distance (NaN: none),
 *                out f64 (n*2)) -> None
 * faceedit.fit.contour.contact_points: the same formulas in the same order per landmark and edge
 * (the numpy code's reductions here are sums of two terms and argmins, so the results are the
 * same bits). */
static PyObject *contact_points(PyObject *self, PyObject *args) {
    PyObject *o_p, *o_n, *o_a, *o_o;
    double maxd;
    if (!PyArg_ParseTuple(args, "OOOdO", &o_p, &o_n, &o_a, &maxd, &o_o)) return NULL;
    Py_buffer pb, nb, ab, ob;
    pb.obj = nb.obj = ab.obj = ob.obj = NULL;
    int ok = get_buffer(o_p, &pb, 0, 8, -1, "points", 0) == 0;
    Py_ssize_t n = ok ? pb.len / 16 : 0;
    ok = ok && pb.len == 16 * n && get_buffer(o_n, &nb, 0, 8, 2 * n, "normals", 0) == 0 &&
         get_buffer(o_a, &ab, 0, 8, -1, "polygon", 0) == 0 && get_buffer(o_o, &ob, 1, 8, 2 * n, "out", 0) == 0;
    Py_ssize_t H = ok ? ab.len / 16 : 0;
    if (ok && (ab.len != 16 * H || H < 1)) {
        PyErr_SetString(PyExc_ValueError, "contact_points: the polygon must be (H, 2), H >= 1");
        ok = 0;
    }
    if (!ok) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "contact_points: points must be (n, 2)");
        release(&pb); release(&nb); release(&ab); release(&ob);
        return NULL;
    }
    const double *P = pb.buf, *N = nb.buf, *A = ab.buf;
    double *O = ob.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        double px = P[2 * i], py = P[2 * i + 1], nx = N[2 * i], ny = N[2 * i + 1];
        /* point_in_polygon: every edge cross product >= 0, or every one <= 0 */
        int all_ge = 1, all_le = 1;
        for (Py_ssize_t h = 0; h < H; h++) {
            const double *a0 = A + 2 * h, *a1 = A + 2 * ((h + 1) % H);
            double ex = a1[0] - a0[0], ey = a1[1] - a0[1];
            double cr = ex * (py - a0[1]) - ey * (px - a0[0]);
            if (!(cr >= 0)) all_ge = 0;
            if (!(cr <= 0)) all_le = 0;
        }
        int inside = all_ge || all_le;
        double best_key = INFINITY, best_tau = 0.0;
        Py_ssize_t best = -1;
        for (Py_ssize_t h = 0; h < H; h++) {
            const double *a0 = A + 2 * h, *a1 = A + 2 * ((h + 1) % H);
            double ex = a1[0] - a0[0], ey = a1[1] - a0[1];
            double wx = a0[0] - px, wy = a0[1] - py;
            double den = nx * (-ey) - ny * (-ex);
            int okd = fabs(den) > 1e-12;
            double safe = okd ? den : 1.0;
            double tau = (wx * (-ey) - wy * (-ex)) / safe;
            double mu = (nx * wy - ny * wx) / safe;
            int hit = okd && mu >= -1e-9 && mu <= 1.0 + 1e-9;
            double key = inside ? (tau > 0 ? tau : INFINITY) : fabs(tau);
            if (!hit) key = INFINITY;
            if (best < 0 || key < best_key) { /* np.argmin: the first smallest */
                best = h; best_key = key; best_tau = tau;
            }
        }
        int found = isfinite(best_key);
        if (!isnan(maxd) && found && !(fabs(best_tau) <= maxd)) found = 0;
        if (found) {
            O[2 * i] = px + best_tau * nx;
            O[2 * i + 1] = py + best_tau * ny;
        } else {
            nearest_on_polygon1(P + 2 * i, A, H, O + 2 * i);
        }
    }
    release(&pb); release(&nb); release(&ab); release(&ob);
    Py_RETURN_NONE;
}

/* nearest_visible(contacts f64 (k*2), projected f64 (m*2), visible u8 (m,), out i64 (k,)) -> n_visible
 * faceedit.fit.contour.nearest_visible: for each contact the index of the visible projected point
 * at the smallest squared distance (dx*dx + dy*dy), the first of equals. */
static PyObject *nearest_visible(PyObject *self, PyObject *args) {
    PyObject *o_c, *o_q, *o_v, *o_o;
    if (!PyArg_ParseTuple(args, "OOOO", &o_c, &o_q, &o_v, &o_o)) return NULL;
    Py_buffer cb, qb, vb, ob;
    cb.obj = qb.obj = vb.obj = ob.obj = NULL;
    int ok = get_buffer(o_c, &cb, 0, 8, -1, "contacts", 0) == 0 && get_buffer(o_q, &qb, 0, 8, -1, "projected", 0) == 0;
    Py_ssize_t k = ok ? cb.len / 16 : 0, m = ok ? qb.len / 16 : 0;
    ok = ok && cb.len == 16 * k && qb.len == 16 * m && get_buffer(o_v, &vb, 0, 1, m, "visible", 0) == 0 &&
         get_buffer(o_o, &ob, 1, 8, k, "out", 0) == 0;
    if (!ok) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "nearest_visible: points must be (n, 2)");
        release(&cb); release(&qb); release(&vb); release(&ob);
        return NULL;
    }
    const double *Cp = cb.buf, *Q = qb.buf;
    const unsigned char *Vis = vb.buf;
    int64_t *O = ob.buf;
    Py_ssize_t nvis = 0;
    for (Py_ssize_t j = 0; j < m; j++) nvis += Vis[j] != 0;
    for (Py_ssize_t i = 0; i < k && nvis; i++) {
        double cx = Cp[2 * i], cy = Cp[2 * i + 1], best = INFINITY;
        int64_t bj = -1;
        for (Py_ssize_t j = 0; j < m; j++) {
            if (!Vis[j]) continue;
            double dx = cx - Q[2 * j], dy = cy - Q[2 * j + 1];
            double d = dx * dx + dy * dy;
            if (bj < 0 || d < best) {
                best = d; bj = j;
            }
        }
        O[i] = bj;
    }
    release(&cb); release(&qb); release(&vb); release(&ob);
    return PyLong_FromSsize_t(nvis);
}

static PyMethodDef methods[] = {
    {"vertex_normals", vertex_normals, METH_VARARGS, "Area-weighted unit vertex normals (see faceedit.fit.contour)."},
    {"convex_hull", convex_hull, METH_VARARGS, "2D convex hull vertices, counter-clockwise (see faceedit.fit.contour)."},
    {"energy", energy, METH_VARARGS, "The fitting energy and its gradient (see faceedit.fit.energy)."},
    {"contact_points", contact_points, METH_VARARGS, "Where the landmarks' normal lines meet the hull (see faceedit.fit.contour)."},
    {"nearest_visible", nearest_visible, METH_VARARGS, "The visible candidate nearest each contact point (see faceedit.fit.contour)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "Compiled inner loops of faceedit.fit.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
