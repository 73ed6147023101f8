/* The ideal V's blurred model power and its gradient, one fused pass: the fit's inner loop compiled.
 *
 * The same numbers as mmbvel.estimator._model._blurred_power with pieces None (the closed form of
 * _v_parts averaged over the window's cubature points), in float32, to within float32 rounding: see
 * that module for the formulas. sin(pi a) and cos(pi a) come from an exact reduction a = k + r,
 * |r| <= 1/2 (k an integer, so the reduction loses nothing), and polynomials in r accurate to a few
 * units of float32 rounding; everything in the loop is arithmetic, so the compiler vectorises it (an
 * AVX2 clone where the CPU has it).
 *
 * Built by pip at install as the optional extension mmbvel.estimator._ckernel; without it the numpy
 * path runs.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "_ckernel.h"

/* sin(pi x), cos(pi x): x = k + r with k = rint(x); (-1)^k (sin(pi r), cos(pi r)). Plain arithmetic and
 * integer bit operations (no libm call), so that every loop below vectorises on any x86-64 */
static inline void sincospi(float x, float *s, float *c)
{
    const float magic = 12582912.0f; /* 1.5 * 2^23: (x + magic) - magic rounds x to an integer, |x| < 2^22 */
    float k = (x + magic) - magic;
    float r = x - k;
    float r2 = r * r;
    /* Taylor series of sin(pi r) and cos(pi r) to r^11 and r^12: under 6e-8 for |r| <= 1/2 */
    float sp = r * (3.14159265f + r2 * (-5.16771278f + r2 * (2.55016404f + r2 * (-0.599264530f
              + r2 * (0.0821458866f + r2 * -0.00737043094f)))));
    float cp = 1.0f + r2 * (-4.93480220f + r2 * (4.05871213f + r2 * (-1.33526277f
              + r2 * (0.235330630f + r2 * (-0.0258068914f + r2 * 0.00192957431f)))));
    float sign = (float)(1 - (((int)k & 1) << 1)); /* (-1)^k */
    *s = sign * sp;
    *c = sign * cp;
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define MMBVEL_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define MMBVEL_CLONES
#endif

/* The two halves' sinc terms at one sample: Sa, Sb, sa, ca, sb, cb, pa, pb (see v_power in _model.py) */
#define V_TERMS                                                                                          \
    float x = kx[i] + ox, y = ky[i] + oy;                                                                \
    /* a = omega . (U, V + H), b = omega . (U, V - H); the nudge keeps sinc's 0 / 0 away */               \
    float a = x * pu + y * pvp + 1e-30f;                                                                 \
    float b = x * pu + y * pvm + 1e-30f;                                                                 \
    float sa, ca, sb, cb;                                                                                \
    sincospi(a, &sa, &ca);                                                                               \
    sincospi(b, &sb, &cb);                                                                               \
    float pa = 3.14159265f * a, pb = 3.14159265f * b;                                                    \
    float Sa = sa / pa, Sb = sb / pb;                                                                    \
    float C = ca * cb - sa * sb; /* cos(pi (a + b)) */                                                   \
    float SaSb = Sa * Sb;

/* One cubature point's 4 |K|^2 at the n samples, added into G. */
MMBVEL_CLONES
static void v_point(const float *restrict kx, const float *restrict ky, Py_ssize_t n, float ox, float oy,
                    float pu, float pvp, float pvm, float *restrict G)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        V_TERMS
        G[i] += Sa * Sa + Sb * Sb + 2.0f * SaSb * C;
    }
}

/* The same with the gradient's parts: d(4 |K|^2)/d(U, V, H) / (2 pi) = (kx A, ky A, ky B), into d0-d2. */
MMBVEL_CLONES
static void v_point_jac(const float *restrict kx, const float *restrict ky, Py_ssize_t n, float ox, float oy,
                        float pu, float pvp, float pvm, float *restrict G, float *restrict d0, float *restrict d1,
                        float *restrict d2)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        V_TERMS
        G[i] += Sa * Sa + Sb * Sb + 2.0f * SaSb * C;
        float dSa = (ca - Sa) / pa, dSb = (cb - Sb) / pb;
        float t = (sa * cb + ca * sb) * SaSb;
        float Ga = (Sb * C + Sa) * dSa - t;
        float Gb = (Sa * C + Sb) * dSb - t;
        float A = Ga + Gb, B = Ga - Gb;
        d0[i] += x * A;
        d1[i] += y * A;
        d2[i] += y * B;
    }
}

/* The samples of one block of the pieces' loop: every piece is added to a block's six sums (K and the
 * gradient's parts) before the next block is read, so a cubature point reads the samples once and the
 * sums stay in the first-level cache; with n samples in arrays of their own, each piece would read and
 * write all six from the second level (2.5 x slower with the gradient at 2500 samples and 27 pieces) */
#define PIECE_BLOCK 32

/* One piece's terms at lane b of a block: K = sum_j f_j sinc(a_j) exp(-i ph_j), a_j = omega . D_j,
 * ph_j = 2 pi omega . c_j (psf_power in _model.py); with the gradient's parts A, B when jac */
#define PIECE_TERMS(jac)                                                                                 \
    float a = x[b] * c[0] + y[b] * c[1] + 1e-30f;                                                        \
    float sa, ca, sp, cp;                                                                                \
    sincospi(a, &sa, &ca);                                                                               \
    sincospi(x[b] * c[2] + y[b] * c[3], &sp, &cp); /* ph / pi = 2 omega . c_j */                         \
    float pa = 3.14159265f * a;                                                                          \
    float sn = sa / pa;                                                                                  \
    float snc = sn * cp, sns = sn * sp;                                                                  \
    Kr[b] += c[4] * snc;                                                                                 \
    Ki[b] -= c[4] * sns;                                                                                 \
    if (jac) {                                                                                           \
        float ds = (ca - sn) / a; /* sinc'(a) */                                                         \
        float dsc = ds * cp, dss = ds * sp;                                                              \
        Ar[b] += c[5] * dsc - c[6] * sns;                                                                \
        Ai[b] -= c[5] * dss + c[6] * snc;                                                                \
        Br[b] += c[7] * dsc - c[8] * sns;                                                                \
        Bi[b] -= c[7] * dss + c[8] * snc;                                                                \
    }

/* One cubature point of a piecewise-linear stroke: its pieces (coef, 9 numbers each) summed into K and its
 * parts a block of samples at a time, then |K|^2 added into G and (jac) the gradient (kx gA, ky gA, ky gB) */
MMBVEL_CLONES
static void pieces_point(const float *restrict kx, const float *restrict ky, Py_ssize_t n, float ox, float oy,
                         const float *restrict coef, Py_ssize_t np_, int jac, float *restrict G,
                         float *restrict d0, float *restrict d1, float *restrict d2)
{
    for (Py_ssize_t i0 = 0; i0 < n; i0 += PIECE_BLOCK) {
        Py_ssize_t nb = n - i0 < PIECE_BLOCK ? n - i0 : PIECE_BLOCK;
        float x[PIECE_BLOCK], y[PIECE_BLOCK];
        float Kr[PIECE_BLOCK] = {0}, Ki[PIECE_BLOCK] = {0}, Ar[PIECE_BLOCK] = {0}, Ai[PIECE_BLOCK] = {0};
        float Br[PIECE_BLOCK] = {0}, Bi[PIECE_BLOCK] = {0};
        for (Py_ssize_t b = 0; b < PIECE_BLOCK; b++) { /* a short last block's spare lanes at omega = 0 */
            x[b] = b < nb ? kx[i0 + b] + ox : 0.0f;
            y[b] = b < nb ? ky[i0 + b] + oy : 0.0f;
        }
        if (jac) {
            for (Py_ssize_t j = 0; j < np_; j++) {
                const float *c = coef + 9 * j;
                for (Py_ssize_t b = 0; b < PIECE_BLOCK; b++) {
                    PIECE_TERMS(1)
                }
            }
            for (Py_ssize_t b = 0; b < nb; b++) {
                Py_ssize_t i = i0 + b;
                G[i] += Kr[b] * Kr[b] + Ki[b] * Ki[b];
                float gA = 2.0f * (Kr[b] * Ar[b] + Ki[b] * Ai[b]), gB = 2.0f * (Kr[b] * Br[b] + Ki[b] * Bi[b]);
                d0[i] += x[b] * gA;
                d1[i] += y[b] * gA;
                d2[i] += y[b] * gB;
            }
        } else {
            for (Py_ssize_t j = 0; j < np_; j++) {
                const float *c = coef + 9 * j;
                for (Py_ssize_t b = 0; b < PIECE_BLOCK; b++) {
                    PIECE_TERMS(0)
                }
            }
            for (Py_ssize_t b = 0; b < nb; b++)
                G[i0 + b] += Kr[b] * Kr[b] + Ki[b] * Ki[b];
        }
    }
}

