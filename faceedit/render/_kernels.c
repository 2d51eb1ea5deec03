/* Compiled inner loops of the renderer (faceedit.render): the scanline rasterizer, the
 * texel projection of texture_with_confidence, the per-pixel texel map of render_textured and
 * nearest-texel lookups.
 *
 * Plain C over the buffer protocol (no numpy headers: it builds with only Python's headers and
 * a C compiler, at `pip install`).  Every function checks its buffers' sizes, releases the GIL
 * while it runs, and computes exactly what the numpy reference in faceedit/render/*.py computes
 * (same operations in the same order, in the same precision; tests/test_kernels.py compares
 * them).  Built with -ffp-contract=off so no multiply-add is fused differently from numpy.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* A C-contiguous buffer of exactly `count` items of `itemsize` bytes (or None when allowed). */
static int get_buffer(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t itemsize,
                      Py_ssize_t count, const char *name, int allow_none) {
    view->obj = NULL;
    view->buf = NULL;
    if (obj == Py_None) {
        if (allow_none) return 0;
        PyErr_Format(PyExc_TypeError, "%s must not be None", name);
        return -1;
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT;
    if (writable) flags |= PyBUF_WRITABLE;
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    if (view->itemsize != itemsize || (count >= 0 && view->len != count * itemsize)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes, got %zd bytes of %zd-byte items",
                     name, count, itemsize, view->len, view->itemsize);
        PyBuffer_Release(view);
        view->obj = NULL;
        return -1;
    }
    return 0;
}

static void release(Py_buffer *v) {
    if (v->obj != NULL) PyBuffer_Release(v);
}

/* raster(points f64 (V,2), tris i64 (F,3), depth f64 (V,) | None, h, w, x0, y0, x1, y1,
 *        tri_out i32 (h*w), zbuf f64 (h*w), bary f32 (h*w*3) | None) -> None
 * Same rules as faceedit.render.raster.rasterize_fast (numpy): per triangle and pixel row the
 * span allowed by the three affine edge functions; depth test by the larger depth, ties to the
 * later triangle; outputs must be pre-filled (-1, -inf, 0). */
