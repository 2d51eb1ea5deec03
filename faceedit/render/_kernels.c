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

#include "../_buffers.h"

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

/* One texel of sample_mirror: the colours (c) and weight at the mirror position of texel p. */
static inline void mirror_texel(const float *I, const float *W, const float *M, Py_ssize_t h, Py_ssize_t w,
                                Py_ssize_t c, Py_ssize_t p, float *cp, float *mwp) {
    float mx = M[2 * p], my = M[2 * p + 1];
    for (Py_ssize_t k = 0; k < c; k++) cp[k] = 0.0f;
    *mwp = 0.0f;
    if (mx < 0.0f) return;  /* no mirror */
    float fx0 = floorf(mx), fy0 = floorf(my);
    if (!(fx0 < (float)w && fy0 < (float)h)) return;
    Py_ssize_t x0 = (Py_ssize_t)fx0, y0 = (Py_ssize_t)fy0;
    float ax1 = mx - fx0, ay1 = my - fy0;
    float ax0 = 1.0f - ax1, ay0 = 1.0f - ay1;
    float wt[4] = {ay0 * ax0, ay0 * ax1, ay1 * ax0, ay1 * ax1};
    Py_ssize_t nx[4] = {x0, x0 + 1, x0, x0 + 1}, ny[4] = {y0, y0, y0 + 1, y0 + 1};
    float acc[16] = {0};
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
    *mwp = den > 0.5f ? mwgt * inv : 0.0f;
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
    for (Py_ssize_t p = 0; p < h * w; p++) mirror_texel(I, W, M, h, w, c, p, CO + p * c, MW + p);
    Py_END_ALLOW_THREADS
    release(&img); release(&wgt); release(&mir); release(&col); release(&mw);
    Py_RETURN_NONE;
}

/* poisson_blocks(t f32 (H*W*C), s f32 (H*W*C), region bool (H*W), known bool (H*W), H, W, C,
 *                y0, x0, bh, bw, f, kf f32 (sh*sw), rf f32 (sh*sw), dsum f32 (sh*sw*C)) -> None
 * poisson.poisson_blend's coarse grid: over the box (y0, x0, bh, bw) cut into f x f blocks
 * (zero beyond the box: sh = ceil(bh/f), sw = ceil(bw/f)), the block means of known, region and
 * (t - s) * known. */
static PyObject *poisson_blocks(PyObject *self, PyObject *args) {
    PyObject *o_t, *o_s, *o_r, *o_k, *o_kf, *o_rf, *o_d;
    Py_ssize_t H, W, C, y0, x0, bh, bw, f;
    if (!PyArg_ParseTuple(args, "OOOOnnnnnnnnOOO", &o_t, &o_s, &o_r, &o_k, &H, &W, &C, &y0, &x0, &bh, &bw, &f,
                          &o_kf, &o_rf, &o_d))
        return NULL;
    if (f < 1 || C < 1 || C > 16 || y0 < 0 || x0 < 0 || bh < 0 || bw < 0 || y0 + bh > H || x0 + bw > W) {
        PyErr_SetString(PyExc_ValueError, "poisson_blocks: box outside the image");
        return NULL;
    }
    Py_ssize_t sh = (bh + f - 1) / f, sw = (bw + f - 1) / f;
    Py_buffer t, s, r, k, kf, rf, d;
    t.obj = s.obj = r.obj = k.obj = kf.obj = rf.obj = d.obj = NULL;
    int ok = get_buffer(o_t, &t, 0, 4, H * W * C, "target", 0) == 0 && get_buffer(o_s, &s, 0, 4, H * W * C, "source", 0) == 0 &&
             get_buffer(o_r, &r, 0, 1, H * W, "region", 0) == 0 && get_buffer(o_k, &k, 0, 1, H * W, "known", 0) == 0 &&
             get_buffer(o_kf, &kf, 1, 4, sh * sw, "kf", 0) == 0 && get_buffer(o_rf, &rf, 1, 4, sh * sw, "rf", 0) == 0 &&
             get_buffer(o_d, &d, 1, 4, sh * sw * C, "dsum", 0) == 0;
    if (!ok) {
        release(&t); release(&s); release(&r); release(&k); release(&kf); release(&rf); release(&d);
        return NULL;
    }
    const float *T = t.buf, *S = s.buf;
    const unsigned char *R = r.buf, *K = k.buf;
    float *KF = kf.buf, *RF = rf.buf, *D = d.buf;
    Py_BEGIN_ALLOW_THREADS
    double norm = 1.0 / (double)(f * f);
    for (Py_ssize_t by = 0; by < sh; by++) {
        for (Py_ssize_t bx = 0; bx < sw; bx++) {
            double nk = 0, nr = 0, acc[16] = {0};
            for (Py_ssize_t yy = by * f; yy < by * f + f && yy < bh; yy++) {
                for (Py_ssize_t xx = bx * f; xx < bx * f + f && xx < bw; xx++) {
                    Py_ssize_t p = (y0 + yy) * W + (x0 + xx);
                    nr += R[p] != 0;
                    if (K[p]) {
                        nk += 1;
                        for (Py_ssize_t c = 0; c < C; c++) acc[c] += (double)(T[p * C + c] - S[p * C + c]);
                    }
                }
            }
            Py_ssize_t q = by * sw + bx;
            KF[q] = (float)(nk * norm);
            RF[q] = (float)(nr * norm);
            for (Py_ssize_t c = 0; c < C; c++) D[q * C + c] = (float)(acc[c] * norm);
        }
    }
    Py_END_ALLOW_THREADS
    release(&t); release(&s); release(&r); release(&k); release(&kf); release(&rf); release(&d);
    Py_RETURN_NONE;
}

