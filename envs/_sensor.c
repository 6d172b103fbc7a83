/* The gel sensor's per-step chains in C: indentation, shear and shading (``envs._sensor``).
 *
 * One pass per chain over each pad's pixels, instead of the dozens of NumPy and OpenCV calls that
 * each started cold after the physics and the camera's rendering (BENCHMARKS.md, suite v1). The
 * Python modules keep the specifications (``envs.tactile``, ``envs.shear``, ``envs.gel_shading``)
 * and the scalar work (contact scans, poses, anchors); these functions take their arrays through
 * the buffer protocol (C-contiguous, checked for type and size) and write into the caller's.
 *
 * Arithmetic: float32 where the arrays are float32, double where the specification sums in double;
 * IEEE operations only (no fast-math, no contraction into FMA: built with -ffp-contract=off), so
 * vectorised and scalar code give the same bits and an observation is the same in every process.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* ------------------------------------------------------------------------------------------ */
/* Buffers */

typedef struct {
    Py_buffer view;
    int held;
} Buf;

/* Gets ``obj``'s buffer as ``n`` C-contiguous items of type ``fmt`` ('f', 'd', 'i', 'h', 'B'). */
static int get_buf(PyObject *obj, Buf *b, char fmt, Py_ssize_t n, int writable, const char *name) {
    b->held = 0;
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) < 0) {
        PyErr_Format(PyExc_ValueError,
                     "%s: expected a C-contiguous%s array, found %R; fix: pass np.ascontiguousarray(...)",
                     name, writable ? " writable" : "", (PyObject *)Py_TYPE(obj));
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    char found = f[0];
    if (fmt == 'i' && found == 'l' && b->view.itemsize == 4) found = 'i';
    if (found != fmt || f[1] != '\0') {
        PyErr_Format(PyExc_TypeError, "%s: expected items of type '%c' (struct format), found '%s'; fix: convert with .astype",
                     name, fmt, b->view.format ? b->view.format : "B");
        return -1;
    }
    if (b->view.len != n * b->view.itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items, found %zd; fix: pass arrays of the sensor's shapes",
                     name, n, (Py_ssize_t)(b->view.len / b->view.itemsize));
        return -1;
    }
    return 0;
}

/* The number of ``itemsize``-byte items in ``obj``'s buffer, or -1 with an error set. */
static Py_ssize_t item_count(PyObject *obj, Py_ssize_t itemsize, const char *name) {
    Py_buffer v;
    if (PyObject_GetBuffer(obj, &v, PyBUF_C_CONTIGUOUS) < 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous array, found %R; fix: pass np.ascontiguousarray(...)", name,
                     (PyObject *)Py_TYPE(obj));
        return -1;
    }
    Py_ssize_t n = v.len / itemsize;
    PyBuffer_Release(&v);
    return n;
}

/* Releases the ``n`` buffers; None if the call went through (``ok``), else NULL (an error is set). */
static PyObject *finish(Buf *bufs, int n, int ok) {
    for (int i = 0; i < n; i++)
        if (bufs[i].held) PyBuffer_Release(&bufs[i].view);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

/* One scratch buffer for every call, kept and grown as needed: the calls hold the GIL (they are a
 * few microseconds) and never nest, and a buffer allocated afresh each call faulted its pages in
 * again every step (glibc returns the freed top of the heap to the system). */
static float *scratch_buf = NULL;
static size_t scratch_len = 0;

static float *scratch(size_t floats) {
    if (floats > scratch_len) {
        float *buf = PyMem_Realloc(scratch_buf, floats * sizeof(float));
        if (!buf) {
            PyErr_NoMemory();
            return NULL;
        }
        scratch_buf = buf;
        scratch_len = floats;
    }
    return scratch_buf;
}

/* ------------------------------------------------------------------------------------------ */
/* Bilinear sampling (OpenCV's INTER_LINEAR weights, exact: (1 - f) a + f b along x, then y) */

/* ``src`` (rows, cols) at (x, y), taps outside the grid reading ``border`` (BORDER_CONSTANT). */
static inline float sample_constant(const float *src, int rows, int cols, float x, float y, float border) {
    if (!(x > -1.0f && x < (float)cols && y > -1.0f && y < (float)rows)) return border; /* both taps outside */
    int x0 = (int)x, y0 = (int)y;
    x0 -= x < (float)x0; /* floor */
    y0 -= y < (float)y0;
    float fx = x - (float)x0, fy = y - (float)y0;
    float v[4];
    for (int k = 0; k < 4; k++) {
        int xi = x0 + (k & 1), yi = y0 + (k >> 1);
        v[k] = (xi >= 0 && xi < cols && yi >= 0 && yi < rows) ? src[(Py_ssize_t)yi * cols + xi] : border;
    }
    float top = v[0] * (1.0f - fx) + v[1] * fx;
    float bottom = v[2] * (1.0f - fx) + v[3] * fx;
    return top * (1.0f - fy) + bottom * fy;
}

/* ``sample_constant`` of an image ``src`` (rows, cols) whose outer ``margin`` pixels hold ``border``
 * (so that the usual sample needs no test per tap), at (x, y) of the image inside the margin. */
static inline float sample_padded(const float *src, int rows, int cols, int margin, float x, float y, float border) {
    x += (float)margin;
    y += (float)margin;
    if (x >= 0.0f && x < (float)(cols - 1) && y >= 0.0f && y < (float)(rows - 1)) {
        int x0 = (int)x, y0 = (int)y;
        float fx = x - (float)x0, fy = y - (float)y0;
        const float *r0 = src + (Py_ssize_t)y0 * cols + x0, *r1 = r0 + cols;
        float top = r0[0] * (1.0f - fx) + r0[1] * fx;
        float bottom = r1[0] * (1.0f - fx) + r1[1] * fx;
        return top * (1.0f - fy) + bottom * fy;
    }
    return sample_constant(src, rows, cols, x, y, border);
}

/* ------------------------------------------------------------------------------------------ */
/* Indentation: gaps from the rays, perspective, normalised interpolation, Winkler solve */

#define FAR_MM 1000.0f

/* The smallest of ``n`` (>= 1) values, with 8 running minima: a minimum does not round, so their
 * order does not change it, and one chain of n dependent minima (each waiting for the one before)
 * took a tenth of the indentation's time. */
static float min_of(const float *v, Py_ssize_t n) {
    float acc[8];
    for (int j = 0; j < 8; j++) acc[j] = v[0];
    Py_ssize_t i = 0;
    for (; i + 8 <= n; i += 8)
        for (int j = 0; j < 8; j++) acc[j] = v[i + j] < acc[j] ? v[i + j] : acc[j];
    for (; i < n; i++) acc[0] = v[i] < acc[0] ? v[i] : acc[0];
    for (int j = 1; j < 8; j++) acc[0] = acc[j] < acc[0] ? acc[j] : acc[0];
    return acc[0];
}

/* sum(max(t - g, 0)) over ``n`` gaps, in float32 with 8 running sums (for a bound only). */
static float volume_below(const float *gap, Py_ssize_t n, float t) {
    float acc[8] = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
    Py_ssize_t i = 0;
    for (; i + 8 <= n; i += 8)
        for (int j = 0; j < 8; j++) {
            float d = t - gap[i + j];
            acc[j] += d > 0.0f ? d : 0.0f;
        }
    for (; i < n; i++) {
        float d = t - gap[i];
        acc[0] += d > 0.0f ? d : 0.0f;
    }
    return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}

/* The sum (in double, four running sums) and the count of the ``m`` gaps below ``level``. */
static double sum_below(const float *gap, Py_ssize_t m, double level, Py_ssize_t *count) {
    double acc[4] = {0.0, 0.0, 0.0, 0.0};
    Py_ssize_t cnt[4] = {0, 0, 0, 0}, i = 0;
    for (; i + 4 <= m; i += 4)
        for (int j = 0; j < 4; j++) {
            double g = (double)gap[i + j];
            int below = g < level;
            acc[j] += below ? g : 0.0;
            cnt[j] += below;
        }
    for (; i < m; i++) {
        double g = (double)gap[i];
        int below = g < level;
        acc[0] += below ? g : 0.0;
        cnt[0] += below;
    }
    *count = (cnt[0] + cnt[1]) + (cnt[2] + cnt[3]);
    return (acc[0] + acc[1]) + (acc[2] + acc[3]);
}

/* The Winkler layer's rigid offset for one pad from its ``n`` gaps: the water level s with
 * sum(max(s - g, 0)) = volume (> 0), capped at the deepest gap plus the thickness (``envs.tactile``'s
 * module docstring). That function of s is convex and piecewise linear: Newton's method on it,
 * s <- (sum of the gaps below s + volume) / their count, lands on the level exactly once the set
 * of the gaps below s stops changing (a fixed point of the step is the level), after a few steps
 * (from above the level each step stays above it and passes the gaps it can). Only the gaps below
 * the level carry load, so only those below a bound of it take part: the cap (a level that
 * reaches it is capped), halved towards the deepest gap while the volume below the half still
 * exceeds ``volume`` (by a margin far above the float32 sum's rounding, so that the bound is
 * safe). ``work``: n floats of scratch. */
static float winkler_offset(const float *gap, Py_ssize_t n, double volume, float thickness, float *work) {
    float g0 = min_of(gap, n);
    double cap = (double)g0 + (double)thickness;
    double bound = cap;
    for (int halving = 0; halving < 6; halving++) {
        float half = (float)(g0 + 0.5 * (bound - g0));
        if (!((double)volume_below(gap, n, half) > volume * 1.001 + 1e-6)) break;
        bound = (double)half; /* the level lies below ``half`` */
    }
    Py_ssize_t m = 0;
    for (Py_ssize_t i = 0; i < n; i++) { /* (without a branch: whether a gap is kept is hard to predict) */
        work[m] = gap[i];
        m += (double)gap[i] < bound;
    }
    double level = bound;
    Py_ssize_t count = -1;
    for (int step = 0; step < 200; step++) { /* (a bound on the steps: rounding cannot make it cycle for ever) */
        Py_ssize_t below;
        double sum = sum_below(work, m, level, &below);
        if (below == 0) break; /* (not reached: the deepest gap is below every level tried) */
        level = (sum + volume) / (double)below;
        if (below == count) break;
        count = below;
    }
    return (float)(level < cap ? level : cap);
}

/* Depths (n,) of one pad from its gaps (n,), and the number of them > 0 (the pixels in contact):
 * ``work`` n floats of scratch. */
static Py_ssize_t winkler_pad(const float *gap, Py_ssize_t n, double volume, float thickness, float *depth, float *work) {
    if (!(volume > 0.0) || n < 1) {
        memset(depth, 0, (size_t)n * sizeof(float));
        return 0;
    }
    float offset = winkler_offset(gap, n, volume, thickness, work);
    Py_ssize_t contact = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        float d = offset - gap[i];
        depth[i] = d < 0.0f ? 0.0f : (d > thickness ? thickness : d);
        contact += depth[i] > 0.0f;
    }
    return contact;
}