static PyObject *raster(PyObject *self, PyObject *args) {
    PyObject *o_pts, *o_tris, *o_depth, *o_tri, *o_z, *o_bary;
    Py_ssize_t h, w, bx0, by0, bx1, by1;
    if (!PyArg_ParseTuple(args, "OOOnnnnnnOOO", &o_pts, &o_tris, &o_depth, &h, &w, &bx0, &by0, &bx1, &by1,
                          &o_tri, &o_z, &o_bary))
        return NULL;
    Py_buffer pts, tris, dep, tri_out, zb, bary;
    memset(&dep, 0, sizeof dep);
    memset(&bary, 0, sizeof bary);
    if (get_buffer(o_pts, &pts, 0, 8, -1, "points", 0) < 0) return NULL;
    Py_ssize_t nv = pts.len / 16;
    if (get_buffer(o_tris, &tris, 0, 8, -1, "triangles", 0) < 0) { release(&pts); return NULL; }
    if (get_buffer(o_depth, &dep, 0, 8, nv, "depth", 1) < 0) { release(&pts); release(&tris); return NULL; }
    if (get_buffer(o_tri, &tri_out, 1, 4, h * w, "tri_out", 0) < 0) {
        release(&pts); release(&tris); release(&dep); return NULL;
    }
    if (get_buffer(o_z, &zb, 1, 8, h * w, "zbuf", 0) < 0) {
        release(&pts); release(&tris); release(&dep); release(&tri_out); return NULL;
    }
    if (get_buffer(o_bary, &bary, 1, 4, h * w * 3, "bary", 1) < 0) {
        release(&pts); release(&tris); release(&dep); release(&tri_out); release(&zb); return NULL;
    }
    const double *P = (const double *)pts.buf;
    const int64_t *T = (const int64_t *)tris.buf;
    const double *D = (const double *)dep.buf;
    int32_t *TO = (int32_t *)tri_out.buf;
    double *Z = (double *)zb.buf;
    float *B = (float *)bary.buf;
    Py_ssize_t nf = tris.len / 24;
    int bad = 0;
    if (bx0 < 0) bx0 = 0;
    if (by0 < 0) by0 = 0;
    if (bx1 > w) bx1 = w;
    if (by1 > h) by1 = h;
    Py_BEGIN_ALLOW_THREADS
    const double eps = 1e-9;
    for (Py_ssize_t f = 0; f < nf && bx1 > bx0 && by1 > by0; f++) {
        int64_t i0 = T[3 * f], i1 = T[3 * f + 1], i2 = T[3 * f + 2];
        if (i0 < 0 || i1 < 0 || i2 < 0 || i0 >= nv || i1 >= nv || i2 >= nv) { bad = 1; break; }
        double p0x = P[2 * i0], p0y = P[2 * i0 + 1], p1x = P[2 * i1], p1y = P[2 * i1 + 1];
        double p2x = P[2 * i2], p2y = P[2 * i2 + 1];
        if (!(isfinite(p0x) && isfinite(p0y) && isfinite(p1x) && isfinite(p1y) && isfinite(p2x) && isfinite(p2y)))
            continue;
        double z0v, z1v, z2v;
        if (D != NULL) { z0v = D[i0]; z1v = D[i1]; z2v = D[i2]; }
        else { z0v = z1v = z2v = (double)f; }
        double mny = fmin(fmin(p0y, p1y), p2y), mxy = fmax(fmax(p0y, p1y), p2y);
        double mnx = fmin(fmin(p0x, p1x), p2x), mxx = fmax(fmax(p0x, p1x), p2x);
        double fy0 = fmax(ceil(mny), (double)by0), fy1 = fmin(floor(mxy), (double)(by1 - 1));
        double xmin = fmax(ceil(mnx), (double)bx0), xmax = fmin(floor(mxx), (double)(bx1 - 1));
        /* _affine */
        double e1x = p1x - p0x, e1y = p1y - p0y, e2x = p2x - p0x, e2y = p2y - p0y;
        double det = e1x * e2y - e1y * e2x;
        if (!(fy1 >= fy0) || !(xmax >= xmin) || !(fabs(det) > 1e-12)) continue;
        double inv = 1.0 / det;
        double a1 = e2y * inv, c1 = -e2x * inv;
        double d1 = -(a1 * p0x + c1 * p0y);
        double a2 = -e1y * inv, c2 = e1x * inv;
        double d2 = -(a2 * p0x + c2 * p0y);
        double dz1 = z1v - z0v, dz2 = z2v - z0v;
        double az = dz1 * a1 + dz2 * a2, cz = dz1 * c1 + dz2 * c2;
        double dzc = z0v + dz1 * d1 + dz2 * d2;
        double ea[3] = {a1, a2, -(a1 + a2)}, ec[3] = {c1, c2, -(c1 + c2)}, ed[3] = {d1, d2, 1.0 - (d1 + d2)};
        int64_t iy0 = (int64_t)fy0, iy1 = (int64_t)fy1;
        for (int64_t iy = iy0; iy <= iy1; iy++) {
            double y = (double)iy;
            double lo = xmin - 1e-9, hi = xmax + 1e-9;
            int out = 0;
            for (int k = 0; k < 3; k++) {
                double at = ea[k];
                double rhs = -(ec[k] * y + ed[k]);
                if (at > eps) { double b = rhs / at; lo = fmax(lo, b); }
                else if (at < -eps) { double b = rhs / at; hi = fmin(hi, b); }
                else if (rhs > 1e-9) out = 1;
            }
            if (out) continue;
            double xl = ceil(lo - 1e-9), xr = floor(hi + 1e-9);
            double nd = xr - xl + 1.0;
            if (!(nd > 0)) continue;
            int64_t n = (int64_t)nd;
            double zz0 = az * xl + cz * y + dzc;
            int64_t pix0 = iy * (int64_t)w + (int64_t)xl;
            for (int64_t off = 0; off < n; off++) {
                double z = zz0 + az * (double)off;
                int64_t pix = pix0 + off;
                if (z >= Z[pix]) {
                    Z[pix] = z;
                    TO[pix] = (int32_t)f;
                    if (B != NULL) {
                        double fx = xl + (double)off;
                        double b1 = a1 * fx + c1 * y + d1;
                        double b2 = a2 * fx + c2 * y + d2;
                        B[3 * pix] = (float)(1.0 - b1 - b2);
                        B[3 * pix + 1] = (float)b1;
                        B[3 * pix + 2] = (float)b2;
                    }
                }
            }
        }
    }
    Py_END_ALLOW_THREADS
    release(&pts); release(&tris); release(&dep); release(&tri_out); release(&zb); release(&bary);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "triangle vertex index out of range of the points");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* project_texels(xs f32 (V,), ys f32 (V,), zs f32 (V,), c0 c1 c2 i32 (M,), b0 b1 b2 f32 (M,),
 *                texel_triangle i64 (M,), cos_tri f32 (F,), zbuf f64 (zh*zw), zh, zw, tol,
 *                out_index i64 (M,), out_xy f32 (M*2)) -> count
 * The texels of texture_with_confidence the photo sees: facing (cos > 0), their interpolated
 * position inside the z-buffer's image and not behind it by more than tol. */