/* OpenCV's INTER_LINEAR source position for destination index i scaling by 1/f: index, weight. */
static void linear_src(Py_ssize_t i, Py_ssize_t f, Py_ssize_t n, Py_ssize_t *s0, float *a) {
    float fx = (float)(((double)i + 0.5) * (1.0 / (double)f) - 0.5);
    Py_ssize_t sx = (Py_ssize_t)floorf(fx);
    fx -= (float)sx;
    if (sx < 0) { fx = 0; sx = 0; }
    if (sx >= n - 1) { fx = 0; sx = n - 1; }
    *s0 = sx;
    *a = fx;
}

/* poisson_upsample(hs f32 (sh*sw*C), wg f32 (sh*sw), sh, sw, f, source f32 (H*W*C), region bool (H*W),
 *                  H, W, C, y0, x0, bh, bw, out f32 (H*W*C)) -> None
 * poisson.poisson_blend's last step: on the region pixels of the box, out = source + the coarse
 * correction hs upsampled f times (bilinear as cv2.resize, normalised by the upsampled weight wg). */
static PyObject *poisson_upsample(PyObject *self, PyObject *args) {
    PyObject *o_h, *o_w, *o_s, *o_r, *o_o;
    Py_ssize_t sh, sw, f, H, W, C, y0, x0, bh, bw;
    if (!PyArg_ParseTuple(args, "OOnnnOOnnnnnnnO", &o_h, &o_w, &sh, &sw, &f, &o_s, &o_r, &H, &W, &C, &y0, &x0, &bh,
                          &bw, &o_o))
        return NULL;
    if (f < 1 || C < 1 || C > 16 || sh < 1 || sw < 1 || y0 < 0 || x0 < 0 || y0 + bh > H || x0 + bw > W ||
        bh > sh * f || bw > sw * f) {
        PyErr_SetString(PyExc_ValueError, "poisson_upsample: bad sizes");
        return NULL;
    }
    Py_buffer hb, wb, sb, rb, ob;
    hb.obj = wb.obj = sb.obj = rb.obj = ob.obj = NULL;
    int ok = get_buffer(o_h, &hb, 0, 4, sh * sw * C, "h", 0) == 0 && get_buffer(o_w, &wb, 0, 4, sh * sw, "weight", 0) == 0 &&
             get_buffer(o_s, &sb, 0, 4, H * W * C, "source", 0) == 0 && get_buffer(o_r, &rb, 0, 1, H * W, "region", 0) == 0 &&
             get_buffer(o_o, &ob, 1, 4, H * W * C, "out", 0) == 0;
    if (!ok) {
        release(&hb); release(&wb); release(&sb); release(&rb); release(&ob);
        return NULL;
    }
    const float *HS = hb.buf, *WG = wb.buf, *S = sb.buf;
    const unsigned char *R = rb.buf;
    float *O = ob.buf;
    Py_ssize_t *csx = PyMem_RawMalloc((size_t)(bw > 0 ? bw : 1) * sizeof(Py_ssize_t));
    float *cax = PyMem_RawMalloc((size_t)(bw > 0 ? bw : 1) * sizeof(float));
    if (csx == NULL || cax == NULL) {
        PyMem_RawFree(csx); PyMem_RawFree(cax);
        release(&hb); release(&wb); release(&sb); release(&rb); release(&ob);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t lx = 0; lx < bw; lx++) linear_src(lx, f, sw, &csx[lx], &cax[lx]);  /* per column, once */
    for (Py_ssize_t ly = 0; ly < bh; ly++) {
        Py_ssize_t sy;
        float ay;
        linear_src(ly, f, sh, &sy, &ay);
        Py_ssize_t sy1 = sy + 1 < sh ? sy + 1 : sy;
        for (Py_ssize_t lx = 0; lx < bw; lx++) {
            Py_ssize_t p = (y0 + ly) * W + (x0 + lx);
            if (!R[p]) continue;
            Py_ssize_t sx = csx[lx];
            float ax = cax[lx];
            Py_ssize_t sx1 = sx + 1 < sw ? sx + 1 : sx;
            Py_ssize_t q00 = sy * sw + sx, q01 = sy * sw + sx1, q10 = sy1 * sw + sx, q11 = sy1 * sw + sx1;
            float w00 = WG[q00], w01 = WG[q01], w10 = WG[q10], w11 = WG[q11];
            float den = (1.0f - ay) * ((1.0f - ax) * w00 + ax * w01) + ay * ((1.0f - ax) * w10 + ax * w11);
            float inv = 1.0f / (den > 1e-6f ? den : 1e-6f);
            for (Py_ssize_t c = 0; c < C; c++) {
                float num = (1.0f - ay) * ((1.0f - ax) * HS[q00 * C + c] * w00 + ax * HS[q01 * C + c] * w01) +
                            ay * ((1.0f - ax) * HS[q10 * C + c] * w10 + ax * HS[q11 * C + c] * w11);
                O[p * C + c] = S[p * C + c] + num * inv;
            }
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(csx);
    PyMem_RawFree(cax);
    release(&hb); release(&wb); release(&sb); release(&rb); release(&ob);
    Py_RETURN_NONE;
}

/* fill_prepare(image u8 (h*w*3), conf f32 (h*w), covered bool (h*w), mirror f32 (h*w*2), h, w, keep, margin,
 *              img f32 (h*w*3), guide f32 (h*w*3), guide8 u8 (h*w*3), source u8 (h*w), region bool (h*w),
 *              have bool (h*w)) -> (any region, any seen)
 * The first half of fill.symmetric_fill in one pass: the photo colours as float, the mirror lookup
 * (sample_mirror), the texel classes (source: PHOTO 0 seen, MIRROR 1, SMOOTH 2, 255 outside), the
 * guidance (the mirror colour where the mirror was seen, else the photo's), its bytes, the
 * Poisson region (mirror or smooth) and the texels whose guidance is defined (have). */
static PyObject *fill_prepare(PyObject *self, PyObject *args) {
    PyObject *o[10];
    Py_ssize_t h, w;
    double keep_d, margin_d;
    if (!PyArg_ParseTuple(args, "OOOOnnddOOOOOO", &o[0], &o[1], &o[2], &o[3], &h, &w, &keep_d, &margin_d, &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9]))
        return NULL;
    if (h <= 0 || w <= 0) {
        PyErr_SetString(PyExc_ValueError, "fill_prepare: bad sizes");
        return NULL;
    }
    Py_ssize_t n = h * w;
    Py_ssize_t isz[10] = {1, 4, 1, 4, 4, 4, 1, 1, 1, 1}, cnt[10] = {3 * n, n, n, 2 * n, 3 * n, 3 * n, 3 * n, n, n, n};
    int wr[10] = {0, 0, 0, 0, 1, 1, 1, 1, 1, 1};
    const char *nm[10] = {"image", "confidence", "covered", "mirror", "img", "guide", "guide8", "source", "region", "have"};
    Py_buffer b[10];
    for (int i = 0; i < 10; i++) b[i].obj = NULL;
    for (int i = 0; i < 10; i++) {
        if (get_buffer(o[i], &b[i], wr[i], isz[i], cnt[i], nm[i], 0) < 0) {
            for (int j = 0; j < 10; j++) release(&b[j]);
            return NULL;
        }
    }
    const unsigned char *IM = b[0].buf, *COV = b[2].buf;
    const float *CF = b[1].buf, *M = b[3].buf;
    float *IMG = b[4].buf, *G = b[5].buf;
    unsigned char *G8 = b[6].buf, *SRC = b[7].buf, *REG = b[8].buf, *HAVE = b[9].buf;
    float keep = (float)keep_d, margin = (float)margin_d;
    int any_region = 0, any_seen = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < 3 * n; p++) IMG[p] = (float)IM[p];
    for (Py_ssize_t p = 0; p < n; p++) {
        float mc[3], mconf;
        mirror_texel(IMG, CF, M, h, w, 3, p, mc, &mconf);
        float cf = CF[p];
        int cov = COV[p] != 0;
        int use_mirror = cov && (cf < keep) && (mconf > cf + margin);
        int seen = cov && (cf > 0.0f) && !use_mirror;
        int smooth = cov && !seen && !use_mirror;
        SRC[p] = seen ? 0 : (use_mirror ? 1 : (smooth ? 2 : 255));
        REG[p] = (unsigned char)(use_mirror || smooth);
        any_region |= use_mirror || smooth;
        any_seen |= seen;
        int has_mirror = mconf > 0.0f;
        HAVE[p] = (unsigned char)(has_mirror || (cov && cf > 0.0f));
        for (int k = 0; k < 3; k++) {
            float g = has_mirror ? mc[k] : IMG[3 * p + k];
            G[3 * p + k] = g;
            float g5 = g + 0.5f;
            G8[3 * p + k] = (unsigned char)(g5 < 0.0f ? 0.0f : (g5 > 255.0f ? 255.0f : g5));
        }
    }
    Py_END_ALLOW_THREADS
    for (int i = 0; i < 10; i++) release(&b[i]);
    return Py_BuildValue("(OO)", any_region ? Py_True : Py_False, any_seen ? Py_True : Py_False);
}