/* The cubature's sums to its mean: G (n) times cG and, when d is not NULL, the gradient (3 x n) times cD */
static void scale_sums(float *restrict G, float *restrict d, Py_ssize_t n, float cG, float cD)
{
    for (Py_ssize_t i = 0; i < n; i++)
        G[i] *= cG;
    if (d != NULL)
        for (Py_ssize_t i = 0; i < 3 * n; i++)
            d[i] *= cD;
}

void mm_v_power(const float *kx, const float *ky, Py_ssize_t n, const float *ox, const float *oy, Py_ssize_t m,
                double U, double V, double H, float *G, float *dG)
{
    float *d0 = dG, *d1 = dG ? dG + n : NULL, *d2 = dG ? dG + 2 * n : NULL;
    memset(G, 0, sizeof(float) * n);
    if (dG)
        memset(dG, 0, sizeof(float) * 3 * n);
    for (Py_ssize_t j = 0; j < m; j++) {
        if (dG)
            v_point_jac(kx, ky, n, ox[j], oy[j], (float)U, (float)(V + H), (float)(V - H), G, d0, d1, d2);
        else
            v_point(kx, ky, n, ox[j], oy[j], (float)U, (float)(V + H), (float)(V - H), G);
    }
    /* |K|^2 = G / 4, its gradient (2 pi / 4) (kx A, ky A, ky B), each the cubature's mean */
    scale_sums(G, d0, n, 0.25f / (float)m, (float)(0.5 * 3.14159265358979 / (double)m));
}

void mm_pieces_coefs(const double *fv, const double *sv, Py_ssize_t np_, double U, double V, double H, float *coef)
{
    /* the pieces' coefficients (as psf_power computes them, in float64): D_j, 2 c_j, f_j and the weights */
    double cfx = 0.0, cfy = 0.0, cf = 0.0, cfs = 0.0;
    for (Py_ssize_t j = 0; j < np_; j++) {
        double f = fv[j], sj = sv[j];
        double dx = 2.0 * f * U, dy = 2.0 * f * (V + H * sj);
        double cx = cfx + 0.5 * dx, cy = cfy + 0.5 * dy; /* centre of the piece along the path */
        double C = 2.0 * (cf + 0.5 * f), Cs = 2.0 * (cfs + 0.5 * f * sj);
        cfx += dx;
        cfy += dy;
        cf += f;
        cfs += f * sj;
        float *c = coef + 9 * j;
        c[0] = (float)dx;
        c[1] = (float)dy;
        c[2] = (float)(2.0 * cx);
        c[3] = (float)(2.0 * cy);
        c[4] = (float)f;
        c[5] = (float)(2.0 * f * f);
        c[6] = (float)(2.0 * 3.14159265358979 * f * C);
        c[7] = (float)(2.0 * f * f * sj);
        c[8] = (float)(2.0 * 3.14159265358979 * f * Cs);
    }
}

void mm_pieces_power(const float *kx, const float *ky, Py_ssize_t n, const float *ox, const float *oy, Py_ssize_t m,
                     const float *coef, Py_ssize_t np_, float *G, float *dG)
{
    int jac = dG != NULL;
    float *d0 = dG, *d1 = jac ? d0 + n : NULL, *d2 = jac ? d0 + 2 * n : NULL;
    memset(G, 0, sizeof(float) * n);
    if (jac)
        memset(d0, 0, sizeof(float) * 3 * n);
    for (Py_ssize_t q = 0; q < m; q++)
        pieces_point(kx, ky, n, ox[q], oy[q], coef, np_, jac, G, d0, d1, d2);
    scale_sums(G, d0, n, 1.0f / (float)m, 1.0f / (float)m);
}

static int get_buffer(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t n, const char *name)
{
    if (PyObject_GetBuffer(obj, view, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    if (view->itemsize != 4 || view->format == NULL || strcmp(view->format, "f") != 0 ||
        (n >= 0 && view->len != n * 4)) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_ValueError, "%s must be a contiguous float32 array of the samples' length", name);
        return -1;
    }
    return 0;
}

/* A buffer of n items of one type: format "f" (float32), "d" (float64), "q"/"l" (int64) or "B" (uint8) */
int mm_get_typed(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t n, const char *name, char type)
{
    if (PyObject_GetBuffer(obj, view, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    int ok;
    switch (type) {
    case 'q':
        ok = view->itemsize == 8 && (strcmp(f, "q") == 0 || strcmp(f, "l") == 0);
        break;
    case 'd':
        ok = view->itemsize == 8 && strcmp(f, "d") == 0;
        break;
    case 'B':
        ok = view->itemsize == 1 && (strcmp(f, "B") == 0 || strcmp(f, "?") == 0);
        break;
    default:
        ok = view->itemsize == 4 && strcmp(f, "f") == 0;
    }
    if (!ok || (n >= 0 && view->len != n * view->itemsize)) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_ValueError, "%s: a contiguous array of the wrong type or length", name);
        return -1;
    }
    return 0;
}