static PyObject *project_texels(PyObject *self, PyObject *args) {
    PyObject *o[15];
    Py_ssize_t zh, zw;
    double tol;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOnndOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &o[9], &o[10], &o[11], &zh, &zw, &tol, &o[12], &o[13]))
        return NULL;
    Py_buffer b[14];
    for (int i = 0; i < 14; i++) b[i].obj = NULL;
    int ok = 1;
    Py_ssize_t nv = -1, m = -1, nf = -1;
#define GET(i, wr, isz, cnt, nm) if (ok && get_buffer(o[i], &b[i], wr, isz, cnt, nm, 0) < 0) ok = 0;
    GET(0, 0, 4, -1, "xs");
    if (ok) nv = b[0].len / 4;
    GET(1, 0, 4, nv, "ys");
    GET(2, 0, 4, nv, "zs");
    GET(3, 0, 4, -1, "c0");
    if (ok) m = b[3].len / 4;
    GET(4, 0, 4, m, "c1");
    GET(5, 0, 4, m, "c2");
    GET(6, 0, 4, m, "b0");
    GET(7, 0, 4, m, "b1");
    GET(8, 0, 4, m, "b2");
    GET(9, 0, 8, m, "texel_triangle");
    GET(10, 0, 4, -1, "cos_tri");
    if (ok) nf = b[10].len / 4;
    GET(11, 0, 8, zh * zw, "zbuf");
    GET(12, 1, 8, m, "out_index");
    GET(13, 1, 4, 2 * m, "out_xy");
#undef GET
    if (!ok) {
        for (int i = 0; i < 14; i++) release(&b[i]);
        return NULL;
    }
    const float *X = b[0].buf, *Y = b[1].buf, *ZS = b[2].buf;
    const int32_t *C0 = b[3].buf, *C1 = b[4].buf, *C2 = b[5].buf;
    const float *B0 = b[6].buf, *B1 = b[7].buf, *B2 = b[8].buf;
    const int64_t *TT = b[9].buf;
    const float *COS = b[10].buf;
    const double *ZB = b[11].buf;
    int64_t *OI = b[12].buf;
    float *OXY = b[13].buf;
    Py_ssize_t count = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++) {
        int64_t t = TT[i];
        if (t < 0 || t >= nf) { bad = 1; break; }
        if (!(COS[t] > 0.0f)) continue;
        int32_t v0 = C0[i], v1 = C1[i], v2 = C2[i];
        if (v0 < 0 || v1 < 0 || v2 < 0 || v0 >= nv || v1 >= nv || v2 >= nv) { bad = 1; break; }
        float w0 = B0[i], w1 = B1[i], w2 = B2[i];
        float tx = X[v0] * w0 + X[v1] * w1;
        tx = tx + X[v2] * w2;
        float ty = Y[v0] * w0 + Y[v1] * w1;
        ty = ty + Y[v2] * w2;
        float tz = ZS[v0] * w0 + ZS[v1] * w1;
        tz = tz + ZS[v2] * w2;
        float rx = rintf(tx), ry = rintf(ty);
        if (!(rx >= 0.0f && rx < (float)zw && ry >= 0.0f && ry < (float)zh)) continue;
        Py_ssize_t xi = (Py_ssize_t)rx, yi = (Py_ssize_t)ry;
        if (xi >= zw || yi >= zh) continue;
        if (!((double)tz >= ZB[yi * zw + xi] - tol)) continue;
        OI[count] = i;
        OXY[2 * count] = tx;
        OXY[2 * count + 1] = ty;
        count++;
    }
    Py_END_ALLOW_THREADS
    for (int i = 0; i < 14; i++) release(&b[i]);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "texel corner or triangle index out of range");
        return NULL;
    }
    return PyLong_FromSsize_t(count);
}