/* winkler(gap (P, N) f32, volume (P,) f64, thickness, out (P, N) f32) */
static PyObject *py_winkler(PyObject *self, PyObject *args) {
    PyObject *o_gap, *o_vol, *o_out;
    Py_ssize_t pads, n;
    float thickness;
    if (!PyArg_ParseTuple(args, "OnnOfO", &o_gap, &pads, &n, &o_vol, &thickness, &o_out)) return NULL;
    Buf b[4];
    memset(b, 0, sizeof(b));
    int ok = 0;
    if (get_buf(o_gap, &b[0], 'f', pads * n, 0, "gap") || get_buf(o_vol, &b[1], 'd', pads, 0, "volume") ||
        get_buf(o_out, &b[2], 'f', pads * n, 1, "out"))
        goto done;
    float *work = scratch((size_t)(n > 1 ? n : 1));
    if (!work) goto done;
    const float *gap = b[0].view.buf;
    const double *vol = b[1].view.buf;
    float *out = b[2].view.buf;
    for (Py_ssize_t p = 0; p < pads; p++) winkler_pad(gap + p * n, n, vol[p], thickness, out + p * n, work);
    ok = 1;
done:
    return finish(b, 4, ok);
}

/* indent(dist (P, R) f64, geomid (P, R) i32, cutoff (P,) f64, gap_a (P, R) f64, gap_b (P, R) f64,
 *        volume (P,) f64, offsets (rows cols 2) f32, rr, rc, rows, cols, gap_floor, inv_surface,
 *        thickness, out (P, rows, cols) f32, contact (P,) i32)
 * Per pad with volume > 0 (the others read zero): each ray's gap ``dist a - b`` (mm; 0 and weight 0
 * for a miss: no geom, or a hit beyond the pad's ``cutoff``, m, which mj_multiRay can report: its
 * cutoff only drops the geoms whose bounding sphere lies beyond it), its perspective scale ``1 / (1 + max(gap, floor) inv_surface)``; per image pixel the
 * scale bilinearly upsampled (at the pixel's own ray-grid position), the pixel's sample position
 * ``centre + offset * scale`` (clamped to the grid), the (gap, weight) pair interpolated there
 * (normalised interpolation: gap / weight, a miss where weight < 0.5), and the Winkler solve;
 * ``contact``: each pad's number of pixels with depth > 0. */