/* v_power(kx, ky, offsets, U, V, H, G, dG or None): G (n) and dG (3 x n, flat) filled */
static PyObject *v_power(PyObject *self, PyObject *args)
{
    PyObject *okx, *oky, *ooff, *oG, *odG;
    double U, V, H;
    if (!PyArg_ParseTuple(args, "OOOdddOO", &okx, &oky, &ooff, &U, &V, &H, &oG, &odG))
        return NULL;
    Py_buffer bkx, bky, bG, bdG;
    if (get_buffer(okx, &bkx, 0, -1, "kx") < 0)
        return NULL;
    Py_ssize_t n = bkx.len / 4;
    int jac = odG != Py_None;
    PyObject *offsets = PySequence_Fast(ooff, "offsets must be a sequence of (dx, dy) pairs");
    int ok = offsets != NULL && get_buffer(oky, &bky, 0, n, "ky") == 0;
    if (!ok) {
        Py_XDECREF(offsets);
        PyBuffer_Release(&bkx);
        return NULL;
    }
    if (get_buffer(oG, &bG, 1, n, "G") < 0) {
        ok = 0;
    } else if (jac && get_buffer(odG, &bdG, 1, 3 * n, "dG") < 0) {
        PyBuffer_Release(&bG);
        ok = 0;
    }
    if (!ok) {
        Py_DECREF(offsets);
        PyBuffer_Release(&bkx);
        PyBuffer_Release(&bky);
        return NULL;
    }
    Py_ssize_t m = PySequence_Fast_GET_SIZE(offsets);
    float *ox = PyMem_Malloc(sizeof(float) * (m > 0 ? m : 1)), *oy = PyMem_Malloc(sizeof(float) * (m > 0 ? m : 1));
    for (Py_ssize_t j = 0; ok && j < m; j++) {
        PyObject *pair = PySequence_Fast_GET_ITEM(offsets, j);
        double dx, dy;
        if (!PyArg_ParseTuple(pair, "dd", &dx, &dy)) {
            ok = 0;
            break;
        }
        ox[j] = (float)dx;
        oy[j] = (float)dy;
    }
    if (ok && m < 1) {
        PyErr_SetString(PyExc_ValueError, "offsets must hold at least one (dx, dy) pair");
        ok = 0;
    }
    if (ok) {
        float *kx = bkx.buf, *ky = bky.buf, *G = bG.buf;
        Py_BEGIN_ALLOW_THREADS
        mm_v_power(kx, ky, n, ox, oy, m, U, V, H, G, jac ? bdG.buf : NULL);
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(ox);
    PyMem_Free(oy);
    Py_DECREF(offsets);
    PyBuffer_Release(&bkx);
    PyBuffer_Release(&bky);
    PyBuffer_Release(&bG);
    if (jac)
        PyBuffer_Release(&bdG);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* pieces_power(kx, ky, offsets, U, V, H, f, s, G, dG or None): the piecewise-linear stroke's |K|^2 (and its
 * gradient in (U, V, H)) averaged over the cubature points, as _blurred_power in _model.py with pieces */
static PyObject *pieces_power(PyObject *self, PyObject *args)
{
    PyObject *okx, *oky, *ooff, *of, *os, *oG, *odG;
    double U, V, H;
    if (!PyArg_ParseTuple(args, "OOOdddOOOO", &okx, &oky, &ooff, &U, &V, &H, &of, &os, &oG, &odG))
        return NULL;
    int jac = odG != Py_None;
    PyObject *offsets = PySequence_Fast(ooff, "offsets must be a sequence of (dx, dy) pairs");
    PyObject *fs = offsets ? PySequence_Fast(of, "f must be a sequence of floats") : NULL;
    PyObject *ss = fs ? PySequence_Fast(os, "s must be a sequence of floats") : NULL;
    Py_buffer bkx, bky, bG, bdG;
    int nb = 0, ok = ss != NULL;
    Py_ssize_t n = 0, m = 0, np_ = 0;
    if (ok && get_buffer(okx, &bkx, 0, -1, "kx") == 0) {
        nb = 1;
        n = bkx.len / 4;
        if (get_buffer(oky, &bky, 0, n, "ky") == 0) {
            nb = 2;
            if (get_buffer(oG, &bG, 1, n, "G") == 0) {
                nb = 3;
                if (jac && get_buffer(odG, &bdG, 1, 3 * n, "dG") == 0)
                    nb = 4;
            }
        }
    }
    ok = ok && nb == (jac ? 4 : 3);
    if (ok) {
        m = PySequence_Fast_GET_SIZE(offsets);
        np_ = PySequence_Fast_GET_SIZE(fs);
        if (m < 1 || np_ < 1 || PySequence_Fast_GET_SIZE(ss) != np_) {
            PyErr_SetString(PyExc_ValueError, "need at least one offset, and as many s as f (at least one)");
            ok = 0;
        }
    }
    float *work = ok ? PyMem_Malloc(sizeof(float) * (2 * m + 9 * np_ + 1)) : NULL;
    if (ok && work == NULL) {
        PyErr_NoMemory();
        ok = 0;
    }
    float *ox = work, *oy = ox ? ox + m : NULL, *coef = oy ? oy + m : NULL;
    for (Py_ssize_t j = 0; ok && j < m; j++) {
        double dx, dy;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(offsets, j), "dd", &dx, &dy))
            ok = 0;
        else {
            ox[j] = (float)dx;
            oy[j] = (float)dy;
        }
    }
    /* the pieces' f and s, then their coefficients */
    double *fsv = ok ? PyMem_Malloc(sizeof(double) * (2 * np_ + 1)) : NULL;
    if (ok && fsv == NULL) {
        PyErr_NoMemory();
        ok = 0;
    }
    for (Py_ssize_t j = 0; ok && j < np_; j++) {
        fsv[j] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fs, j));
        fsv[np_ + j] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(ss, j));
        if (PyErr_Occurred())
            ok = 0;
    }
    if (ok)
        mm_pieces_coefs(fsv, fsv + np_, np_, U, V, H, coef);
    PyMem_Free(fsv);
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        mm_pieces_power(bkx.buf, bky.buf, n, ox, oy, m, coef, np_, bG.buf, jac ? bdG.buf : NULL);
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(work);
    if (nb >= 1)
        PyBuffer_Release(&bkx);
    if (nb >= 2)
        PyBuffer_Release(&bky);
    if (nb >= 3)
        PyBuffer_Release(&bG);
    if (nb >= 4)
        PyBuffer_Release(&bdG);
    Py_XDECREF(offsets);
    Py_XDECREF(fs);
    Py_XDECREF(ss);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* The periodic component's power from cv2.dft's packed (CCS) real transform of the frame (the tail of
 * _packed_periodic_power in _periodic.py): the smooth component's rank-2 spectrum
 * (a(q) D_rows(k) + D_cols(q) b(k)) / L(q, k) taken from each bin's F, |F - s|^2 into out (H x (W/2 + 1)).
 * Complex tables as (re, im) float pairs: a (H), b (W/2 + 1), dft_rows (W x (W/2 + 1)), dft_cols (H x H). */
static void periodic_tail(const float *restrict x, const float *restrict buf, Py_ssize_t h, Py_ssize_t w,
                          const float *restrict a, const float *restrict bq, const float *restrict dft_rows,
                          const float *restrict dft_cols, const float *restrict inv_lap, float *restrict work,
                          float *restrict out)
{
    Py_ssize_t nr = w / 2 + 1, nk = (w - 1) / 2;
    float *Dr = work, *Dc = work + 2 * nr; /* D_rows (nr pairs), D_cols (h pairs) */
    memset(work, 0, sizeof(float) * 2 * (nr + h));
    for (Py_ssize_t c = 0; c < w; c++) {
        float d = x[(h - 1) * w + c] - x[c];
        const float *row = dft_rows + 2 * c * nr;
        for (Py_ssize_t k = 0; k < 2 * nr; k++)
            Dr[k] += d * row[k];
    }
    for (Py_ssize_t r = 0; r < h; r++) {
        float d = x[r * w + w - 1] - x[r * w];
        const float *row = dft_cols + 2 * r * h;
        for (Py_ssize_t q = 0; q < 2 * h; q++)
            Dc[q] += d * row[q];
    }
    for (Py_ssize_t q = 0; q < h; q++) {
        float ar = a[2 * q], ai = a[2 * q + 1], cr = Dc[2 * q], ci = Dc[2 * q + 1];
        const float *L = inv_lap + q * nr, *F = buf + q * w;
        float *o = out + q * nr;
        /* the complex columns k = 1 .. nk: (re, im) at 2k - 1, 2k of the packed row */
        for (Py_ssize_t k = 1; k <= nk; k++) {
            float sr = (ar * Dr[2 * k] - ai * Dr[2 * k + 1] + cr * bq[2 * k] - ci * bq[2 * k + 1]) * L[k];
            float si = (ar * Dr[2 * k + 1] + ai * Dr[2 * k] + cr * bq[2 * k + 1] + ci * bq[2 * k]) * L[k];
            float er = F[2 * k - 1] - sr, ei = F[2 * k] - si;
            o[k] = er * er + ei * ei;
        }
        /* columns 0 and W / 2 (even W): a real column's DFT packed along the rows of packed column 0 and W - 1 */
        Py_ssize_t m = q < h - q ? q : h - q;
        Py_ssize_t ire = m == 0 ? 0 : 2 * m - 1, iim = m == 0 ? h : 2 * m;
        if (h % 2 == 0 && q == h / 2) {
            ire = h - 1;
            iim = h;
        }
        float sign = q > h / 2 ? -1.0f : 1.0f;
        for (int e = 0; e < (w % 2 == 0 ? 2 : 1); e++) {
            Py_ssize_t k = e == 0 ? 0 : w / 2, col = e == 0 ? 0 : w - 1;
            float fr = buf[ire * w + col], fi = iim < h ? sign * buf[iim * w + col] : 0.0f;
            float sr = (ar * Dr[2 * k] - ai * Dr[2 * k + 1] + cr * bq[2 * k] - ci * bq[2 * k + 1]) * L[k];
            float si = (ar * Dr[2 * k + 1] + ai * Dr[2 * k] + cr * bq[2 * k + 1] + ci * bq[2 * k]) * L[k];
            float er = fr - sr, ei = fi - si;
            o[k] = er * er + ei * ei;
        }
    }
    out[0] = 0.0f;
}

/* |F|^2 on the rfft2 half-plane from cv2.dft's packed (CCS) real transform buf (H x W), into out
 * (H x (W/2 + 1)): make_power2 in _fft.py. */
static void packed_power_tail(const float *restrict buf, Py_ssize_t h, Py_ssize_t w, float *restrict out)
{
    Py_ssize_t nr = w / 2 + 1, nk = (w - 1) / 2;
    for (Py_ssize_t q = 0; q < h; q++) {
        const float *F = buf + q * w;
        float *o = out + q * nr;
        for (Py_ssize_t k = 1; k <= nk; k++)
            o[k] = F[2 * k - 1] * F[2 * k - 1] + F[2 * k] * F[2 * k];
        Py_ssize_t m = q < h - q ? q : h - q;
        Py_ssize_t ire = m == 0 ? 0 : 2 * m - 1, iim = m == 0 ? h : 2 * m;
        if (h % 2 == 0 && q == h / 2) {
            ire = h - 1;
            iim = h;
        }
        for (int e = 0; e < (w % 2 == 0 ? 2 : 1); e++) {
            Py_ssize_t k = e == 0 ? 0 : w / 2, col = e == 0 ? 0 : w - 1;
            float fr = buf[ire * w + col], fi = iim < h ? buf[iim * w + col] : 0.0f;
            o[k] = fr * fr + fi * fi;
        }
    }
}