/* block_mean_masked(image u8 (h*w*c), mask bool (h*w), h, w, c, f, num f32 (sh*sw*c), den f32 (sh*sw)) -> None
 * texture._fill_from_visible's small grid (h, w multiples of f; sh = h/f, sw = w/f): block means of
 * image * mask and of mask (as cv2.resize INTER_AREA by an integer factor). */
static PyObject *block_mean_masked(PyObject *self, PyObject *args) {
    PyObject *o_im, *o_m, *o_num, *o_den;
    Py_ssize_t h, w, c, f;
    if (!PyArg_ParseTuple(args, "OOnnnnOO", &o_im, &o_m, &h, &w, &c, &f, &o_num, &o_den)) return NULL;
    if (f < 1 || h % f || w % f || c < 1 || c > 16 || h <= 0 || w <= 0) {
        PyErr_SetString(PyExc_ValueError, "block_mean_masked: sizes must be multiples of the factor");
        return NULL;
    }
    Py_ssize_t sh = h / f, sw = w / f;
    Py_buffer im, m, num, den;
    im.obj = m.obj = num.obj = den.obj = NULL;
    int ok = get_buffer(o_im, &im, 0, 1, h * w * c, "image", 0) == 0 && get_buffer(o_m, &m, 0, 1, h * w, "mask", 0) == 0 &&
             get_buffer(o_num, &num, 1, 4, sh * sw * c, "num", 0) == 0 && get_buffer(o_den, &den, 1, 4, sh * sw, "den", 0) == 0;
    if (!ok) {
        release(&im); release(&m); release(&num); release(&den);
        return NULL;
    }
    const unsigned char *I = im.buf, *MK = m.buf;
    float *NU = num.buf, *DE = den.buf;
    Py_BEGIN_ALLOW_THREADS
    double norm = 1.0 / (double)(f * f);
    for (Py_ssize_t by = 0; by < sh; by++) {
        for (Py_ssize_t bx = 0; bx < sw; bx++) {
            double cnt = 0, acc[16] = {0};
            for (Py_ssize_t yy = by * f; yy < by * f + f; yy++) {
                for (Py_ssize_t xx = bx * f; xx < bx * f + f; xx++) {
                    Py_ssize_t p = yy * w + xx;
                    if (!MK[p]) continue;
                    cnt += 1;
                    for (Py_ssize_t k = 0; k < c; k++) acc[k] += I[p * c + k];
                }
            }
            Py_ssize_t q = by * sw + bx;
            DE[q] = (float)(cnt * norm);
            for (Py_ssize_t k = 0; k < c; k++) NU[q * c + k] = (float)(acc[k] * norm);
        }
    }
    Py_END_ALLOW_THREADS
    release(&im); release(&m); release(&num); release(&den);
    Py_RETURN_NONE;
}