static PyObject *py_indent(PyObject *self, PyObject *args) {
    PyObject *o_dist, *o_geom, *o_cut, *o_a, *o_b, *o_vol, *o_off, *o_out, *o_contact;
    int rr, rc, rows, cols;
    float gap_floor, inv_surface, thickness;
    if (!PyArg_ParseTuple(args, "OOOOOOOiiiifffOO", &o_dist, &o_geom, &o_cut, &o_a, &o_b, &o_vol, &o_off, &rr, &rc, &rows, &cols,
                          &gap_floor, &inv_surface, &thickness, &o_out, &o_contact))
        return NULL;
    Buf b[9];
    memset(b, 0, sizeof(b));
    int ok = 0;
    Py_ssize_t pads = item_count(o_vol, sizeof(double), "volume");
    if (pads < 0) goto done;
    Py_ssize_t nr = (Py_ssize_t)rr * rc, ni = (Py_ssize_t)rows * cols;
    if (rr < 1 || rc < 1 || rows < 1 || cols < 1) {
        PyErr_Format(PyExc_ValueError, "indent: expected positive grid sizes, found rays %dx%d, image %dx%d; fix: check the pad's shape",
                     rr, rc, rows, cols);
        goto done;
    }
    if (get_buf(o_dist, &b[0], 'd', pads * nr, 0, "dist") || get_buf(o_geom, &b[1], 'i', pads * nr, 0, "geomid") ||
        get_buf(o_a, &b[2], 'd', pads * nr, 0, "gap_a") || get_buf(o_b, &b[3], 'd', pads * nr, 0, "gap_b") ||
        get_buf(o_vol, &b[4], 'd', pads, 0, "volume") || get_buf(o_off, &b[5], 'f', ni * 2, 0, "offsets") ||
        get_buf(o_out, &b[6], 'f', pads * ni, 1, "out") || get_buf(o_cut, &b[7], 'd', pads, 0, "cutoff") ||
        get_buf(o_contact, &b[8], 'i', pads, 1, "contact"))
        goto done;
    float *work = scratch((size_t)(3 * nr + (Py_ssize_t)rr * cols + 6 * ni + 2 * (cols + rows)));
    if (!work) goto done;
    const double *dist = b[0].view.buf, *ga = b[2].view.buf, *gb = b[3].view.buf, *vol = b[4].view.buf, *cutoff = b[7].view.buf;
    const int32_t *geom = b[1].view.buf;
    const float *off = b[5].view.buf;
    float *out = b[6].view.buf;
    int32_t *contact = b[8].view.buf;
    /* scratch: the (gap, weight) pairs and the scale per ray, the scale upsampled along the rows,
     * then to the image; each column's and row's bilinear taps; the image's gaps; the solve's N;
     * each pixel's sample cell and fractions */
    float *gw = work, *sc = gw + 2 * nr, *srow = sc + nr, *simg = srow + (Py_ssize_t)rr * cols;
    float *fxs = simg + ni, *fys = fxs + cols, *gap = fys + rows, *solve = gap + ni, *fx_img = solve + ni, *fy_img = fx_img + ni;
    int32_t *x0s = (int32_t *)(fy_img + ni), *y0s = x0s + cols, *cell = y0s + rows;
    const float cx = 0.5f * (float)(rc - 1), cy = 0.5f * (float)(rr - 1);
    const float hx = (float)(rc - 1), hy = (float)(rr - 1);
    /* The scale is upsampled at each pixel's own position in the ray grid, which is separable: its
     * column's x and its row's y (bilinear, one axis at a time; the coordinates are clamped into the
     * grid, as OpenCV's BORDER_REPLICATE reads it). */
    for (int q = 0; q < cols; q++) {
        float px = cx + off[2 * q];
        px = px < 0.0f ? 0.0f : (px > hx ? hx : px);
        int x0 = (int)px;
        if (x0 > rc - 2) x0 = rc > 1 ? rc - 2 : 0;
        x0s[q] = x0;
        fxs[q] = px - (float)x0;
    }
    for (int r = 0; r < rows; r++) {
        float py = cy + off[2 * (Py_ssize_t)r * cols + 1];
        py = py < 0.0f ? 0.0f : (py > hy ? hy : py);
        int y0 = (int)py;
        if (y0 > rr - 2) y0 = rr > 1 ? rr - 2 : 0;
        y0s[r] = y0;
        fys[r] = py - (float)y0;
    }
    const int dx1 = rc > 1, dy1 = rr > 1, last_x = rc > 1 ? rc - 2 : 0, last_y = rr > 1 ? rr - 2 : 0;
    for (Py_ssize_t p = 0; p < pads; p++) {
        float *depth = out + p * ni;
        contact[p] = 0;
        if (!(vol[p] > 0.0)) {
            memset(depth, 0, (size_t)ni * sizeof(float));
            continue;
        }
        const double *d = dist + p * nr, *a = ga + p * nr, *bb = gb + p * nr;
        const int32_t *id = geom + p * nr;
        for (Py_ssize_t i = 0; i < nr; i++) {
            int hit = id[i] >= 0 && d[i] <= cutoff[p];
            float gi = hit ? (float)(d[i] * a[i] - bb[i]) : 0.0f;
            gw[2 * i] = gi;
            gw[2 * i + 1] = hit ? 1.0f : 0.0f;
            float s = (gi > gap_floor ? gi : gap_floor) * inv_surface + 1.0f;
            sc[i] = 1.0f / s;
        }
        for (int y = 0; y < rr; y++) {
            const float *row = sc + (Py_ssize_t)y * rc;
            float *o = srow + (Py_ssize_t)y * cols;
            for (int q = 0; q < cols; q++) o[q] = row[x0s[q]] * (1.0f - fxs[q]) + row[x0s[q] + dx1] * fxs[q];
        }
        for (int r = 0; r < rows; r++) {
            const float *top = srow + (Py_ssize_t)y0s[r] * cols, *bottom = top + dy1 * cols, fy = fys[r];
            float *o = simg + (Py_ssize_t)r * cols;
            for (int q = 0; q < cols; q++) o[q] = top[q] * (1.0f - fy) + bottom[q] * fy;
        }
        /* Each pixel's sample position, its grid cell and fractions (one loop that vectorises), then
         * the (gap, weight) pair interpolated there (the taps gathered). */
        for (Py_ssize_t i = 0; i < ni; i++) {
            float s = simg[i];
            float x = cx + off[2 * i] * s, y = cy + off[2 * i + 1] * s;
            x = x < 0.0f ? 0.0f : (x > hx ? hx : x);
            y = y < 0.0f ? 0.0f : (y > hy ? hy : y);
            int x0 = (int)x, y0 = (int)y; /* x, y >= 0: truncation is floor */
            x0 = x0 > last_x ? last_x : x0;
            y0 = y0 > last_y ? last_y : y0;
            cell[i] = y0 * rc + x0;
            fx_img[i] = x - (float)x0;
            fy_img[i] = y - (float)y0;
        }
        for (Py_ssize_t i = 0; i < ni; i++) {
            float fx = fx_img[i], fy = fy_img[i];
            const float *t0 = gw + 2 * (Py_ssize_t)cell[i], *t1 = t0 + 2 * dx1;
            const float *b0 = t0 + 2 * dy1 * rc, *b1 = b0 + 2 * dx1;
            float wt = t0[1] * (1.0f - fx) + t1[1] * fx, wb = b0[1] * (1.0f - fx) + b1[1] * fx;
            float weight = wt * (1.0f - fy) + wb * fy;
            float gt = t0[0] * (1.0f - fx) + t1[0] * fx, gb_ = b0[0] * (1.0f - fx) + b1[0] * fx;
            gap[i] = weight < 0.5f ? FAR_MM : (gt * (1.0f - fy) + gb_ * fy) / weight;
        }
        contact[p] = (int32_t)winkler_pad(gap, ni, vol[p], thickness, depth, solve);
    }
    ok = 1;
done:
    return finish(b, 9, ok);
}

/* MuJoCo's mju_dot of two 3-vectors, in its order of additions: 0 + ((a0 b0 + a1 b1) + a2 b2). */
static inline double dot3(const double *a, const double *b) { return 0.0 + ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]); }

/* ray_frame(rot (9,) f64, pos (3,) f64, origin_local (3,) f64, dirs_local (R, 3) f64, origin (3,) f64,
 *           dirs (R, 3) f64): a pad's rays in the world frame from its pose (rot row-major, pad to
 * world), origin = rot origin_local + pos and dirs[i] = rot dirs_local[i]: the values of MuJoCo's
 * mju_mulMatVec and mju_mulMatMatT (each product as mju_dot sums it), without a call per ray. */
static PyObject *py_ray_frame(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf b[6];
    memset(b, 0, sizeof(b));
    int ok = 0;
    Py_ssize_t rays = item_count(o[3], 3 * sizeof(double), "dirs_local");
    if (rays < 0) goto done;
    if (get_buf(o[0], &b[0], 'd', 9, 0, "rot") || get_buf(o[1], &b[1], 'd', 3, 0, "pos") || get_buf(o[2], &b[2], 'd', 3, 0, "origin_local") ||
        get_buf(o[3], &b[3], 'd', 3 * rays, 0, "dirs_local") || get_buf(o[4], &b[4], 'd', 3, 1, "origin") ||
        get_buf(o[5], &b[5], 'd', 3 * rays, 1, "dirs"))
        goto done;
    const double *rot = b[0].view.buf, *pos = b[1].view.buf, *local = b[2].view.buf, *dl = b[3].view.buf;
    double *origin = b[4].view.buf, *dirs = b[5].view.buf;
    for (int k = 0; k < 3; k++) origin[k] = dot3(rot + 3 * k, local) + pos[k];
    for (Py_ssize_t i = 0; i < rays; i++)
        for (int k = 0; k < 3; k++) dirs[3 * i + k] = dot3(dl + 3 * i, rot + 3 * k);
    ok = 1;
done:
    return finish(b, 6, ok);
}