/* packed_power(h, w, buf, out): see packed_power_tail */
static PyObject *packed_power(PyObject *self, PyObject *args)
{
    PyObject *ob, *oo;
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "nnOO", &h, &w, &ob, &oo))
        return NULL;
    if (h < 2 || w < 2) {
        PyErr_SetString(PyExc_ValueError, "the frame must be at least 2 x 2");
        return NULL;
    }
    Py_buffer bb, bo;
    if (get_buffer(ob, &bb, 0, h * w, "buf") < 0)
        return NULL;
    if (get_buffer(oo, &bo, 1, h * (w / 2 + 1), "out") < 0) {
        PyBuffer_Release(&bb);
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    packed_power_tail(bb.buf, h, w, bo.buf);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bb);
    PyBuffer_Release(&bo);
    Py_RETURN_NONE;
}

/* Every ring's peak in every constraint window of the whitened polar samples white (n_rho x m x n), refined
 * to a sub-bin direction, and whether it is a ridge point (ridge_lanes in _spectrum.py, the same operations in
 * the same precisions: float32 for the samples and their logs, float64 for the directions). Outputs are
 * m x n_rho: wx, wy, theta (float64), peak (float32), keep (uint8). */
__attribute__((optimize("fp-contract=off")))
static void lanes(const float *white, Py_ssize_t n_rho, Py_ssize_t m, Py_ssize_t n, const double *theta0,
                  const long long *k_max, const double *log_span, const double *log_bins, const double *rho,
                  double dtheta, double margin_bits, double *wx, double *wy, float *peak, double *theta,
                  unsigned char *keep)
{
    Py_ssize_t total = n_rho * m * n;
    for (Py_ssize_t r = 0; r < n_rho; r++) {
        for (Py_ssize_t j = 0; j < m; j++) {
            const float *x = white + (r * m + j) * n;
            /* numpy's argmax: the first largest, or the first NaN */
            Py_ssize_t k = 0;
            float best = x[0];
            if (!isnan(best))
                for (Py_ssize_t i = 1; i < n; i++) {
                    float v = x[i];
                    if (isnan(v)) {
                        k = i;
                        break;
                    }
                    if (v > best) {
                        best = v;
                        k = i;
                    }
                }
            Py_ssize_t f = (r * m + j) * n + k;
            float y[3];
            for (int d = 0; d < 3; d++) {
                Py_ssize_t g = f + d - 1;
                g = g < 0 ? 0 : (g >= total ? total - 1 : g); /* take(mode="clip") */
                y[d] = white[g];
            }
            double thr = log_bins[r] + log_span[j];
            thr = thr > 1.0 ? thr : 1.0;
            thr += margin_bits;
            Py_ssize_t o = j * n_rho + r;
            peak[o] = y[1];
            keep[o] = ((double)y[1] > thr) && k >= 1 && k <= k_max[j];
            float l0 = logf(y[0] > 1e-12f ? y[0] : 1e-12f), l1 = logf(y[1] > 1e-12f ? y[1] : 1e-12f);
            float l2 = logf(y[2] > 1e-12f ? y[2] : 1e-12f);
            float den = (l0 - 2.0f * l1) + l2;
            float off = 0.0f;
            if (den < 0.0f) {
                off = (0.5f * (l0 - l2)) / den;
                off = off > -0.5f ? off : -0.5f;
                off = off < 0.5f ? off : 0.5f;
            }
            double t = theta0[j] + ((double)k + (double)off) * dtheta;
            theta[o] = t;
            wx[o] = rho[r] * cos(t);
            wy[o] = rho[r] * sin(t);
        }
    }
}

/* ridge_lanes(white, m, n, theta0, k_max, log_span, log_bins, rho, dtheta, margin_bits, wx, wy, peak, theta,
 *             keep): see lanes */
static PyObject *ridge_lanes(PyObject *self, PyObject *args)
{
    PyObject *o[11];
    Py_ssize_t m, n;
    double dtheta, margin_bits;
    if (!PyArg_ParseTuple(args, "OnnOOOOOddOOOOO", &o[0], &m, &n, &o[1], &o[2], &o[3], &o[4], &o[5], &dtheta,
                          &margin_bits, &o[6], &o[7], &o[8], &o[9], &o[10]))
        return NULL;
    if (m < 1 || n < 1) {
        PyErr_SetString(PyExc_ValueError, "need at least one window of one direction");
        return NULL;
    }
    Py_buffer v[11];
    const char types[11] = {'f', 'd', 'q', 'd', 'd', 'd', 'd', 'd', 'f', 'd', 'B'};
    const char *names[11] = {"white", "theta0", "k_max", "log_span", "log_bins", "rho", "wx", "wy", "peak",
                             "theta", "keep"};
    int got = 0, ok = 1;
    Py_ssize_t n_rho = -1;
    for (; got < 11; got++) {
        Py_ssize_t want = got == 0 ? -1 : (got <= 3 ? m : (got <= 5 ? n_rho : m * n_rho));
        if (mm_get_typed(o[got], &v[got], got >= 6, want, names[got], types[got]) < 0) {
            ok = 0;
            break;
        }
        if (got == 0) {
            if (v[0].len % (4 * m * n) != 0 || v[0].len == 0) {
                PyErr_SetString(PyExc_ValueError, "white must hold n_rho x m x n float32 samples");
                got++;
                ok = 0;
                break;
            }
            n_rho = v[0].len / (4 * m * n);
        }
    }
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        lanes(v[0].buf, n_rho, m, n, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf, dtheta, margin_bits,
              v[6].buf, v[7].buf, v[8].buf, v[9].buf, v[10].buf);
        Py_END_ALLOW_THREADS
    }
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* The paper's line fit in each window over its kept ring points (see _windowed.WindowedSpectrum.line_fits):
 * out[j] = (gamma, var, count, median peak, energy above 1). beta_prev NaN: unit weights; else paper_weights. */
static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

/* _methods.paper_weights of one point: its distance in direction from the last V's other ridge, times its power
 * over the window's strongest (in float32, as numpy's), floored at 1e-9 */
static inline double paper_weight(float p, float pmax, double t, double beta_prev)
{
    const double half_pi = 1.5707963267948966, pi = 3.141592653589793;
    float wp = p / pmax;
    double d = fmod(t - (half_pi + beta_prev) + half_pi, pi);
    if (d < 0)
        d += pi;
    d -= half_pi;
    double w = fabs(d) / half_pi * (double)wp;
    return w > 1e-9 ? w : 1e-9;
}

static void fits(Py_ssize_t m, Py_ssize_t n, const double *wx, const double *wy, const float *pw,
                 const double *tp, const unsigned char *keep, double beta_prev, float *scratch, double *out)
{
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *x = wx + j * n, *y = wy + j * n, *t = tp + j * n;
        const float *p = pw + j * n;
        const unsigned char *k = keep + j * n;
        double cnt = 0.0, energy = 0.0;
        float pmax = 0.0f;
        Py_ssize_t c = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!k[i])
                continue;
            cnt += 1.0;
            if (p[i] > pmax)
                pmax = p[i];
            float e = p[i] - 1.0f; /* in float32, as numpy's pw - 1.0 */
            if (e > 0.0f)
                energy += (double)e;
            scratch[c++] = p[i];
        }
        double *o = out + 5 * j;
        o[2] = cnt;
        o[4] = energy;
        if (c == 0) {
            o[0] = o[1] = o[3] = NAN;
            continue;
        }
        qsort(scratch, (size_t)c, sizeof(float), cmp_float);
        float pair = c % 2 ? 0.0f : scratch[c / 2 - 1] + scratch[c / 2]; /* in float32, as numpy's */
        o[3] = c % 2 ? (double)scratch[c / 2] : 0.5 * (double)pair;
        /* the weights: 1 on kept points, or paper_weights normalised to a mean of 1 */
        double sw = 0.0, scale = 1.0;
        int paper = !isnan(beta_prev);
        if (paper) {
            for (Py_ssize_t i = 0; i < n; i++) {
                if (!k[i])
                    continue;
                sw += paper_weight(p[i], pmax, t[i], beta_prev);
            }
            scale = cnt / sw;
        }
        double sxx = 0.0, sxy = 0.0, sw2 = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!k[i])
                continue;
            double w = 1.0;
            if (paper) {
                w = paper_weight(p[i], pmax, t[i], beta_prev) * scale;
            }
            sxx += w * x[i] * x[i];
            sxy += w * x[i] * y[i];
            sw2 += w * w;
        }
        double gamma = sxy / sxx;
        double n_eff = cnt * cnt / sw2, srr = 0.0, sxx2 = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!k[i])
                continue;
            double w = 1.0;
            if (paper) {
                w = paper_weight(p[i], pmax, t[i], beta_prev) * scale;
            }
            double r = y[i] - gamma * x[i];
            srr += w * r * r;
            sxx2 += (w * x[i]) * (w * x[i]);
        }
        double den = cnt * (1.0 - 1.0 / n_eff);
        double s2 = srr / (den > 1e-12 ? den : 1e-12);
        o[0] = sxx > 0.0 ? gamma : NAN;
        o[1] = s2 * sxx2 / (sxx * sxx);
    }
}