/* upsample_fill(small f32 (sh*sw*c), sh, sw, c, f, mask bool (h*w), h, w, image u8 (h*w*c)
 *               [, float_copy f32 (h*w*c) | None]) -> None
 * texture._fill_from_visible's last step: where mask is False, image = the small grid upsampled f
 * times (bilinear as cv2.resize INTER_LINEAR), clipped to 0..255 and truncated to bytes; the same
 * bytes also written (as floats) into float_copy when given. */
static PyObject *upsample_fill(PyObject *self, PyObject *args) {
    PyObject *o_s, *o_m, *o_im, *o_fl = Py_None;
    Py_ssize_t sh, sw, c, f, h, w;
    if (!PyArg_ParseTuple(args, "OnnnnOnnO|O", &o_s, &sh, &sw, &c, &f, &o_m, &h, &w, &o_im, &o_fl)) return NULL;
    if (f < 1 || sh < 1 || sw < 1 || c < 1 || c > 16 || h > sh * f || w > sw * f || h <= 0 || w <= 0) {
        PyErr_SetString(PyExc_ValueError, "upsample_fill: bad sizes");
        return NULL;
    }
    Py_buffer sm, m, im, fl;
    sm.obj = m.obj = im.obj = fl.obj = NULL;
    fl.buf = NULL;
    int ok = get_buffer(o_s, &sm, 0, 4, sh * sw * c, "small", 0) == 0 && get_buffer(o_m, &m, 0, 1, h * w, "mask", 0) == 0 &&
             get_buffer(o_im, &im, 1, 1, h * w * c, "image", 0) == 0 &&
             get_buffer(o_fl, &fl, 1, 4, h * w * c, "float_copy", 1) == 0;
    if (!ok) {
        release(&sm); release(&m); release(&im); release(&fl);
        return NULL;
    }
    const float *S = sm.buf;
    const unsigned char *MK = m.buf;
    unsigned char *I = im.buf;
    float *FL = fl.buf;
    Py_ssize_t *csx = PyMem_RawMalloc((size_t)w * sizeof(Py_ssize_t));
    float *cax = PyMem_RawMalloc((size_t)w * sizeof(float));
    if (csx == NULL || cax == NULL) {
        PyMem_RawFree(csx); PyMem_RawFree(cax);
        release(&sm); release(&m); release(&im); release(&fl);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t x = 0; x < w; x++) linear_src(x, f, sw, &csx[x], &cax[x]);  /* per column, once */
    for (Py_ssize_t y = 0; y < h; y++) {
        Py_ssize_t sy;
        float ay;
        linear_src(y, f, sh, &sy, &ay);
        Py_ssize_t sy1 = sy + 1 < sh ? sy + 1 : sy;
        for (Py_ssize_t x = 0; x < w; x++) {
            Py_ssize_t p = y * w + x;
            if (MK[p]) continue;
            Py_ssize_t sx = csx[x];
            float ax = cax[x];
            Py_ssize_t sx1 = sx + 1 < sw ? sx + 1 : sx;
            for (Py_ssize_t k = 0; k < c; k++) {
                float v = (1.0f - ay) * ((1.0f - ax) * S[(sy * sw + sx) * c + k] + ax * S[(sy * sw + sx1) * c + k]) +
                          ay * ((1.0f - ax) * S[(sy1 * sw + sx) * c + k] + ax * S[(sy1 * sw + sx1) * c + k]);
                unsigned char byte = (unsigned char)(v < 0.0f ? 0.0f : (v > 255.0f ? 255.0f : v));
                I[p * c + k] = byte;
                if (FL != NULL) FL[p * c + k] = (float)byte;
            }
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(csx);
    PyMem_RawFree(cax);
    release(&sm); release(&m); release(&im); release(&fl);
    Py_RETURN_NONE;
}

/* texel_coefficients(points f64 (V,2), tris i64 (F',3), corner_px f64 (F*6), keep i64 (F',), coef f64 (F'*6))
 * renderer.texel_coefficients of the triangles tris (rows keep of corner_px): per triangle the affine
 * map image px -> texture px, (ax, cy, d) for x then y. */
static PyObject *texel_coefficients(PyObject *self, PyObject *args) {
    PyObject *o_p, *o_t, *o_c, *o_k, *o_o;
    if (!PyArg_ParseTuple(args, "OOOOO", &o_p, &o_t, &o_c, &o_k, &o_o)) return NULL;
    Py_buffer pb, tb, cb, kb, ob;
    pb.obj = tb.obj = cb.obj = kb.obj = ob.obj = NULL;
    int ok = get_buffer(o_p, &pb, 0, 8, -1, "points", 0) == 0 && get_buffer(o_t, &tb, 0, 8, -1, "triangles", 0) == 0;
    Py_ssize_t nv = ok ? pb.len / 16 : 0, nt = ok ? tb.len / 24 : 0;
    ok = ok && get_buffer(o_c, &cb, 0, 8, -1, "corner_px", 0) == 0 && get_buffer(o_k, &kb, 0, 8, nt, "keep", 0) == 0 &&
         get_buffer(o_o, &ob, 1, 8, 6 * nt, "coef", 0) == 0;
    if (!ok) {
        release(&pb); release(&tb); release(&cb); release(&kb); release(&ob);
        return NULL;
    }
    Py_ssize_t nf = cb.len / 48;
    const double *P = pb.buf, *CP = cb.buf;
    const int64_t *T = tb.buf, *K = kb.buf;
    double *O = ob.buf;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < nt; i++) {
        int64_t i0 = T[3 * i], i1 = T[3 * i + 1], i2 = T[3 * i + 2], r = K[i];
        if (i0 < 0 || i1 < 0 || i2 < 0 || i0 >= nv || i1 >= nv || i2 >= nv || r < 0 || r >= nf) { bad = 1; break; }
        double p0x = P[2 * i0], p0y = P[2 * i0 + 1];
        double e1x = P[2 * i1] - p0x, e1y = P[2 * i1 + 1] - p0y, e2x = P[2 * i2] - p0x, e2y = P[2 * i2 + 1] - p0y;
        double det = e1x * e2y - e1y * e2x;
        double inv = 1.0 / (fabs(det) > 1e-12 ? det : 1.0);
        double a1 = e2y * inv, c1 = -e2x * inv;
        double d1 = -(a1 * p0x + c1 * p0y);
        double a2 = -e1y * inv, c2 = e1x * inv;
        double d2 = -(a2 * p0x + c2 * p0y);
        const double *c = CP + 6 * r;
        for (int k = 0; k < 2; k++) {
            double u1 = c[2 + k] - c[k], u2 = c[4 + k] - c[k];
            O[6 * i + 3 * k] = u1 * a1 + u2 * a2;
            O[6 * i + 3 * k + 1] = u1 * c1 + u2 * c2;
            O[6 * i + 3 * k + 2] = c[k] + u1 * d1 + u2 * d2;
        }
    }
    Py_END_ALLOW_THREADS
    release(&pb); release(&tb); release(&cb); release(&kb); release(&ob);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "texel_coefficients: index out of range");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* facing_cosine(v f32 (N*3), tris i64 (F*3), vx, vy, vz, normalize, out f32 (F,)) -> None
 * texture.facing_cosine: per triangle the dot of its (float32) normal cross(b - a, c - a) with
 * the view direction, divided by the normal's length when normalize (at least 1e-12). */
static PyObject *facing_cosine(PyObject *self, PyObject *args) {
    PyObject *o_v, *o_t, *o_o;
    double vx, vy, vz;
    int normalize;
    if (!PyArg_ParseTuple(args, "OOdddpO", &o_v, &o_t, &vx, &vy, &vz, &normalize, &o_o)) return NULL;
    Py_buffer vb, tb, ob;
    vb.obj = tb.obj = ob.obj = NULL;
    int ok = get_buffer(o_v, &vb, 0, 4, -1, "vertices", 0) == 0 && get_buffer(o_t, &tb, 0, 8, -1, "triangles", 0) == 0;
    Py_ssize_t nv = ok ? vb.len / 12 : 0, nf = ok ? tb.len / 24 : 0;
    ok = ok && get_buffer(o_o, &ob, 1, 4, nf, "out", 0) == 0;
    if (!ok) {
        release(&vb); release(&tb); release(&ob);
        return NULL;
    }
    const float *V = vb.buf;
    const int64_t *T = tb.buf;
    float *O = ob.buf;
    float wx = (float)vx, wy = (float)vy, wz = (float)vz;
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < nf; f++) {
        int64_t i0 = T[3 * f], i1 = T[3 * f + 1], i2 = T[3 * f + 2];
        if (i0 < 0 || i1 < 0 || i2 < 0 || i0 >= nv || i1 >= nv || i2 >= nv) { bad = 1; break; }
        const float *a = V + 3 * i0, *b = V + 3 * i1, *c = V + 3 * i2;
        float e1x = b[0] - a[0], e1y = b[1] - a[1], e1z = b[2] - a[2];
        float e2x = c[0] - a[0], e2y = c[1] - a[1], e2z = c[2] - a[2];
        float nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
        float d = nx * wx + ny * wy + nz * wz;
        if (normalize) {
            float len = sqrtf(nx * nx + ny * ny + nz * nz);
            d = d / (len > 1e-12f ? len : 1e-12f);
        }
        O[f] = d;
    }
    Py_END_ALLOW_THREADS
    release(&vb); release(&tb); release(&ob);
    if (bad) {
        PyErr_SetString(PyExc_IndexError, "facing_cosine: vertex index out of range");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* laplacian_system(boundary f32 (h*w*c), known bool (h*w), region bool (h*w), domain bool (h*w), h, w, c,
 *                  index i64 (h*w) out, indptr i64 (n+1) out, indices i32 (5n) out, data f64 (5n) out,
 *                  rhs f64 (n*c) out) -> nnz
 * poisson.harmonic_correction's sparse system, as the numpy code builds it: unknowns = region
 * pixels in row-major order; row i: -1 for each 4-neighbour in the region and in the domain,
 * diagonal screening + the number of neighbours in the domain; rhs: the boundary values of the
 * known neighbours in the domain (summed right, left, down, up).  CSR with sorted columns (the
 * matrix is symmetric: also its CSC). */
static PyObject *laplacian_system(PyObject *self, PyObject *args) {
    PyObject *o[9];
    Py_ssize_t h, w, c;
    double screen;
    if (!PyArg_ParseTuple(args, "OOOOnnndOOOOO", &o[0], &o[1], &o[2], &o[3], &h, &w, &c, &screen, &o[4], &o[5], &o[6],
                          &o[7], &o[8]))
        return NULL;
    if (h <= 0 || w <= 0 || c <= 0 || c > 16) {
        PyErr_SetString(PyExc_ValueError, "laplacian_system: bad sizes");
        return NULL;
    }
    Py_buffer b[9];
    for (int i = 0; i < 9; i++) b[i].obj = NULL;
    Py_ssize_t n = h * w;
    int ok = get_buffer(o[0], &b[0], 0, 4, n * c, "boundary", 0) == 0 && get_buffer(o[1], &b[1], 0, 1, n, "known", 0) == 0 &&
             get_buffer(o[2], &b[2], 0, 1, n, "region", 0) == 0 && get_buffer(o[3], &b[3], 0, 1, n, "domain", 0) == 0 &&
             get_buffer(o[4], &b[4], 1, 8, n, "index", 0) == 0;
    Py_ssize_t nu = 0;
    if (ok) {
        const unsigned char *R = b[2].buf;
        for (Py_ssize_t p = 0; p < n; p++) nu += R[p] != 0;
        ok = get_buffer(o[5], &b[5], 1, 8, nu + 1, "indptr", 0) == 0 && get_buffer(o[6], &b[6], 1, 4, 5 * nu, "indices", 0) == 0 &&
             get_buffer(o[7], &b[7], 1, 8, 5 * nu, "data", 0) == 0 && get_buffer(o[8], &b[8], 1, 8, nu * c, "rhs", 0) == 0;
    }
    if (!ok) {
        for (int i = 0; i < 9; i++) release(&b[i]);
        return NULL;
    }
    const float *BD = b[0].buf;
    const unsigned char *K = b[1].buf, *R = b[2].buf, *DM = b[3].buf;
    int64_t *IX = b[4].buf, *IP = b[5].buf;
    int32_t *IN = b[6].buf;
    double *DA = b[7].buf, *RH = b[8].buf;
    Py_ssize_t nnz = 0;
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t k = 0;
    for (Py_ssize_t p = 0; p < n; p++) IX[p] = R[p] ? k++ : -1;
    k = 0;
    /* neighbour offsets in the numpy code's order (right, left, down, up) for diag and rhs */
    const int dy[4] = {0, 0, 1, -1}, dx[4] = {1, -1, 0, 0};
    for (Py_ssize_t y = 0; y < h; y++) {
        for (Py_ssize_t x = 0; x < w; x++) {
            Py_ssize_t p = y * w + x;
            if (!R[p]) continue;
            double diag = screen;
            double *rh = RH + k * c;
            for (Py_ssize_t ch = 0; ch < c; ch++) rh[ch] = 0.0;
            int unk[4] = {0, 0, 0, 0};
            for (int d = 0; d < 4; d++) {
                Py_ssize_t qy = y + dy[d], qx = x + dx[d];
                if (qy < 0 || qy >= h || qx < 0 || qx >= w) continue;
                Py_ssize_t q = qy * w + qx;
                if (!DM[q]) continue;
                diag += 1.0;
                if (R[q]) unk[d] = 1;
                if (K[q])
                    for (Py_ssize_t ch = 0; ch < c; ch++) rh[ch] += (double)BD[q * c + ch];
            }
            IP[k] = nnz;
            /* sorted columns: up, left, self, right, down */
            if (unk[3]) { IN[nnz] = (int32_t)IX[p - w]; DA[nnz++] = -1.0; }
            if (unk[1]) { IN[nnz] = (int32_t)IX[p - 1]; DA[nnz++] = -1.0; }
            IN[nnz] = (int32_t)k; DA[nnz++] = diag;
            if (unk[0]) { IN[nnz] = (int32_t)IX[p + 1]; DA[nnz++] = -1.0; }
            if (unk[2]) { IN[nnz] = (int32_t)IX[p + w]; DA[nnz++] = -1.0; }
            k++;
        }
    }
    IP[k] = nnz;
    Py_END_ALLOW_THREADS
    for (int i = 0; i < 9; i++) release(&b[i]);
    return PyLong_FromSsize_t(nnz);
}


/* harmonic_sor(values f32 (h*w*c) in/out, kind u8 (h*w), h, w, c, screen, omega, tol, max_sweeps) -> sweeps
 * An iterative solve of poisson.harmonic_correction's system on a small grid: kind 0 = outside the
 * domain (a Neumann border: left out), 1 = known (values fixed: the boundary), 2 = unknown (values:
 * the initial guess in, the solution out).  Red-black successive over-relaxation: an unknown
 * becomes (1 - omega) * itself + omega * (the sum of its in-domain 4-neighbours' values) /
 * (their number + screen), the cells with (x + y) even first, then the odd ones (each half uses
 * only the other's values, so the order within a half does not matter); sweeps until the largest
 * change of a sweep is below tol (grey levels) or max_sweeps.  Returns the sweeps made. */
static PyObject *harmonic_sor(PyObject *self, PyObject *args) {
    PyObject *o_v, *o_k;
    Py_ssize_t h, w, c, max_sweeps;
    double screen, omega_d, tol_d;
    if (!PyArg_ParseTuple(args, "OOnnndddn", &o_v, &o_k, &h, &w, &c, &screen, &omega_d, &tol_d, &max_sweeps))
        return NULL;
    if (h <= 0 || w <= 0 || c <= 0 || c > 16 || !(omega_d > 0.0 && omega_d < 2.0)) {
        PyErr_SetString(PyExc_ValueError, "harmonic_sor: bad sizes or relaxation factor");
        return NULL;
    }
    Py_buffer vb, kb;
    vb.obj = kb.obj = NULL;
    Py_ssize_t n = h * w;
    if (get_buffer(o_v, &vb, 1, 4, n * c, "values", 0) < 0) return NULL;
    if (get_buffer(o_k, &kb, 0, 1, n, "kind", 0) < 0) { release(&vb); return NULL; }
    float *V = vb.buf;
    const unsigned char *K = kb.buf;
    Py_ssize_t nu = 0;
    for (Py_ssize_t p = 0; p < n; p++) nu += K[p] == 2;
    /* the unknowns, even cells first: their index and 4 neighbours (-1: not in the domain) */
    int32_t *cell = PyMem_RawMalloc((size_t)(nu > 0 ? nu : 1) * 5 * sizeof(int32_t));
    float *inv = PyMem_RawMalloc((size_t)(nu > 0 ? nu : 1) * sizeof(float));
    if (cell == NULL || inv == NULL) {
        PyMem_RawFree(cell); PyMem_RawFree(inv);
        release(&vb); release(&kb);
        return PyErr_NoMemory();
    }
    Py_ssize_t sweeps = 0, n_even = 0;
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t k = 0;
    for (int parity = 0; parity < 2; parity++) {
        for (Py_ssize_t y = 0; y < h; y++) {
            for (Py_ssize_t x = (y + parity) & 1; x < w; x += 2) {
                Py_ssize_t p = y * w + x;
                if (K[p] != 2) continue;
                int32_t *e = cell + 5 * k;
                e[0] = (int32_t)p;
                int nb = 0;
                Py_ssize_t q[4] = {x + 1 < w ? p + 1 : -1, x > 0 ? p - 1 : -1, y + 1 < h ? p + w : -1, y > 0 ? p - w : -1};
                for (int d = 0; d < 4; d++) {
                    int in = q[d] >= 0 && K[q[d]] != 0;
                    e[1 + d] = in ? (int32_t)q[d] : -1;
                    nb += in;
                }
                inv[k] = (float)(1.0 / ((double)nb + screen));
                k++;
            }
        }
        if (parity == 0) n_even = k;
    }
    (void)n_even;
    const float omega = (float)omega_d, tol = (float)tol_d;
    while (sweeps < max_sweeps && c == 3) {  /* the colour case, unrolled */
        float change = 0.0f;
        for (Py_ssize_t i = 0; i < nu; i++) {
            const int32_t *e = cell + 5 * i;
            float *vp = V + (Py_ssize_t)e[0] * 3;
            float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f;
            for (int d = 0; d < 4; d++) {
                if (e[1 + d] < 0) continue;
                const float *q = V + (Py_ssize_t)e[1 + d] * 3;
                s0 += q[0]; s1 += q[1]; s2 += q[2];
            }
            float d0 = omega * (s0 * inv[i] - vp[0]), d1 = omega * (s1 * inv[i] - vp[1]), d2 = omega * (s2 * inv[i] - vp[2]);
            vp[0] += d0; vp[1] += d1; vp[2] += d2;
            float a = fmaxf(fmaxf(fabsf(d0), fabsf(d1)), fabsf(d2));
            if (a > change) change = a;
        }
        sweeps++;
        if (!(change >= tol)) break;
    }
    while (sweeps < max_sweeps && c != 3) {
        float change = 0.0f;
        for (Py_ssize_t i = 0; i < nu; i++) {
            const int32_t *e = cell + 5 * i;
            float *vp = V + (Py_ssize_t)e[0] * c;
            for (Py_ssize_t ch = 0; ch < c; ch++) {
                float sum = 0.0f;
                for (int d = 0; d < 4; d++)
                    if (e[1 + d] >= 0) sum += V[(Py_ssize_t)e[1 + d] * c + ch];
                float delta = omega * (sum * inv[i] - vp[ch]);
                vp[ch] += delta;
                float a = fabsf(delta);
                if (a > change) change = a;
            }
        }
        sweeps++;
        if (!(change >= tol)) break;
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(cell);
    PyMem_RawFree(inv);
    release(&vb); release(&kb);
    return PyLong_FromSsize_t(sweeps);
}


/* texture_bytes(values f32 (n*c), covered bool (n), outside u8 (n*c), n, c, image u8 (n*c) out) -> None
 * fill._blend_filled's last step: on covered texels clip(values + 0.5, 0, 255) truncated to a byte
 * (as numpy's clip then astype; NaN -> 0), elsewhere the byte of outside. */
static PyObject *texture_bytes(PyObject *self, PyObject *args) {
    PyObject *o_v, *o_c, *o_o, *o_i;
    Py_ssize_t n, c;
    if (!PyArg_ParseTuple(args, "OOOnnO", &o_v, &o_c, &o_o, &n, &c, &o_i)) return NULL;
    if (n < 0 || c <= 0) {
        PyErr_SetString(PyExc_ValueError, "texture_bytes: bad sizes");
        return NULL;
    }
    Py_buffer vb, cb, ob, ib;
    vb.obj = cb.obj = ob.obj = ib.obj = NULL;
    int ok = get_buffer(o_v, &vb, 0, 4, n * c, "values", 0) == 0 && get_buffer(o_c, &cb, 0, 1, n, "covered", 0) == 0 &&
             get_buffer(o_o, &ob, 0, 1, n * c, "outside", 0) == 0 && get_buffer(o_i, &ib, 1, 1, n * c, "image", 0) == 0;
    if (!ok) {
        release(&vb); release(&cb); release(&ob); release(&ib);
        return NULL;
    }
    const float *V = vb.buf;
    const unsigned char *CV = cb.buf, *OU = ob.buf;
    unsigned char *I = ib.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < n; p++) {
        if (!CV[p]) {
            for (Py_ssize_t k = 0; k < c; k++) I[p * c + k] = OU[p * c + k];
            continue;
        }
        for (Py_ssize_t k = 0; k < c; k++) {
            float v = V[p * c + k] + 0.5f;
            I[p * c + k] = !(v >= 0.0f) ? 0 : (v >= 255.0f ? 255 : (unsigned char)v);
        }
    }
    Py_END_ALLOW_THREADS
    release(&vb); release(&cb); release(&ob); release(&ib);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"texture_bytes", texture_bytes, METH_VARARGS, "Blended colours to bytes on covered texels (fill)."},
    {"harmonic_sor", harmonic_sor, METH_VARARGS, "Red-black SOR of the harmonic correction on a small grid."},
    {"laplacian_system", laplacian_system, METH_VARARGS, "The sparse system of poisson.harmonic_correction."},
    {"facing_cosine", facing_cosine, METH_VARARGS, "Cosine between triangle normals and a view direction."},
    {"texel_coefficients", texel_coefficients, METH_VARARGS, "Per-triangle affine map image px -> texture px."},
    {"fill_prepare", fill_prepare, METH_VARARGS, "Texel classes and guidance of the symmetric fill, one pass."},
    {"block_mean_masked", block_mean_masked, METH_VARARGS, "Masked block means (texture._fill_from_visible)."},
    {"upsample_fill", upsample_fill, METH_VARARGS, "Bilinear upsampling written where a mask is False."},
    {"poisson_blocks", poisson_blocks, METH_VARARGS, "Coarse-grid block means of poisson_blend."},
    {"poisson_upsample", poisson_upsample, METH_VARARGS, "Upsampled correction added on the region (poisson_blend)."},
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