/* ------------------------------------------------------------------------------------------ */
/* Shear */

/* The affine field of pad p at pixel i: ``c[0] x + c[1] z + c[2]`` for the x and the z component
 * (``coeffs`` (3, 2 P): columns 2 p and 2 p + 1). */
#define AFFINE(c, pads, p, k, x, z) ((c)[2 * (p) + (k)] * (x) + (c)[2 * (pads) + 2 * (p) + (k)] * (z) + (c)[4 * (pads) + 2 * (p) + (k)])

/* shear_peaks(depth (P, N) f32, coeffs (3, 2 P) f32, x (N,) f32, z (N,) f32, out (P,) f64):
 * each pad's largest displacement (mm) inside its contact (depth > 0), 0 without contact. */
static PyObject *py_shear_peaks(PyObject *self, PyObject *args) {
    PyObject *o_depth, *o_c, *o_x, *o_z, *o_out;
    Py_ssize_t pads, n;
    if (!PyArg_ParseTuple(args, "OOOOnnO", &o_depth, &o_c, &o_x, &o_z, &pads, &n, &o_out)) return NULL;
    Buf b[5];
    memset(b, 0, sizeof(b));
    int ok = 0;
    if (get_buf(o_depth, &b[0], 'f', pads * n, 0, "depth") || get_buf(o_c, &b[1], 'f', 6 * pads, 0, "coeffs") ||
        get_buf(o_x, &b[2], 'f', n, 0, "x") || get_buf(o_z, &b[3], 'f', n, 0, "z") || get_buf(o_out, &b[4], 'd', pads, 1, "out"))
        goto done;
    const float *depth = b[0].view.buf, *c = b[1].view.buf, *x = b[2].view.buf, *z = b[3].view.buf;
    double *out = b[4].view.buf;
    for (Py_ssize_t p = 0; p < pads; p++) {
        float peak = 0.0f;
        const float *d = depth + p * n;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!(d[i] > 0.0f)) continue;
            float ux = AFFINE(c, pads, p, 0, x[i], z[i]), uz = AFFINE(c, pads, p, 1, x[i], z[i]);
            float norm2 = ux * ux + uz * uz;
            if (norm2 > peak) peak = norm2;
        }
        out[p] = (double)sqrtf(peak);
    }
    ok = 1;
done:
    return finish(b, 5, ok);
}

/* shear_pose(pad_mat (9,) f64, pad_pos (3,) f64, body_mat (9,) f64, body_pos (3,) f64,
 *            rot (9,) f64, pos (3,) f64): the body's rotation and position (mm) in the pad's frame,
 * rot = Rpad^T Rbody, pos = Rpad^T (xbody - xpad) 1000 (row-major 3 x 3 matrices). */
static PyObject *py_shear_pose(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    Buf b[6];
    memset(b, 0, sizeof(b));
    int ok = 0;
    static const char *names[6] = {"pad_mat", "pad_pos", "body_mat", "body_pos", "rot", "pos"};
    for (int i = 0; i < 6; i++)
        if (get_buf(o[i], &b[i], 'd', i % 2 ? 3 : 9, i >= 4, names[i])) goto done;
    const double *rp = b[0].view.buf, *xp = b[1].view.buf, *rb = b[2].view.buf, *xb = b[3].view.buf;
    double *rot = b[4].view.buf, *pos = b[5].view.buf;
    double rel[3] = {(xb[0] - xp[0]) * 1000.0, (xb[1] - xp[1]) * 1000.0, (xb[2] - xp[2]) * 1000.0};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) rot[3 * i + j] = rp[i] * rb[j] + rp[3 + i] * rb[3 + j] + rp[6 + i] * rb[6 + j];
        pos[i] = rp[i] * rel[0] + rp[3 + i] * rel[1] + rp[6 + i] * rel[2];
    }
    ok = 1;
done:
    return finish(b, 6, ok);
}

/* shear_coeffs(r0 (9,) f64, c0 (3,) f64, rot (9,) f64, pos (3,) f64, surface_y, p, pads,
 *              coeffs (3, 2 P) f32): pad p's displacement u = q - q0 (x and z) of a surface point
 * q = (x, surface_y, z), q0 = m q + t, m = R0 R^T, t = c0 - m c, as an affine map of (x, z, 1)
 * into columns 2 p, 2 p + 1 of ``coeffs``. */
static PyObject *py_shear_coeffs(PyObject *self, PyObject *args) {
    PyObject *o[4], *o_out;
    double y;
    Py_ssize_t p, pads;
    if (!PyArg_ParseTuple(args, "OOOOdnnO", &o[0], &o[1], &o[2], &o[3], &y, &p, &pads, &o_out)) return NULL;
    Buf b[5];
    memset(b, 0, sizeof(b));
    int ok = 0;
    static const char *names[4] = {"r0", "c0", "rot", "pos"};
    for (int i = 0; i < 4; i++)
        if (get_buf(o[i], &b[i], 'd', i % 2 ? 3 : 9, 0, names[i])) goto done;
    if (get_buf(o_out, &b[4], 'f', 6 * pads, 1, "coeffs")) goto done;
    if (p < 0 || p >= pads) {
        PyErr_Format(PyExc_ValueError, "shear_coeffs: expected a pad index in [0, %zd), found %zd; fix: pass the pad's index", pads, p);
        goto done;
    }
    const double *r0 = b[0].view.buf, *c0 = b[1].view.buf, *r = b[2].view.buf, *c = b[3].view.buf;
    float *out = b[4].view.buf;
    double m[9], t[3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) m[3 * i + j] = r0[3 * i] * r[3 * j] + r0[3 * i + 1] * r[3 * j + 1] + r0[3 * i + 2] * r[3 * j + 2];
    for (int i = 0; i < 3; i++) t[i] = c0[i] - (m[3 * i] * c[0] + m[3 * i + 1] * c[1] + m[3 * i + 2] * c[2]);
    float *row0 = out + 2 * p, *row1 = out + 2 * pads + 2 * p, *row2 = out + 4 * pads + 2 * p;
    row0[0] = (float)(1.0 - m[0]), row0[1] = (float)(-m[6]);
    row1[0] = (float)(-m[2]), row1[1] = (float)(1.0 - m[8]);
    row2[0] = (float)(-m[1] * y - t[0]), row2[1] = (float)(-m[7] * y - t[2]);
    ok = 1;
done:
    return finish(b, 5, ok);
}

/* The 5 x 5 chamfer distance (OpenCV's DIST_L2 mask 5: steps 1, 1.4, 2.1969, summed in float32 as
 * OpenCV does) from each pixel to the nearest one with ``depth > 0``, (rows, cols) f32 in pixels;
 * ``pad``: (rows + 4) (cols + 4) floats of scratch. A minimum does not round, so the order in which
 * a pixel's candidates meet does not change it. */