/* lane_fits(m, n, wx, wy, peak, theta, keep, beta_prev, out): see fits; out m x 5 float64 */
static PyObject *lane_fits(PyObject *self, PyObject *args)
{
    PyObject *o[6];
    Py_ssize_t m, n;
    double beta_prev;
    if (!PyArg_ParseTuple(args, "nnOOOOOdO", &m, &n, &o[0], &o[1], &o[2], &o[3], &o[4], &beta_prev, &o[5]))
        return NULL;
    if (m < 1 || n < 1) {
        PyErr_SetString(PyExc_ValueError, "need at least one window of one ring");
        return NULL;
    }
    Py_buffer v[6];
    const char types[6] = {'d', 'd', 'f', 'd', 'B', 'd'};
    const char *names[6] = {"wx", "wy", "peak", "theta", "keep", "out"};
    int got = 0, ok = 1;
    for (; got < 6; got++) {
        if (mm_get_typed(o[got], &v[got], got == 5, got == 5 ? 5 * m : m * n, names[got], types[got]) < 0) {
            ok = 0;
            break;
        }
    }
    float *scratch = ok ? (float *)PyMem_Malloc((size_t)n * sizeof(float)) : NULL;
    if (ok && scratch == NULL) {
        PyErr_NoMemory();
        ok = 0;
    }
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        fits(m, n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, beta_prev, scratch, v[5].buf);
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(scratch);
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* periodic(x, buf, a, b, dft_rows, dft_cols, inv_lap, out): see periodic_tail; x, buf H x W float32 */
static PyObject *periodic(PyObject *self, PyObject *args)
{
    PyObject *o[8];
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "nnOOOOOOOO", &h, &w, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7]))
        return NULL;
    if (h < 2 || w < 2) {
        PyErr_SetString(PyExc_ValueError, "the frame must be at least 2 x 2");
        return NULL;
    }
    Py_ssize_t nr = w / 2 + 1;
    Py_ssize_t lens[8] = {h * w, h * w, 2 * h, 2 * nr, 2 * w * nr, 2 * h * h, h * nr, h * nr};
    const char *names[8] = {"x", "buf", "a", "b", "dft_rows", "dft_cols", "inv_lap", "out"};
    Py_buffer v[8];
    int got = 0, ok = 1;
    for (; got < 8; got++) {
        if (get_buffer(o[got], &v[got], got == 7, lens[got], names[got]) < 0) {
            ok = 0;
            break;
        }
    }
    float *work = ok ? PyMem_Malloc(sizeof(float) * 2 * (nr + h)) : NULL;
    if (ok && work == NULL) {
        PyErr_NoMemory();
        ok = 0;
    }
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        periodic_tail(v[0].buf, v[1].buf, h, w, v[2].buf, v[3].buf, v[4].buf, v[5].buf, v[6].buf, work, v[7].buf);
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(work);
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* The band's samples within each strip (theta, width) of a ridge line, as SampleSelector.select in _fit.py
 * takes them: each tier's direction window (wrapping at +-pi/2), off the axes, within the width of the line,
 * away from masked lines, each sample once; rings clipped, groups, and (sort) ordered by group (stable). The
 * line distances in float32 with no fused multiply-add, as numpy computes them. */
__attribute__((optimize("fp-contract=off")))
static Py_ssize_t strip_samples(const double *th, const long long *idx, const float *kx, const float *ky,
                                const long long *ring, const long long *tstart, const double *tlo, Py_ssize_t nt,
                                const double *st, Py_ssize_t ns, const double *ml, Py_ssize_t nm, float ax, float ay,
                                double half_width, float line_min, unsigned char *mark, long long n_med,
                                long long groups, long long *oi, float *ox, float *oy, long long *orng,
                                long long *og)
{
    Py_ssize_t cnt = 0;
    for (Py_ssize_t s_ = 0; s_ < ns; s_++) {
        double t = st[2 * s_], wd = st[2 * s_ + 1];
        float ct = (float)cos(t), sn = (float)sin(t), wf = (float)wd;
        int narrow = wd < half_width;
        Py_ssize_t begin = cnt;
        for (Py_ssize_t q = 0; q < nt; q++) {
            double lo = tlo[q];
            double half = wd < lo ? asin(wd / lo) : 1.5707963267948966;
            double a = t - half, b = t + half, win[6];
            int nw = 0;
            win[nw++] = a, win[nw++] = b;
            if (a < -1.5707963267948966)
                win[nw++] = a + 3.141592653589793, win[nw++] = 1.5707963267948966;
            if (b > 1.5707963267948966)
                win[nw++] = -1.5707963267948966, win[nw++] = b - 3.141592653589793;
            const double *T = th + tstart[q];
            Py_ssize_t len = (Py_ssize_t)(tstart[q + 1] - tstart[q]);
            for (int k = 0; k < nw; k += 2) {
                /* numpy's searchsorted (side left): the first direction >= each end */
                Py_ssize_t lo_i = 0, hi_i = len;
                while (lo_i < hi_i) {
                    Py_ssize_t mid = (lo_i + hi_i) / 2;
                    if (T[mid] < win[k]) lo_i = mid + 1; else hi_i = mid;
                }
                Py_ssize_t i0 = lo_i;
                lo_i = 0, hi_i = len;
                while (lo_i < hi_i) {
                    Py_ssize_t mid = (lo_i + hi_i) / 2;
                    if (T[mid] < win[k + 1]) lo_i = mid + 1; else hi_i = mid;
                }
                for (Py_ssize_t i = tstart[q] + i0; i < tstart[q] + lo_i; i++) {
                    float x = kx[i], y = ky[i];
                    if (!(x > ax) || !(fabsf(y) > ay))
                        continue;
                    if (narrow) {
                        float d = y * ct - x * sn;
                        if (!(fabsf(d) <= wf))
                            continue;
                    }
                    int out = 0;
                    for (Py_ssize_t j = 0; j < nm && !out; j++) {
                        float c2 = (float)cos(ml[j]), s2 = (float)sin(ml[j]);
                        float d = y * c2 - x * s2;
                        out = !(fabsf(d) > line_min);
                    }
                    if (out || mark[idx[i]])
                        continue;
                    oi[cnt] = idx[i];
                    ox[cnt] = x;
                    oy[cnt] = y;
                    long long r = ring[i] < n_med - 1 ? ring[i] : n_med - 1;
                    orng[cnt] = r;
                    og[cnt] = r * groups / n_med;
                    cnt++;
                }
            }
        }
        for (Py_ssize_t i = begin; i < cnt; i++)
            mark[oi[i]] = 1; /* the union of the strips: a later strip skips these */
    }
    for (Py_ssize_t i = 0; i < cnt; i++)
        mark[oi[i]] = 0;
    return cnt;
}

/* select_strips(th, idx, kx, ky, ring, tier_starts, tier_lo, strips, masked, ax, ay, half_width, line_min, mark,
 *               n_med, groups, out_idx, out_kx, out_ky, out_ring, out_group) -> n: see strip_samples */