/* texel_map(tri_k i32 (h*w), w, x0, y0, x1, y1, keep i64 (F',), coef f64 (F'*6), tri_out i32 (h*w),
 *           texel f32 (h*w*2)) -> covered pixel count
 * For each pixel of the box drawn by triangle k of the kept list: its model row keep[k] and the
 * texture px (ax*x + cy*y + d per axis, coef = ax0 cy0 d0 ax1 cy1 d1: renderer.texel_at). */
static PyObject *texel_map(PyObject *self, PyObject *args) {
    PyObject *o_tk, *o_keep, *o_coef, *o_tri, *o_tex;
    Py_ssize_t w, bx0, by0, bx1, by1;
    if (!PyArg_ParseTuple(args, "OnnnnnOOOO", &o_tk, &w, &bx0, &by0, &bx1, &by1, &o_keep, &o_coef, &o_tri, &o_tex))
        return NULL;
    Py_buffer tk, keep, coef, tri, tex;
    if (get_buffer(o_tk, &tk, 0, 4, -1, "tri_k", 0) < 0) return NULL;
    Py_ssize_t n = tk.len / 4;
    if (w <= 0 || n % w != 0 || bx0 < 0 || by0 < 0 || bx1 > w || by1 > n / w) {
        release(&tk);
        PyErr_SetString(PyExc_ValueError, "texel_map: box outside the image");
        return NULL;
    }
    if (get_buffer(o_keep, &keep, 0, 8, -1, "keep", 0) < 0) { release(&tk); return NULL; }
    Py_ssize_t nk = keep.len / 8;
    if (get_buffer(o_coef, &coef, 0, 8, 6 * nk, "coef", 0) < 0) { release(&tk); release(&keep); return NULL; }
    if (get_buffer(o_tri, &tri, 1, 4, n, "tri_out", 0) < 0) { release(&tk); release(&keep); release(&coef); return NULL; }
    if (get_buffer(o_tex, &tex, 1, 4, 2 * n, "texel", 0) < 0) {
        release(&tk); release(&keep); release(&coef); release(&tri); return NULL;
    }
    const int32_t *TK = tk.buf;
    const int64_t *K = keep.buf;
    const double *CF = coef.buf;
    int32_t *TR = tri.buf;
    float *TX = tex.buf;
    Py_ssize_t count = 0;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t y = by0; y < by1 && !bad; y++) {
        for (Py_ssize_t x = bx0; x < bx1; x++) {
            Py_ssize_t p = y * w + x;
            int32_t t = TK[p];
            if (t < 0) continue;
            if (t >= nk) { bad = 1; break; }
            const double *c = CF + 6 * (Py_ssize_t)t;
            double xf = (double)x, yf = (double)y;
            TR[p] = (int32_t)K[t];
            TX[2 * p] = (float)(c[0] * xf + c[1] * yf + c[2]);
            TX[2 * p + 1] = (float)(c[3] * xf + c[4] * yf + c[5]);
            count++;
        }
    }
    Py_END_ALLOW_THREADS
    release(&tk); release(&keep); release(&coef); release(&tri); release(&tex);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "triangle id out of range of the kept triangles");
        return NULL;
    }
    return PyLong_FromSsize_t(count);
}