static void chamfer5(const float *depth, int rows, int cols, float *dist, float *pad) {
    const float a = 1.0f, bd = 1.4f, c = 2.1969f, far = 1.0e30f;
    const int W = cols + 4;
    for (int i = 0; i < (rows + 4) * W; i++) pad[i] = far;
    for (int r = 0; r < rows; r++)
        for (int q = 0; q < cols; q++) pad[(r + 2) * W + q + 2] = depth[r * cols + q] > 0.0f ? 0.0f : far;
#define RELAX(dr, dq, wt) t = v[(dr) * W + (dq)] + (wt); m = t < m ? t : m;
    for (int r = 2; r < rows + 2; r++) /* forward: neighbours above and to the left */
        for (int q = 2; q < cols + 2; q++) {
            float *v = pad + r * W + q, m = *v, t;
            RELAX(-2, -1, c) RELAX(-2, 1, c) RELAX(-1, -2, c) RELAX(-1, -1, bd) RELAX(-1, 0, a) RELAX(-1, 1, bd)
            RELAX(-1, 2, c) RELAX(0, -1, a)
            *v = m;
        }
    for (int r = rows + 1; r >= 2; r--) /* backward: below and to the right */
        for (int q = cols + 1; q >= 2; q--) {
            float *v = pad + r * W + q, m = *v, t;
            RELAX(2, 1, c) RELAX(2, -1, c) RELAX(1, 2, c) RELAX(1, 1, bd) RELAX(1, 0, a) RELAX(1, -1, bd) RELAX(1, -2, c)
            RELAX(0, 1, a)
            *v = m;
        }
#undef RELAX
    for (int r = 0; r < rows; r++)
        for (int q = 0; q < cols; q++) dist[r * cols + q] = pad[(r + 2) * W + q + 2];
}

/* The decay weights of the contacts seen last, one per pad index below ``MEMO_PADS``: they are a
 * function of the contact's outline (its chamfer distance) and the weight table alone, and an object
 * at rest in the grasp keeps its outline while its depths change, so a pad whose contact mask and
 * table are the ones it had in the previous call reuses that call's weights instead of computing the
 * distance and the look-ups again (on 0-65 % of the contact steps of the tasks' expert episodes, 44 %
 * in InsertHole's). Entries are kept by the pad's index in the call: several envs in one process take
 * turns in them, which only costs hits. */
#define MEMO_PADS 4
static struct {
    Py_ssize_t n, nw; /* pixels and table entries held (0: empty) */
    int rows, cols;   /* the map's shape */
    int steps;        /* the table's bins per pixel */
    uint8_t *mask;    /* (n,) 1 where depth > 0 */
    float *table;     /* (nw,) the weight table */
    float *weights;   /* (n,) the weights of that mask */
} memo[MEMO_PADS];

/* Each pixel's decay weight into ``out`` (n,) from the chamfer distance ``dist`` of its contact: the
 * table's bin ``floor(steps dist)``, truncated, beyond the table its last entry. */
static void weights_of(const float *dist, Py_ssize_t n, const float *wt, Py_ssize_t nw, int steps, float *out) {
    const float fsteps = (float)steps, last = (float)(nw - 1);
    for (Py_ssize_t i = 0; i < n; i++) {
        float f = dist[i] * fsteps;
        out[i] = wt[f < last ? (Py_ssize_t)f : nw - 1];
    }
}

/* Whether memo entry ``e`` holds exactly these sizes (allocating it for them if not; 0 without
 * memory, then the entry stays empty). */
static int memo_fit(int e, Py_ssize_t n, Py_ssize_t nw) {
    if (memo[e].n == n && memo[e].nw == nw) return 1;
    PyMem_Free(memo[e].mask), PyMem_Free(memo[e].table), PyMem_Free(memo[e].weights);
    memo[e].n = memo[e].nw = 0;
    memo[e].mask = PyMem_Malloc((size_t)n);
    memo[e].table = PyMem_Malloc((size_t)nw * sizeof(float));
    memo[e].weights = PyMem_Malloc((size_t)n * sizeof(float));
    if (!memo[e].mask || !memo[e].table || !memo[e].weights) return 0;
    memo[e].n = n, memo[e].nw = nw;
    return 1;
}

/* The decay weights (n,) of pad ``p``'s contact ``depth`` (rows, cols), whose mask ``mask`` (n,) the
 * caller has built, from the memo when it holds that mask and table, else computed (into the memo
 * when it has room, else into ``out``). ``dist``: n floats, ``pad``: chamfer5's scratch. */
static const float *decay_weights(Py_ssize_t p, const float *depth, const uint8_t *mask, int rows, int cols, const float *wt,
                                  Py_ssize_t nw, int steps, float *out, float *dist, float *pad) {
    const Py_ssize_t n = (Py_ssize_t)rows * cols;
    const int e = (int)p;
    if (p < MEMO_PADS && memo[e].n == n && memo[e].nw == nw && memo[e].rows == rows && memo[e].cols == cols && memo[e].steps == steps &&
        memcmp(memo[e].mask, mask, (size_t)n) == 0 && memcmp(memo[e].table, wt, (size_t)nw * sizeof(float)) == 0)
        return memo[e].weights;
    chamfer5(depth, rows, cols, dist, pad);
    if (!(p < MEMO_PADS && memo_fit(e, n, nw))) {
        weights_of(dist, n, wt, nw, steps, out);
        return out;
    }
    memo[e].rows = rows, memo[e].cols = cols, memo[e].steps = steps;
    memcpy(memo[e].mask, mask, (size_t)n);
    memcpy(memo[e].table, wt, (size_t)nw * sizeof(float));
    weights_of(dist, n, wt, nw, steps, memo[e].weights);
    return memo[e].weights;
}

/* shear_field(depth (P, rows, cols) f32, coeffs (3, 2 P) f32, gain (P,) f32, x (N,) f32,
 *             z (N,) f32, weights (K,) f32, steps, limit, rows, cols, out (P, N, 2) f32)
 * Each pad's field: the affine displacement times ``gain`` (0: no live field, zero), multiplied
 * outside the contact by ``weights[floor(steps dist)]`` (the table's last entry beyond it; dist the
 * chamfer distance in pixels to the contact), clipped to +-limit, (x, z) interleaved. */