static PyObject *select_strips(PyObject *self, PyObject *args)
{
    PyObject *o[7], *ostr, *omask, *omark, *out[5];
    float ax, ay, line_min;
    double half_width;
    long long n_med, groups;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOffdfOLLOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &ostr,
                          &omask, &ax, &ay, &half_width, &line_min, &omark, &n_med, &groups, &out[0], &out[1],
                          &out[2], &out[3], &out[4]))
        return NULL;
    if (n_med < 1 || groups < 1) {
        PyErr_SetString(PyExc_ValueError, "n_med and groups must be positive");
        return NULL;
    }
    PyObject *strips = PySequence_Fast(ostr, "strips must be a sequence of (theta, width)");
    PyObject *masked = strips ? PySequence_Fast(omask, "masked must be a sequence of directions") : NULL;
    if (masked == NULL) {
        Py_XDECREF(strips);
        return NULL;
    }
    Py_ssize_t ns = PySequence_Fast_GET_SIZE(strips), nm = PySequence_Fast_GET_SIZE(masked);
    double *vals = PyMem_Malloc(sizeof(double) * (2 * ns + nm + 1));
    int ok = vals != NULL;
    if (!ok)
        PyErr_NoMemory();
    for (Py_ssize_t j = 0; ok && j < ns; j++)
        ok = PyArg_ParseTuple(PySequence_Fast_GET_ITEM(strips, j), "dd", &vals[2 * j], &vals[2 * j + 1]);
    for (Py_ssize_t j = 0; ok && j < nm; j++) {
        vals[2 * ns + j] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(masked, j));
        ok = !PyErr_Occurred();
    }
    Py_buffer v[13];
    const char types[13] = {'d', 'q', 'f', 'f', 'q', 'q', 'd', 'B', 'q', 'f', 'f', 'q', 'q'};
    const char *names[13] = {"th", "idx", "kx", "ky", "ring", "tier_starts", "tier_lo", "mark", "out_idx", "out_kx",
                             "out_ky", "out_ring", "out_group"};
    PyObject *objs[13] = {o[0], o[1], o[2], o[3], o[4], o[5], o[6], omark, out[0], out[1], out[2], out[3], out[4]};
    int got = 0;
    Py_ssize_t n = -1, nt = 0;
    for (; ok && got < 13; got++) {
        Py_ssize_t want = (got <= 4 || got >= 8) ? n : -1;
        if (mm_get_typed(objs[got], &v[got], got >= 7, want, names[got], types[got]) < 0) {
            ok = 0;
            break;
        }
        if (got == 0)
            n = v[0].len / 8;
        if (got == 5)
            nt = v[5].len / 8 - 1;
        if (got == 6 && (nt < 0 || v[6].len / 8 != nt)) {
            PyErr_SetString(PyExc_ValueError, "tier_starts needs one entry more than tier_lo");
            got++;
            ok = 0;
            break;
        }
    }
    Py_ssize_t cnt = 0;
    if (ok) {
        const long long *ts = v[5].buf;
        if (ts[0] < 0 || ts[nt] > n) {
            PyErr_SetString(PyExc_ValueError, "tier_starts out of range");
            ok = 0;
        }
        const long long *ix = v[1].buf;
        Py_ssize_t marks = v[7].len;
        for (Py_ssize_t i = 0; ok && i < n; i++)
            if (ix[i] < 0 || ix[i] >= marks) {
                PyErr_SetString(PyExc_ValueError, "a sample index lies outside mark");
                ok = 0;
            }
    }
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        cnt = strip_samples(v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf, v[6].buf, nt, vals, ns,
                            vals + 2 * ns, nm, ax, ay, half_width, line_min, v[7].buf, n_med, groups, v[8].buf,
                            v[9].buf, v[10].buf, v[11].buf, v[12].buf);
        Py_END_ALLOW_THREADS
    }
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    PyMem_Free(vals);
    Py_DECREF(strips);
    Py_DECREF(masked);
    if (!ok)
        return NULL;
    return PyLong_FromSsize_t(cnt);
}

/* The Fisher information and score of the fit with every group's level and background profiled out
 * (_scoring in _model.py), in float64: with J = dG * b (k rows), A = sum w J J^T, gt = sum J r and, per
 * group, Bb = sum w J G, Bc = sum w J, dgg = sum w G^2, dg = sum w G, d1 = sum w, gb = sum r G,
 * gc = sum r, the Schur complement S = A - sum_g (Pb Bb^T + Pc Bc^T) and g = gt - sum_g (Pb gb + Pc gc),
 * where (Pb, Pc) are the rows of B D^-1 (0 for a group whose 2 x 2 block is singular). out: S (k x k),
 * then g (k). */
MMBVEL_CLONES
void mm_fisher_info(const float *restrict dG, int k, Py_ssize_t n, const float *restrict G,
                        const float *restrict b, const float *restrict w, const float *restrict r,
                        const long long *restrict starts, Py_ssize_t n_groups, double *restrict out)
{
    double S[64] = {0}, g[8] = {0};
    for (Py_ssize_t q = 0; q < n_groups; q++) {
        Py_ssize_t lo = (Py_ssize_t)starts[q], hi = q + 1 < n_groups ? (Py_ssize_t)starts[q + 1] : n;
        double dgg = 0, dg = 0, d1 = 0, gb = 0, gc = 0;
        double bb[8] = {0}, bc[8] = {0};
        if (k == 3) {
            /* (U, V, H): the same sums with the rows unrolled, vectorised over the samples */
            const float *g0 = dG, *g1 = dG + n, *g2 = dG + 2 * n;
            double s00 = 0, s01 = 0, s02 = 0, s11 = 0, s12 = 0, s22 = 0, b0 = 0, b1 = 0, b2 = 0;
            double c0 = 0, c1 = 0, c2 = 0, t0 = 0, t1 = 0, t2 = 0;
#pragma omp simd reduction(+ : s00, s01, s02, s11, s12, s22, b0, b1, b2, c0, c1, c2, t0, t1, t2, dgg, dg, d1, gb, gc)
            for (Py_ssize_t i = lo; i < hi; i++) {
                double wi = w[i], gi = G[i], ri = r[i], bi = b[i];
                double J0 = (double)g0[i] * bi, J1 = (double)g1[i] * bi, J2 = (double)g2[i] * bi;
                double w0 = wi * J0, w1 = wi * J1, w2 = wi * J2;
                s00 += w0 * J0;
                s01 += w0 * J1;
                s02 += w0 * J2;
                s11 += w1 * J1;
                s12 += w1 * J2;
                s22 += w2 * J2;
                b0 += w0 * gi;
                b1 += w1 * gi;
                b2 += w2 * gi;
                c0 += w0;
                c1 += w1;
                c2 += w2;
                t0 += J0 * ri;
                t1 += J1 * ri;
                t2 += J2 * ri;
                dgg += wi * gi * gi;
                dg += wi * gi;
                d1 += wi;
                gb += ri * gi;
                gc += ri;
            }
            S[0] += s00, S[1] += s01, S[2] += s02, S[4] += s11, S[5] += s12, S[8] += s22;
            bb[0] = b0, bb[1] = b1, bb[2] = b2, bc[0] = c0, bc[1] = c1, bc[2] = c2;
            g[0] += t0, g[1] += t1, g[2] += t2;
        } else
        for (Py_ssize_t i = lo; i < hi; i++) {
            double wi = w[i], gi = G[i], ri = r[i], bi = b[i];
            double J[8];
            for (int a = 0; a < k; a++)
                J[a] = (double)dG[a * n + i] * bi;
            for (int a = 0; a < k; a++) {
                double wJ = wi * J[a];
                for (int c = a; c < k; c++)
                    S[a * k + c] += wJ * J[c];
                bb[a] += wJ * gi;
                bc[a] += wJ;
                g[a] += J[a] * ri;
            }
            dgg += wi * gi * gi;
            dg += wi * gi;
            d1 += wi;
            gb += ri * gi;
            gc += ri;
        }
        double det = dgg * d1 - dg * dg, lim = dgg * d1;
        if (!(det > 1e-9 * (lim > 1e-300 ? lim : 1e-300)))
            continue; /* G flat within the group: its levels hold no information on (U, V, H) */
        double inv = 1.0 / det;
        for (int a = 0; a < k; a++) {
            double pb = bb[a] * (d1 * inv) - bc[a] * (dg * inv);
            double pc = bc[a] * (dgg * inv) - bb[a] * (dg * inv);
            for (int c = a; c < k; c++)
                S[a * k + c] -= pb * bb[c] + pc * bc[c];
            g[a] -= pb * gb + pc * gc;
        }
    }
    for (int a = 0; a < k; a++) {
        for (int c = a; c < k; c++)
            out[a * k + c] = out[c * k + a] = S[a * k + c];
        out[k * k + a] = g[a];
    }
}