/* lookup_nearest(texel f32 (n*2), coverage bool (n), values bytes (ht*wt*itemsize), ht, wt, itemsize,
 *                out (n*itemsize), x0, y0, x1, y1, w) -> None
 * renderer.lookup for the covered pixels of a box: each takes the value of the nearest texel
 * (rint, clipped to the texture); the other pixels keep `out`. */
static PyObject *lookup_nearest(PyObject *self, PyObject *args) {
    PyObject *o_tex, *o_cov, *o_val, *o_out;
    Py_ssize_t ht, wt, isz, bx0, by0, bx1, by1, w;
    if (!PyArg_ParseTuple(args, "OOOnnnOnnnnn", &o_tex, &o_cov, &o_val, &ht, &wt, &isz, &o_out, &bx0, &by0, &bx1,
                          &by1, &w))
        return NULL;
    Py_buffer tex, cov, val, out;
    if (get_buffer(o_tex, &tex, 0, 4, -1, "texel", 0) < 0) return NULL;
    Py_ssize_t n = tex.len / 8;
    if (w <= 0 || n % w != 0 || bx0 < 0 || by0 < 0 || bx1 > w || by1 > n / w || isz <= 0 || ht <= 0 || wt <= 0) {
        release(&tex);
        PyErr_SetString(PyExc_ValueError, "lookup_nearest: bad sizes");
        return NULL;
    }
    if (get_buffer(o_cov, &cov, 0, 1, n, "coverage", 0) < 0) { release(&tex); return NULL; }
    if (get_buffer(o_val, &val, 0, 1, ht * wt * isz, "values", 0) < 0) { release(&tex); release(&cov); return NULL; }
    if (get_buffer(o_out, &out, 1, 1, n * isz, "out", 0) < 0) {
        release(&tex); release(&cov); release(&val); return NULL;
    }
    const float *T = tex.buf;
    const unsigned char *CV = cov.buf;
    const char *V = val.buf;
    char *O = out.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t y = by0; y < by1; y++) {
        for (Py_ssize_t x = bx0; x < bx1; x++) {
            Py_ssize_t p = y * w + x;
            if (!CV[p]) continue;
            float rx = rintf(T[2 * p]), ry = rintf(T[2 * p + 1]);
            Py_ssize_t xi = !(rx >= 0.0f) ? 0 : (rx > (float)(wt - 1) ? wt - 1 : (Py_ssize_t)rx);
            Py_ssize_t yi = !(ry >= 0.0f) ? 0 : (ry > (float)(ht - 1) ? ht - 1 : (Py_ssize_t)ry);
            memcpy(O + p * isz, V + (yi * wt + xi) * isz, (size_t)isz);
        }
    }
    Py_END_ALLOW_THREADS
    release(&tex); release(&cov); release(&val); release(&out);
    Py_RETURN_NONE;
}

/* sample_mirror(image f32 (h*w*c), weight f32 (h*w), mirror f32 (h*w*2), h, w, c,
 *               colours f32 (h*w*c), mweight f32 (h*w)) -> None
 * fill.sample_mirror: at each texel's mirror position (x < 0: none) the bilinear mean of the
 * colours of the seen (weight > 0) neighbours and the bilinear weight, both normalised by the
 * bilinear share of seen neighbours (den); colours 0 and weight 0 where den <= 0.5 for the
 * weight (as the numpy code, whose cv2.remap (OpenCV 5, float maps, INTER_LINEAR, BORDER_CONSTANT
 * 0) weights the four neighbours by the exact fractions, as here). */