static PyObject *py_shear_field(PyObject *self, PyObject *args) {
    PyObject *o_depth, *o_c, *o_g, *o_x, *o_z, *o_wt, *o_out;
    Py_ssize_t pads;
    int steps, rows, cols;
    float limit;
    if (!PyArg_ParseTuple(args, "OOOOOOnifiiO", &o_depth, &o_c, &o_g, &o_x, &o_z, &o_wt, &pads, &steps, &limit, &rows, &cols,
                          &o_out))
        return NULL;
    Buf b[7];
    memset(b, 0, sizeof(b));
    int ok = 0;
    Py_ssize_t n = (Py_ssize_t)rows * cols;
    Py_ssize_t nw = item_count(o_wt, sizeof(float), "weights");
    if (nw < 0) goto done;
    if (nw < 1 || rows < 1 || cols < 1) {
        PyErr_Format(PyExc_ValueError, "shear_field: expected a non-empty weight table and image, found %zd weights, %dx%d; fix: check ShearFields",
                     nw, rows, cols);
        goto done;
    }
    if (get_buf(o_depth, &b[0], 'f', pads * n, 0, "depth") || get_buf(o_c, &b[1], 'f', 6 * pads, 0, "coeffs") ||
        get_buf(o_g, &b[2], 'f', pads, 0, "gain") || get_buf(o_x, &b[3], 'f', n, 0, "x") || get_buf(o_z, &b[4], 'f', n, 0, "z") ||
        get_buf(o_wt, &b[5], 'f', nw, 0, "weights") || get_buf(o_out, &b[6], 'f', pads * n * 2, 1, "out"))
        goto done;
    float *work = scratch((size_t)(2 * n + (rows + 4) * (cols + 4) + n / 4 + 1));
    if (!work) goto done;
    const float *depth = b[0].view.buf, *c = b[1].view.buf, *gain = b[2].view.buf, *x = b[3].view.buf, *z = b[4].view.buf;
    const float *wt = b[5].view.buf;
    float *out = b[6].view.buf;
    float *weights = work, *dist = work + n, *pad = work + 2 * n;
    uint8_t *mask = (uint8_t *)(pad + (rows + 4) * (cols + 4));
    for (Py_ssize_t p = 0; p < pads; p++) {
        const float *d = depth + p * n;
        float *u = out + p * n * 2, g = gain[p];
        if (g == 0.0f) {
            memset(u, 0, (size_t)n * 2 * sizeof(float));
            continue;
        }
        Py_ssize_t contact = 0; /* pixels in contact: the field decays unless all are */
        for (Py_ssize_t i = 0; i < n; i++) {
            mask[i] = d[i] > 0.0f;
            contact += mask[i];
        }
        /* Each pixel's decay weight; 1 without decay (a product with 1, as with a gain of 1, is exact). */
        const float *wgt = weights;
        if (contact < n)
            wgt = decay_weights(p, d, mask, rows, cols, wt, nw, steps, weights, dist, pad);
        else
            for (Py_ssize_t i = 0; i < n; i++) weights[i] = 1.0f;
        const float ax = c[2 * p], az = c[2 * pads + 2 * p], a1 = c[4 * pads + 2 * p]; /* AFFINE's coefficients */
        const float bx = c[2 * p + 1], bz = c[2 * pads + 2 * p + 1], b1 = c[4 * pads + 2 * p + 1];
        for (Py_ssize_t i = 0; i < n; i++) { /* (one loop that vectorises) */
            float ux = (ax * x[i] + az * z[i] + a1) * g * wgt[i], uz = (bx * x[i] + bz * z[i] + b1) * g * wgt[i];
            u[2 * i] = ux < -limit ? -limit : (ux > limit ? limit : ux);
            u[2 * i + 1] = uz < -limit ? -limit : (uz > limit ? limit : uz);
        }
    }
    ok = 1;
done:
    return finish(b, 7, ok);
}

/* ------------------------------------------------------------------------------------------ */
/* Shading and markers */

/* The Phong model's constants (``envs.gel_shading``): lights red (0, A, C), green (A, 0, C), blue
 * (0, -A, C), A = 1 / sqrt(1 + 0.344^2), C = 0.344 A; 155 (0.6 max(n.L, 0) + 0.1 max(R.V, 0)^5). */
static float LIGHT_A, LIGHT_C;
#define COLOUR 155.0f
#define KD 0.6f
#define KS 0.1f

/* One light's Phong intensity from its n.L and 2 n_z (R.V = 2 (n.L) n_z - L_z with V = (0, 0, 1)). */
static inline float phong1(float ndl, float nz2) {
    float rv = ndl * nz2 - LIGHT_C;
    rv = rv > 1e-6f ? rv : 1e-6f; /* (not 0: its 5th power would be subnormal, and slow) */
    float sq = rv * rv;
    float diffuse = ndl > 0.0f ? ndl : 0.0f;
    return (KD * diffuse + KS * (sq * sq * rv)) * COLOUR;
}

/* The three lights' Phong intensities of the unit normal (nx, ny, nz): red, green, blue. */
static inline void phong(float nx, float ny, float nz, float *r, float *g, float *b) {
    float cz = LIGHT_C * nz, nz2 = nz + nz;
    *r = phong1(LIGHT_A * ny + cz, nz2);
    *g = phong1(LIGHT_A * nx + cz, nz2);
    *b = phong1(-(LIGHT_A * ny) + cz, nz2);
}

/* A rectangle of pixels, rows r0..r1 and columns c0..c1 inclusive (empty when r0 > r1). */
typedef struct {
    int r0, r1, c0, c1;
} Box;

/* ``n`` outputs ``o[q] = sum_t kern[t] line[q + t]``, each summed over its ``taps`` in order from
 * 0.0f (the loops run over the outputs innermost, so that they vectorise without reordering a sum). */
static inline void correlate(const float *line, const float *kern, int taps, float *o, int n) {
    for (int q = 0; q < n; q++) o[q] = 0.0f;
    for (int t = 0; t < taps; t++) {
        const float k = kern[t], *l = line + t;
        for (int q = 0; q < n; q++) o[q] += k * l[q];
    }
}

/* The correlations of each row of ``src`` (h, w) with two kernels of odd lengths (``ka``, ``taps_a``
 * into ``da``; ``kb``, ``taps_b`` into ``db``), borders replicated, for the rows ``out.r0..r1`` and
 * the columns ``out.c0..c1`` only (the rest of the outputs is left as it is): one copy of the row
 * with its replicated border serves both. ``line``: w + max(taps) - 1 floats of scratch. */
static void filter_rows(const float *src, int w, const float *ka, int taps_a, float *da, const float *kb, int taps_b, float *db,
                        float *line, Box out) {
    int half = (taps_a > taps_b ? taps_a : taps_b) / 2, n = out.c1 - out.c0 + 1;
    for (int r = out.r0; r <= out.r1; r++) {
        const float *s = src + (Py_ssize_t)r * w;
        for (int j = 0; j < n + 2 * half; j++) {
            int q = out.c0 + j - half;
            line[j] = s[q < 0 ? 0 : (q >= w ? w - 1 : q)];
        }
        const Py_ssize_t at = (Py_ssize_t)r * w + out.c0;
        correlate(line + half - taps_a / 2, ka, taps_a, da + at, n);
        correlate(line + half - taps_b / 2, kb, taps_b, db + at, n);
    }
}

/* The same along the columns of ``src`` (h, w), for the pixels of ``out``, whole rows at a time;
 * rows of ``src`` outside ``live.r0..r1`` are zero and skipped (adding a zero to a sum that starts
 * at +0.0f never changes it, so the result is the full correlation's, bit for bit). */
static void filter_cols(const float *src, float *dst, int h, int w, const float *kern, int taps, Box out, Box live) {
    int half = taps / 2, n = out.c1 - out.c0 + 1;
    for (int r = out.r0; r <= out.r1; r++) {
        float *o = dst + (Py_ssize_t)r * w + out.c0;
        for (int q = 0; q < n; q++) o[q] = 0.0f;
        for (int t = 0; t < taps; t++) {
            int rr = r + t - half;
            rr = rr < 0 ? 0 : (rr >= h ? h - 1 : rr);
            if (rr < live.r0 || rr > live.r1) continue;
            const float k = kern[t], *l = src + (Py_ssize_t)rr * w + out.c0;
            for (int q = 0; q < n; q++) o[q] += k * l[q];
        }
    }
}

/* Per pixel i of ``box`` (in an image ``w`` wide), into ``lit`` (n, 3) interleaved: from the slopes
 * (sx, sy), mm per mm, the normal normalise(sx, sy, 1), its Phong shading minus a flat gel's, less
 * the tint of the depth ``d`` (``tc[k] ex + tm[k] d`` per channel k, ex = 1 - exp(-d / tint_depth)
 * where d > 0). ``row3``: 4 w floats of scratch. Per row, the shading runs in one loop over planes
 * (it vectorises), the exponential only where d > 0, then the planes are interleaved. */