/* fisher(dG, k, G, b, w, r, starts, out): S (k x k) and g (k) of fisher_info into the float64 buffer out */
static PyObject *fisher(PyObject *self, PyObject *args)
{
    PyObject *odG, *oG, *ob, *ow, *or_, *ost, *oout;
    int k;
    if (!PyArg_ParseTuple(args, "OiOOOOOO", &odG, &k, &oG, &ob, &ow, &or_, &ost, &oout))
        return NULL;
    if (k < 1 || k > 8) {
        PyErr_SetString(PyExc_ValueError, "the gradient must have 1 to 8 rows");
        return NULL;
    }
    Py_buffer v[5], bst, bout;
    PyObject *objs[5] = {oG, ob, ow, or_, odG};
    const char *names[5] = {"G", "b", "w", "r", "dG"};
    Py_ssize_t n = -1;
    int got = 0, ok = 1;
    for (; got < 5; got++) {
        if (get_buffer(objs[got], &v[got], 0, got == 4 ? k * n : n, names[got]) < 0) {
            ok = 0;
            break;
        }
        if (got == 0)
            n = v[0].len / 4;
    }
    int have_st = 0, have_out = 0;
    if (ok) {
        if (mm_get_typed(ost, &bst, 0, -1, "starts (int64)", 'q') == 0)
            have_st = 1;
        else
            ok = 0;
    }
    Py_ssize_t n_groups = have_st ? bst.len / 8 : 0;
    if (ok && PyObject_GetBuffer(oout, &bout, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
        have_out = 1;
        if (bout.itemsize != 8 || bout.format == NULL || strcmp(bout.format, "d") != 0 || bout.len != 8 * (k * k + k)) {
            PyErr_SetString(PyExc_ValueError, "out must be a contiguous float64 array of k^2 + k values");
            ok = 0;
        }
    } else {
        ok = 0;
    }
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        mm_fisher_info(v[4].buf, k, n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, bst.buf, n_groups, bout.buf);
        Py_END_ALLOW_THREADS
    }
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    if (have_st)
        PyBuffer_Release(&bst);
    if (have_out)
        PyBuffer_Release(&bout);
    if (!ok)
        return NULL;
    Py_RETURN_NONE;
}

/* The groups' levels by weighted least squares, the model M = b G + c, the clipped samples and Whittle's
 * negative log-likelihood (the tail of _Problem.evaluate in _model.py), in float64 sums. pc starts as
 * min(p, clip M_prev) (p where clip is 0 or there is no M_prev) and ends as min(p, clip M) with clip. */
double mm_levels(const float *restrict G, const float *restrict p, const float *restrict w,
                     const float *restrict Mprev, float clip, const long long *restrict starts, Py_ssize_t n_groups,
                     Py_ssize_t n, float *restrict bo, float *restrict Mo, float *restrict pco, int with_nll)
{
    double nll = 0.0;
    for (Py_ssize_t q = 0; q < n_groups; q++) {
        Py_ssize_t lo = (Py_ssize_t)starts[q], hi = q + 1 < n_groups ? (Py_ssize_t)starts[q + 1] : n;
        double sw = 0, sg = 0, sgg = 0, sp = 0, sgp = 0;
        for (Py_ssize_t i = lo; i < hi; i++) {
            float pc = p[i];
            if (clip > 0.0f && Mprev != NULL && clip * Mprev[i] < pc)
                pc = clip * Mprev[i];
            pco[i] = pc;
            double wi = w[i], gi = G[i];
            sw += wi;
            sg += wi * gi;
            sgg += wi * gi * gi;
            sp += wi * pc;
            sgp += wi * pc * gi;
        }
        double det = sgg * sw - sg * sg, bl, cl;
        if (det > 1e-9 * sgg * sw) {
            bl = (sgp * sw - sg * sp) / det;
            cl = (sgg * sp - sg * sgp) / det;
        } else { /* G flat within the group: its mean alone */
            bl = 0.0;
            cl = sp / (sw > 1e-300 ? sw : 1e-300);
        }
        float bf = (float)(bl > 1e-6 ? bl : 1e-6), cf = (float)(cl > 1e-3 ? cl : 1e-3);
        for (Py_ssize_t i = lo; i < hi; i++) {
            float M = bf * G[i] + cf;
            bo[i] = bf;
            Mo[i] = M;
            if (clip > 0.0f)
                pco[i] = p[i] < clip * M ? p[i] : clip * M;
            if (with_nll)
                nll += log((double)M) + (double)pco[i] / (double)M;
        }
    }
    return with_nll ? nll : NAN;
}

/* levels(G, p, w, M_prev or None, clip, starts, b, M, pc, with_nll) -> nll: see levels() */
static PyObject *py_levels(PyObject *self, PyObject *args)
{
    PyObject *o[3], *oMp, *ost, *ob, *oM, *opc;
    float clip;
    int with_nll;
    if (!PyArg_ParseTuple(args, "OOOOfOOOOp", &o[0], &o[1], &o[2], &oMp, &clip, &ost, &ob, &oM, &opc, &with_nll))
        return NULL;
    Py_buffer v[7], bst;
    const char *names[7] = {"G", "p", "w", "b", "M", "pc", "M_prev"};
    PyObject *objs[7] = {o[0], o[1], o[2], ob, oM, opc, oMp};
    int nbuf = oMp == Py_None ? 6 : 7;
    Py_ssize_t n = -1;
    int got = 0, ok = 1, have_st = 0;
    for (; got < nbuf; got++) {
        if (get_buffer(objs[got], &v[got], got >= 3 && got <= 5, n, names[got]) < 0) {
            ok = 0;
            break;
        }
        if (got == 0)
            n = v[0].len / 4;
    }
    if (ok) {
        if (mm_get_typed(ost, &bst, 0, -1, "starts (int64)", 'q') == 0)
            have_st = 1;
        else
            ok = 0;
    }
    double nll = NAN;
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        nll = mm_levels(v[0].buf, v[1].buf, v[2].buf, nbuf == 7 ? v[6].buf : NULL, clip, bst.buf, bst.len / 8, n,
                     v[3].buf, v[4].buf, v[5].buf, with_nll);
        Py_END_ALLOW_THREADS
    }
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    if (have_st)
        PyBuffer_Release(&bst);
    if (!ok)
        return NULL;
    return PyFloat_FromDouble(nll);
}

/* edge_sums(x, h, w, cols, rows): cols[j] = sum_i |x[i][j+1] - x[i][j]| (w - 1), rows[i] = sum_j |x[i+1][j] - x[i][j]|
   (h - 1), in float64, of the float32 frame x (h x w): the neighbour differences the JPEG block check averages */
static PyObject *edge_sums(PyObject *self, PyObject *args)
{
    PyObject *ox, *oc, *orow;
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "OnnOO", &ox, &h, &w, &oc, &orow))
        return NULL;
    if (h < 2 || w < 2) {
        PyErr_SetString(PyExc_ValueError, "edge_sums needs a frame of at least 2 x 2");
        return NULL;
    }
    Py_buffer bx, bc, br;
    if (mm_get_typed(ox, &bx, 0, h * w, "x (float32, h x w)", 'f') < 0)
        return NULL;
    if (mm_get_typed(oc, &bc, 1, w - 1, "cols (float64, w - 1)", 'd') < 0) {
        PyBuffer_Release(&bx);
        return NULL;
    }
    if (mm_get_typed(orow, &br, 1, h - 1, "rows (float64, h - 1)", 'd') < 0) {
        PyBuffer_Release(&bx);
        PyBuffer_Release(&bc);
        return NULL;
    }
    const float *x = bx.buf;
    double *cols = bc.buf, *rows = br.buf;
    Py_BEGIN_ALLOW_THREADS
    memset(cols, 0, sizeof(double) * (size_t)(w - 1));
    for (Py_ssize_t i = 0; i < h; i++) {
        const float *r = x + i * w;
        for (Py_ssize_t j = 0; j < w - 1; j++)
            cols[j] += fabs((double)r[j + 1] - (double)r[j]);
        if (i + 1 < h) {
            const float *n = r + w;
            double acc = 0.0;
            for (Py_ssize_t j = 0; j < w; j++)
                acc += fabs((double)n[j] - (double)r[j]);
            rows[i] = acc;
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bx);
    PyBuffer_Release(&bc);
    PyBuffer_Release(&br);
    Py_RETURN_NONE;
}

/* sum |x * N| over the interior of the 8-bit frame x (h x w): N the second difference along x, then along y */
MMBVEL_CLONES
static long long laplacian_l1(const unsigned char *restrict x, Py_ssize_t h, Py_ssize_t w)
{
    long long total = 0;
    for (Py_ssize_t i = 1; i < h - 1; i++) {
        const unsigned char *a = x + (i - 1) * w, *b = a + w, *c = b + w;
        int row = 0; /* at most 2040 (w - 2) a row */
        for (Py_ssize_t j = 1; j < w - 1; j++) {
            int v = (a[j - 1] - 2 * a[j] + a[j + 1]) - 2 * (b[j - 1] - 2 * b[j] + b[j + 1]) +
                    (c[j - 1] - 2 * c[j] + c[j + 1]);
            row += abs(v);
        }
        total += row;
    }
    return total;
}

/* the central differences |x[i][j + 2] - x[i][j]| > t on every step-th row, and |x[i + 2][j] - x[i][j]| > t on every
   step-th column (t in 0 .. 254) */