static PyObject *sample_mirror(PyObject *self, PyObject *args) {
    PyObject *o_img, *o_wgt, *o_mir, *o_col, *o_mw;
    Py_ssize_t h, w, c;
    if (!PyArg_ParseTuple(args, "OOOnnnOO", &o_img, &o_wgt, &o_mir, &h, &w, &c, &o_col, &o_mw)) return NULL;
    if (h <= 0 || w <= 0 || c <= 0 || c > 16) {
        PyErr_SetString(PyExc_ValueError, "sample_mirror: bad sizes");
        return NULL;
    }
    Py_buffer img, wgt, mir, col, mw;
    if (get_buffer(o_img, &img, 0, 4, h * w * c, "image", 0) < 0) return NULL;
    if (get_buffer(o_wgt, &wgt, 0, 4, h * w, "weight", 0) < 0) { release(&img); return NULL; }
    if (get_buffer(o_mir, &mir, 0, 4, h * w * 2, "mirror", 0) < 0) { release(&img); release(&wgt); return NULL; }
    if (get_buffer(o_col, &col, 1, 4, h * w * c, "colours", 0) < 0) {
        release(&img); release(&wgt); release(&mir); return NULL;
    }
    if (get_buffer(o_mw, &mw, 1, 4, h * w, "mweight", 0) < 0) {
        release(&img); release(&wgt); release(&mir); release(&col); return NULL;
    }
    const float *I = img.buf, *W = wgt.buf, *M = mir.buf;
    float *CO = col.buf, *MW = mw.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < h * w; p++) {
        float *cp = CO + p * c;
        float mx = M[2 * p], my = M[2 * p + 1];
        for (Py_ssize_t k = 0; k < c; k++) cp[k] = 0.0f;
        MW[p] = 0.0f;
        if (mx < 0.0f) continue;  /* no mirror */
        float fx0 = floorf(mx), fy0 = floorf(my);
        if (!(fx0 < (float)w && fy0 < (float)h)) continue;
        Py_ssize_t x0 = (Py_ssize_t)fx0, y0 = (Py_ssize_t)fy0;
        float ax1 = mx - fx0, ay1 = my - fy0;
        float ax0 = 1.0f - ax1, ay0 = 1.0f - ay1;
        float wt[4] = {ay0 * ax0, ay0 * ax1, ay1 * ax0, ay1 * ax1};
        Py_ssize_t nx[4] = {x0, x0 + 1, x0, x0 + 1}, ny[4] = {y0, y0, y0 + 1, y0 + 1};
        float acc[17] = {0};
        float den = 0.0f, mwgt = 0.0f;
        for (int j = 0; j < 4; j++) {
            Py_ssize_t qx = nx[j], qy = ny[j];
            if (qx < 0 || qy < 0 || qx >= w || qy >= h) continue;  /* border constant 0 */
            Py_ssize_t q = qy * w + qx;
            float wq = W[q];
            mwgt += wq * wt[j];
            if (wq > 0.0f) {
                den += wt[j];
                for (Py_ssize_t k = 0; k < c; k++) acc[k] += I[q * c + k] * wt[j];
            }
        }
        float inv = 1.0f / (den > 1e-6f ? den : 1e-6f);
        for (Py_ssize_t k = 0; k < c; k++) cp[k] = acc[k] * inv;
        MW[p] = den > 0.5f ? mwgt * inv : 0.0f;
    }
    Py_END_ALLOW_THREADS
    release(&img); release(&wgt); release(&mir); release(&col); release(&mw);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"sample_mirror", sample_mirror, METH_VARARGS, "Mirror-texel lookup of the symmetric fill (see faceedit.render.fill)."},
    {"raster", raster, METH_VARARGS, "Scanline rasterizer with a depth test (see faceedit.render.raster)."},
    {"project_texels", project_texels, METH_VARARGS, "The facing texels the photo sees (see faceedit.render.texture)."},
    {"texel_map", texel_map, METH_VARARGS, "Per-pixel model triangle and texture px (see faceedit.render.renderer)."},
    {"lookup_nearest", lookup_nearest, METH_VARARGS, "Nearest-texel lookup of covered pixels (see renderer.lookup)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "Compiled inner loops of faceedit.render.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