static void shade_box(const float *restrict sx, const float *restrict sy, const float *restrict d, float neg_inv_depth,
                      const float *restrict tc, const float *restrict tm, const float flat[3], int w, Box box,
                      float *restrict row3, float *restrict lit) {
    const int n = box.c1 - box.c0 + 1;
    float *restrict pr = row3, *restrict pg = row3 + w, *restrict pb = row3 + 2 * w, *restrict ex = row3 + 3 * w;
    for (int row = box.r0; row <= box.r1; row++) {
        const Py_ssize_t start = (Py_ssize_t)row * w + box.c0;
        const float *gx = sx + start, *gy = sy + start, *dr = d + start;
        for (int q = 0; q < n; q++) {
            float nz = 1.0f / sqrtf(gx[q] * gx[q] + gy[q] * gy[q] + 1.0f);
            phong(gx[q] * nz, gy[q] * nz, nz, &pr[q], &pg[q], &pb[q]);
        }
        for (int q = 0; q < n; q++) ex[q] = dr[q] > 0.0f ? 1.0f - expf(dr[q] * neg_inv_depth) : 0.0f;
        float *o = lit + 3 * start;
        for (int q = 0; q < n; q++) {
            o[3 * q] = (pr[q] - flat[0]) - (tc[0] * ex[q] + tm[0] * dr[q]);
            o[3 * q + 1] = (pg[q] - flat[1]) - (tc[1] * ex[q] + tm[1] * dr[q]);
            o[3 * q + 2] = (pb[q] - flat[2]) - (tc[2] * ex[q] + tm[2] * dr[q]);
        }
    }
}

/* The smallest box holding every pixel of ``d`` (h, w) with ``d > 0`` (empty: r0 > r1), from
 * which columns and rows hold one: one pass without a branch per pixel (it vectorises) into
 * ``cols`` (w bytes of scratch), then a scan of the columns and rows. */
static Box contact_box(const float *d, int h, int w, uint8_t *cols) {
    Box box = {h, -1, w, -1};
    memset(cols, 0, (size_t)w);
    for (int r = 0; r < h; r++) {
        const float *row = d + (Py_ssize_t)r * w;
        uint8_t any = 0;
        for (int q = 0; q < w; q++) {
            uint8_t hit = row[q] > 0.0f;
            cols[q] |= hit;
            any |= hit;
        }
        if (!any) continue;
        if (box.r0 > r) box.r0 = r;
        box.r1 = r;
    }
    for (int q = 0; q < w; q++)
        if (cols[q]) {
            if (box.c0 > q) box.c0 = q;
            box.c1 = q;
        }
    return box;
}

/* ``box`` grown by ``dr`` rows and ``dc`` columns, clipped to an (h, w) image. */
static Box grow(Box box, int dr, int dc, int h, int w) {
    Box g = {box.r0 - dr, box.r1 + dr, box.c0 - dc, box.c1 + dc};
    if (g.r0 < 0) g.r0 = 0;
    if (g.r1 > h - 1) g.r1 = h - 1;
    if (g.c0 < 0) g.c0 = 0;
    if (g.c1 > w - 1) g.c1 = w - 1;
    return g;
}

/* The tactile image's ``m`` values (pixels times 3 channels, interleaved), u8: the shading less
 * the tint ``lit``, the background added, times the marker factor ``mk`` (per value), plus the
 * noise (whole grey levels, or none), saturated to [0, 255] (integers, so before or after the
 * rounding alike) and rounded to the nearest integer, half to even (the default rounding mode, by
 * the magic number). Every array runs in step, and the pointers are ``restrict`` (``out`` is a
 * char type, which could alias anything): the loop vectorises. */
static void compose(const float *restrict lit, const float *restrict bg, const float *restrict mk, const int16_t *restrict noise,
                    uint8_t *restrict out, Py_ssize_t m) {
    const float magic = 12582912.0f; /* 1.5 2^23: adding it rounds to an integer */
#define VALUE(noisy)                                          \
    {                                                         \
        float v = (lit[j] + bg[j]) * mk[j];                   \
        if (noisy) v += (float)noise[j];                      \
        v = v > 0.0f ? v : 0.0f;                              \
        v = v < 255.0f ? v : 255.0f;                          \
        out[j] = (uint8_t)(int)((v + magic) - magic);         \
    }
    if (noise) /* (two loops: a test inside one would keep it from vectorising) */
        for (Py_ssize_t j = 0; j < m; j++) VALUE(1)
    else
        for (Py_ssize_t j = 0; j < m; j++) VALUE(0)
#undef VALUE
}

/* shade(depth (P, h, w) f32, shear (P, h, w, 2) f32 or None, noise (P h w 3,) i16 or None,
 *       background (h, w, 3) f32, factor (h + 2 m, w + 2 m) f32 (a margin of m pixels of 1),
 *       m, inv_pitch_col, inv_pitch_row,
 *       smooth_c, slope_c, smooth_r, slope_r (taps each, f32), tint_contact (3,), tint_per_mm (3,)
 *       f32, tint_depth_mm, h, w, out (P, h, w, 3) u8)
 * Per pixel: the slopes of the blurred indentation (sx = slope_c along the columns then smooth_r
 * along the rows; sy = smooth_c then slope_r), the normal (sx, sy, 1) normalised, its Phong
 * shading minus a flat gel's, the tint of the depth subtracted, the background added, times the
 * marker factor sampled at x - u(x) (1 outside the image), plus the noise, rounded to the nearest
 * integer (half to even) and saturated to [0, 255]. */