MMBVEL_CLONES
static void sharp_counts(const unsigned char *restrict x, Py_ssize_t h, Py_ssize_t w, Py_ssize_t step, int t,
                         long long *nx, long long *ny)
{
    long long cx = 0, cy = 0;
    for (Py_ssize_t i = 0; i < h; i += step) {
        const unsigned char *r = x + i * w;
        int n = 0;
        for (Py_ssize_t j = 0; j < w - 2; j++)
            n += abs(r[j + 2] - r[j]) > t;
        cx += n;
    }
    for (Py_ssize_t i = 0; i < h - 2; i++) {
        const unsigned char *r = x + i * w, *d = r + 2 * w;
        int n = 0;
        for (Py_ssize_t j = 0; j < w; j += step)
            n += abs(d[j] - r[j]) > t;
        cy += n;
    }
    *nx = cx;
    *ny = cy;
}

/* frame_checks(x, h, w, sigmas, step[, sample]) -> (total, nx, ny) or None: the checks of an 8-bit grey frame
   (h x w, h, w >= 3) that need no other frame, in one call (tracking._faults.inspect_frame: noise_sigma and
   OcclusionCheck, the same integers): total = sum |x * N| over the interior (N the 3 x 3 difference of
   Laplacians); sigma = sqrt(pi / 2) total /
   (6 (w - 2) (h - 2)); a difference is sharp when it exceeds t = floor(float32(2 sigmas max(sigma, 1/2))); nx is
   step times the count of sharp central differences along x on every step-th row, ny down every step-th column.
   None when t is not finite (the caller's own path decides). With sample (uint8, ceil(h / 2) x ceil(w / 2)), the
   frame's every other row and column are copied into it too. */
static PyObject *frame_checks(PyObject *self, PyObject *args)
{
    PyObject *ox, *osample = Py_None;
    Py_ssize_t h, w, step;
    double sigmas;
    if (!PyArg_ParseTuple(args, "Onndn|O", &ox, &h, &w, &sigmas, &step, &osample))
        return NULL;
    if (h < 3 || w < 3 || step < 1) {
        PyErr_SetString(PyExc_ValueError, "frame_checks needs a frame of at least 3 x 3 and a step >= 1");
        return NULL;
    }
    Py_buffer bx, bs;
    int sampled = osample != Py_None;
    Py_ssize_t sh = (h + 1) / 2, sw = (w + 1) / 2;
    if (mm_get_typed(ox, &bx, 0, h * w, "x (uint8, h x w)", 'B') < 0)
        return NULL;
    if (sampled && mm_get_typed(osample, &bs, 1, sh * sw, "sample (uint8, ceil(h / 2) x ceil(w / 2))", 'B') < 0) {
        PyBuffer_Release(&bx);
        return NULL;
    }
    const unsigned char *x = bx.buf;
    long long total, nx = 0, ny = 0;
    int finite = 1;
    Py_BEGIN_ALLOW_THREADS
    if (sampled) { /* every other row and column, for the next frame's repeat check */
        unsigned char *out = bs.buf;
        for (Py_ssize_t i = 0; i < sh; i++)
            for (Py_ssize_t j = 0; j < sw; j++)
                out[i * sw + j] = x[2 * i * w + 2 * j];
    }
    total = laplacian_l1(x, h, w);
    /* as noise_sigma and OcclusionCheck compute them, in the same order */
    double sigma = sqrt(3.14159265358979311600 / 2.0) * (double)total / (6.0 * (double)(w - 2) * (double)(h - 2));
    double threshold = sigmas * (sigma >= 0.5 ? sigma : 0.5);
    float t2 = (float)(2.0 * threshold);
    if (!isfinite(t2)) {
        finite = 0;
    } else {
        double t = floor((double)t2);
        if (t < 0) {
            nx = ((h + step - 1) / step) * (w - 2);
            ny = ((w + step - 1) / step) * (h - 2);
        } else if (t < 255) {
            sharp_counts(x, h, w, step, (int)t, &nx, &ny);
        }
        nx *= step;
        ny *= step;
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&bx);
    if (sampled)
        PyBuffer_Release(&bs);
    if (!finite)
        Py_RETURN_NONE;
    return Py_BuildValue("LLL", total, nx, ny);
}

static PyMethodDef methods[] = {
    {"lane_fits", lane_fits, METH_VARARGS,
     "lane_fits(m, n, wx, wy, peak, theta, keep, beta_prev, out)\n\n"
     "The paper's line fit in each of m windows over its kept points (see _windowed.line_fits): out[j] = "
     "(gamma, var, count, median peak, energy); beta_prev NaN for unit weights."},
    {"ridge_lanes", ridge_lanes, METH_VARARGS,
     "ridge_lanes(white, m, n, theta0, k_max, log_span, log_bins, rho, dtheta, margin_bits, wx, wy, peak,\n"
     "            theta, keep)\n\n"
     "Every ring's refined peak in every window (see _spectrum.ridge_lanes) into the m x n_rho outputs."},
    {"packed_power", packed_power, METH_VARARGS,
     "packed_power(h, w, buf, out)\n\n"
     "|rfft2|^2 from cv2.dft's packed output buf (H x W float32) into out (H x (W/2 + 1) float32)."},
    {"select_strips", select_strips, METH_VARARGS,
     "select_strips(th, idx, kx, ky, ring, tier_starts, tier_lo, strips, masked, ax, ay, half_width, line_min,\n"
     "              mark, n_med, groups, out_idx, out_kx, out_ky, out_ring, out_group) -> n\n\n"
     "The band's samples near the strips' ridge lines, as _fit.SampleSelector.select takes them, into the\n"
     "out arrays (the first n); the band's tiers concatenated, each sorted by direction."},
    {"periodic", periodic, METH_VARARGS,
     "periodic(h, w, x, buf, a, b, dft_rows, dft_cols, inv_lap, out)\n\n"
     "The periodic component's power spectrum from cv2.dft's packed output buf of the frame x (see\n"
     "_periodic._packed_periodic_power), into out; the complex tables as float32 (re, im) pairs."},
    {"pieces_power", pieces_power, METH_VARARGS,
     "pieces_power(kx, ky, offsets, U, V, H, f, s, G, dG)\n\n"
     "The piecewise-linear stroke's |K|^2 (pieces f, s of _model.stroke_pieces) averaged over the cubature\n"
     "points, into G; with dG (float32, 3 x n) not None, its gradient in (U, V, H)."},
    {"levels", py_levels, METH_VARARGS,
     "levels(G, p, w, M_prev, clip, starts, b, M, pc, with_nll) -> nll\n\n"
     "The groups' levels b and backgrounds by weighted least squares, M = b G + c, the clipped samples pc\n"
     "and Whittle's negative log-likelihood (nan without with_nll); b, M, pc (float32) are filled."},
    {"fisher", fisher, METH_VARARGS,
     "fisher(dG, k, G, b, w, r, starts, out)\n\n"
     "The fit's Fisher information S (k x k) and score g (k), the groups' levels profiled out (see\n"
     "_model._scoring), into out (float64, k^2 + k)."},
    {"v_power", v_power, METH_VARARGS,
     "v_power(kx, ky, offsets, U, V, H, G, dG)\n\n"
     "The ideal V's |K|^2 averaged over the cubature points ``offsets`` ((dx, dy) pairs, cycles/px) at the\n"
     "float32 samples (kx, ky), into G; with dG (float32, 3 x n) not None, its gradient in (U, V, H)."},
    {"fit_steps", mm_fit_steps, METH_VARARGS, MM_FIT_STEPS_DOC},
    {"profiled_score", mm_profiled_score, METH_VARARGS, MM_PROFILED_SCORE_DOC},
    {"group_samples", mm_group_samples, METH_VARARGS, MM_GROUP_SAMPLES_DOC},
    {"frame_checks", frame_checks, METH_VARARGS,
     "frame_checks(x, h, w, sigmas, step[, sample]) -> (total, nx, ny) or None\n\n"
     "An 8-bit frame's noise sum (tracking._faults.noise_sigma) and its sharp-edge counts at the threshold\n"
     "that noise gives (OcclusionCheck), in one pass each; None when the threshold is not finite. With\n"
     "sample, the frame's every other row and column copied into it (the repeat check's)."},
    {"edge_sums", edge_sums, METH_VARARGS,
     "edge_sums(x, h, w, cols, rows)\n\n"
     "The sums of |neighbour differences| of the float32 frame x (h x w) down each column pair (cols, w - 1)\n"
     "and along each row pair (rows, h - 1), float64: what _spectrum.blockiness averages by block phase."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ckernel", "The fit's inner loop compiled.", -1, methods,
                                     NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ckernel(void) { return PyModule_Create(&module); }