static PyObject *py_shade(PyObject *self, PyObject *args) {
    PyObject *o_depth, *o_shear, *o_noise, *o_bg, *o_fac, *o_k[4], *o_tc, *o_tm, *o_out;
    float inv_pc, inv_pr, tint_depth;
    int h, w, margin;
    if (!PyArg_ParseTuple(args, "OOOOOiffOOOOOOfiiO", &o_depth, &o_shear, &o_noise, &o_bg, &o_fac, &margin, &inv_pc, &inv_pr, &o_k[0],
                          &o_k[1], &o_k[2], &o_k[3], &o_tc, &o_tm, &tint_depth, &h, &w, &o_out))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    int ok = 0;
    Py_ssize_t n = (Py_ssize_t)h * w, pads = item_count(o_depth, sizeof(float), "depth");
    if (pads < 0) goto done;
    pads = n > 0 ? pads / n : 0;
    if (pads < 1) {
        PyErr_Format(PyExc_ValueError, "shade: expected at least one %dx%d indentation map; fix: pass (P, h, w) float32", h, w);
        goto done;
    }
    int taps[4];
    for (int k = 0; k < 4; k++) {
        Py_ssize_t t = item_count(o_k[k], sizeof(float), "kernel");
        if (t < 0) goto done;
        taps[k] = (int)t;
        if (taps[k] % 2 == 0) {
            PyErr_Format(PyExc_ValueError, "shade: expected kernels of an odd number of taps, found %d; fix: check _blur_kernels", taps[k]);
            goto done;
        }
    }
    int has_shear = o_shear != Py_None, has_noise = o_noise != Py_None;
    if (get_buf(o_depth, &b[0], 'f', pads * n, 0, "depth") ||
        (has_shear && get_buf(o_shear, &b[1], 'f', pads * n * 2, 0, "shear")) ||
        (has_noise && get_buf(o_noise, &b[2], 'h', pads * n * 3, 0, "noise")) ||
        get_buf(o_bg, &b[3], 'f', n * 3, 0, "background") || get_buf(o_fac, &b[4], 'f', (Py_ssize_t)(h + 2 * margin) * (w + 2 * margin), 0, "factor") ||
        get_buf(o_k[0], &b[5], 'f', taps[0], 0, "smooth_c") || get_buf(o_k[1], &b[6], 'f', taps[1], 0, "slope_c") ||
        get_buf(o_k[2], &b[7], 'f', taps[2], 0, "smooth_r") || get_buf(o_k[3], &b[8], 'f', taps[3], 0, "slope_r") ||
        get_buf(o_tc, &b[9], 'f', 3, 0, "tint_contact") || get_buf(o_tm, &b[10], 'f', 3, 0, "tint_per_mm") ||
        get_buf(o_out, &b[11], 'B', pads * n * 3, 1, "out"))
        goto done;
    int max_taps = 0;
    for (int k = 0; k < 4; k++) max_taps = taps[k] > max_taps ? taps[k] : max_taps;
    float *work = scratch((size_t)(10 * n + 4 * w + max_taps)); /* (the row filters' line: w + max_taps - 1) */
    if (!work) goto done;
    const float *depth = b[0].view.buf, *shear = has_shear ? b[1].view.buf : NULL, *bg = b[3].view.buf, *fac = b[4].view.buf;
    const int16_t *noise = has_noise ? b[2].view.buf : NULL;
    const float *smooth_c = b[5].view.buf, *slope_c = b[6].view.buf, *smooth_r = b[7].view.buf, *slope_r = b[8].view.buf;
    const float *tc = b[9].view.buf, *tm = b[10].view.buf;
    uint8_t *out = b[11].view.buf;
    float *rx = work, *ry = work + n, *sx = work + 2 * n, *sy = work + 3 * n, *lit = work + 4 * n, *mk = work + 7 * n;
    float *line = work + 10 * n;
    float flat[3];
    phong(0.0f, 0.0f, 1.0f, &flat[0], &flat[1], &flat[2]);
    const float neg_inv_depth = -1.0f / tint_depth;
    /* The slopes, the shading and the tint are computed only around the contact: outside its box
     * grown by the filters' half-widths every tap reads a zero depth, so the slopes are exactly 0,
     * the normal (0, 0, 1), the shading a flat gel's (0 after subtracting it) and the tint 0: the
     * value there is the background times the marker factor (plus the noise), as the whole
     * computation gives it. */
    const int half_c = (taps[0] > taps[1] ? taps[0] : taps[1]) / 2, half_r = (taps[2] > taps[3] ? taps[2] : taps[3]) / 2;
    for (Py_ssize_t p = 0; p < pads; p++) {
        const float *d = depth + p * n;
        Box live = contact_box(d, h, w, (uint8_t *)line), region = grow(live, half_r, half_c, h, w);
        memset(lit, 0, (size_t)n * 3 * sizeof(float));
        if (live.r0 <= live.r1) {
            Box rows = {live.r0, live.r1, region.c0, region.c1}; /* the row filters' outputs that can be non-zero */
            /* each row: the difference along it (for the slope along x) and the blur (for the slope along y) */
            filter_rows(d, w, slope_c, taps[1], rx, smooth_c, taps[0], ry, line, rows);
            filter_cols(rx, sx, h, w, smooth_r, taps[2], region, live); /* then each column: the blur */
            filter_cols(ry, sy, h, w, slope_r, taps[3], region, live); /* and the difference */
            shade_box(sx, sy, d, neg_inv_depth, tc, tm, flat, w, region, line, lit);
        }
        const float *u = shear ? shear + p * n * 2 : NULL;
        for (int r = 0; r < h; r++) {
            const float *fac_row = fac + (Py_ssize_t)(r + margin) * (w + 2 * margin) + margin;
            for (int q = 0; q < w; q++) {
                Py_ssize_t i = (Py_ssize_t)r * w + q;
                /* no displacement: the factor's own pixel (the bilinear weights are exactly 1 and 0) */
                float f = u && (u[2 * i] != 0.0f || u[2 * i + 1] != 0.0f)
                              ? sample_padded(fac, h + 2 * margin, w + 2 * margin, margin, (float)q - u[2 * i] * inv_pc,
                                              (float)r - u[2 * i + 1] * inv_pr, 1.0f)
                              : fac_row[q];
                mk[3 * i] = mk[3 * i + 1] = mk[3 * i + 2] = f;
            }
        }
        compose(lit, bg, mk, noise ? noise + p * n * 3 : NULL, out + p * n * 3, 3 * n);
    }
    ok = 1;
done:
    return finish(b, 13, ok);
}

/* warp(src (h + 2 m, w + 2 m) f32 (a margin of m pixels of ``border``), m, shear (P, h, w, 2) f32,
 *      inv_pitch_col, inv_pitch_row, border, h, w, out (P, h, w) f32): the image sampled
 * bilinearly at x - u(x) for each field (taps outside it read ``border``): the markers carried by
 * the shear, as ``shade`` carries them. */
static PyObject *py_warp(PyObject *self, PyObject *args) {
    PyObject *o_src, *o_shear, *o_out;
    float inv_pc, inv_pr, border;
    int h, w, margin;
    Py_ssize_t pads;
    if (!PyArg_ParseTuple(args, "OiOnfffiiO", &o_src, &margin, &o_shear, &pads, &inv_pc, &inv_pr, &border, &h, &w, &o_out)) return NULL;
    Buf b[3];
    memset(b, 0, sizeof(b));
    int ok = 0;
    Py_ssize_t n = (Py_ssize_t)h * w;
    if (get_buf(o_src, &b[0], 'f', (Py_ssize_t)(h + 2 * margin) * (w + 2 * margin), 0, "src") || get_buf(o_shear, &b[1], 'f', pads * n * 2, 0, "shear") ||
        get_buf(o_out, &b[2], 'f', pads * n, 1, "out"))
        goto done;
    const float *src = b[0].view.buf, *u = b[1].view.buf;
    float *out = b[2].view.buf;
    for (Py_ssize_t p = 0; p < pads; p++)
        for (int r = 0; r < h; r++)
            for (int q = 0; q < w; q++) {
                Py_ssize_t i = p * n + (Py_ssize_t)r * w + q;
                out[i] = sample_padded(src, h + 2 * margin, w + 2 * margin, margin, (float)q - u[2 * i] * inv_pc,
                                       (float)r - u[2 * i + 1] * inv_pr, border);
            }
    ok = 1;
done:
    return finish(b, 3, ok);
}

static PyMethodDef methods[] = {
    {"indent", py_indent, METH_VARARGS, "Indentation maps of the pads from their rays (see the C source)."},
    {"winkler", py_winkler, METH_VARARGS, "The Winkler layer's depths from gaps and volumes (see the C source)."},
    {"ray_frame", py_ray_frame, METH_VARARGS, "A pad's rays in the world frame."},
    {"shear_pose", py_shear_pose, METH_VARARGS, "A body's pose in a pad's frame."},
    {"shear_coeffs", py_shear_coeffs, METH_VARARGS, "A pad's affine displacement field from its anchor and pose."},
    {"shear_peaks", py_shear_peaks, METH_VARARGS, "Each pad's largest displacement inside its contact."},
    {"shear_field", py_shear_field, METH_VARARGS, "The pads' shear fields: affine, decayed, clipped."},
    {"shade", py_shade, METH_VARARGS, "Tactile RGB images from indentation, shear and noise."},
    {"warp", py_warp, METH_VARARGS, "An image carried by shear fields (backward warp)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sensor", "The gel sensor's per-step chains in C.", -1, methods};

PyMODINIT_FUNC PyInit__sensor(void) {
    LIGHT_A = (float)(1.0 / sqrt(1.0 + 0.344 * 0.344));
    LIGHT_C = 0.344f * LIGHT_A;
    return PyModule_Create(&module);
}
