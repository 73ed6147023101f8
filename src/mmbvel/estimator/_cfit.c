/* The Fisher-scoring loop of mmbvel.estimator._model.fit_psf_power in one compiled call.
 *
 * _model.py holds the reference: _Problem.with_best_h (the half-stroke candidates, levels unweighted),
 * _scoring_steps (model power, levels, weights, the profiled Fisher information, the step cut to the trust
 * region, the convergence and settle tests) and _no_ridge_nll. This file does the same operations in the
 * same order, the power, levels and information by the kernel's own functions (_ckernel.c), so a frame's
 * fit differs from the numpy-driven loop only where a sum's order differs: the 3 x 3 step (numpy's matrix
 * product) and the norms (Python's math.hypot), in the last bits.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_ckernel.h"

/* Python's max(a, b): a unless b > a (a NaN first stays) */
static inline double py_max(double a, double b) { return b > a ? b : a; }

/* _model._inv3: the inverse of a symmetric 3 x 3 matrix by its adjugate; 0 when singular */
static int inv3(const double *S, double *Si)
{
    double a = S[0], b = S[1], c = S[2], d = S[4], e = S[5], f = S[8];
    double A = d * f - e * e, B = c * e - b * f, C = b * e - c * d;
    double det = a * A + b * B + c * C;
    if (!(det > 1e-12 * fabs(a * d * f)) || !isfinite(det))
        return 0;
    double D = a * f - c * c, E = b * c - a * e, F = a * d - b * b;
    double adj[9] = {A, B, C, B, D, E, C, E, F};
    for (int i = 0; i < 9; i++)
        Si[i] = adj[i] / det;
    return 1;
}

/* _model._shape_step: a step in (U, V, H) measured in the V's shape (U / H, V / H) over its sigmas */
static double shape_step(const double *t, const double *d, const double *cov)
{
    double ru = t[0] / t[2], rv = t[1] / t[2];
    double su2 = cov[0] - 2.0 * ru * cov[2] + ru * ru * cov[8];
    double sv2 = cov[4] - 2.0 * rv * cov[5] + rv * rv * cov[8];
    double zu = fabs(d[0] - ru * d[2]) / sqrt(py_max(su2, 1e-300));
    double zv = fabs(d[1] - rv * d[2]) / sqrt(py_max(sv2, 1e-300));
    return py_max(zu, zv);
}

/* _model._fisher_step with _trust_scale: theta moved in place; returns whether the step counts as converged */
static int fisher_step(double *t, const double *Si, const double *g, int shape, double *step_z, double *shape_z)
{
    double s[3];
    for (int i = 0; i < 3; i++)
        s[i] = Si[3 * i] * g[0] + Si[3 * i + 1] * g[1] + Si[3 * i + 2] * g[2];
    double scale = 1.0;
    if (fabs(s[2]) > 0.4 * t[2])
        scale = 0.4 * t[2] / fabs(s[2]);
    double lim = 0.2 * sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
    double hs = hypot(s[0], s[1]);
    if (hs > lim && lim / hs < scale)
        scale = lim / hs;
    double d[3] = {scale * s[0], scale * s[1], scale * s[2]};
    *shape_z = shape ? shape_step(t, d, Si) : INFINITY;
    double n0 = t[0] + d[0], n1 = t[1] + d[1], n2 = t[2] + d[2];
    if (1.0 > n2)
        n2 = 1.0;
    double z = fabs(d[0]) / sqrt(py_max(Si[0], 1e-300));
    z = py_max(z, fabs(d[1]) / sqrt(py_max(Si[4], 1e-300)));
    z = py_max(z, fabs(d[2]) / sqrt(py_max(Si[8], 1e-300)));
    *step_z = z;
    t[0] = n0, t[1] = n1, t[2] = n2;
    return scale == 1.0 && fabs(s[2]) < 1e-2 * n2 && hypot(s[0], s[1]) < 1e-3 * n2;
}

typedef struct {
    const float *kx, *ky, *p, *ox, *oy;
    const long long *starts;
    const double *f, *s; /* the stroke's pieces, or NULL: the ideal V */
    Py_ssize_t n, m, n_groups, np_;
    float clip;
    float *coef, *G, *dG, *b, *M, *Mprev, *pc, *w, *r;
} Problem;

/* _Problem.evaluate: the model at theta (with its gradient when jac), the levels, M and the clipped samples */
static double evaluate(Problem *q, const double *t, const float *Mprev, int jac, int with_nll)
{
    if (q->f == NULL)
        mm_v_power(q->kx, q->ky, q->n, q->ox, q->oy, q->m, t[0], t[1], t[2], q->G, jac ? q->dG : NULL);
    else {
        mm_pieces_coefs(q->f, q->s, q->np_, t[0], t[1], t[2], q->coef);
        mm_pieces_power(q->kx, q->ky, q->n, q->ox, q->oy, q->m, q->coef, q->np_, q->G, jac ? q->dG : NULL);
    }
    return mm_levels(q->G, q->p, q->w, Mprev, q->clip, q->starts, q->n_groups, q->n, q->b, q->M, q->pc, with_nll);
}

/* _no_ridge_nll: Whittle's nll of one level per group, of the clipped samples */
static double no_ridge_nll(const Problem *q)
{
    double dot = 0.0, tail = 0.0;
    for (Py_ssize_t k = 0; k < q->n_groups; k++) {
        Py_ssize_t lo = (Py_ssize_t)q->starts[k], hi = k + 1 < q->n_groups ? (Py_ssize_t)q->starts[k + 1] : q->n;
        double sp = 0.0;
        for (Py_ssize_t i = lo; i < hi; i++)
            sp += (double)q->pc[i];
        double size = (double)(hi - lo), c0 = sp / size;
        if (!isnan(c0) && !(c0 >= 1e-3))
            c0 = 1e-3;
        dot += size * log(c0);
        tail += sp / c0;
    }
    return dot + tail;
}

typedef struct {
    double theta[3], nll, S[12], Si[9], step_z, shape_z;
    int converged, have_Si;
} Outcome;

/* with_best_h, then _scoring_steps */
static void run(Problem *q, const double *theta0, const double *hc, Py_ssize_t n_h, int iterations, double settle,
                int settle_shape, Outcome *o)
{
    double t[3] = {theta0[0], theta0[1], theta0[2]};
    for (Py_ssize_t i = 0; i < q->n; i++)
        q->w[i] = 1.0f;
    if (hc != NULL && n_h > 0) {
        double ru = t[0] / t[2], rv = t[1] / t[2], best_nll = 0.0;
        Py_ssize_t best = 0;
        for (Py_ssize_t i = 0; i < n_h; i++) {
            double th[3] = {ru * hc[i], rv * hc[i], hc[i]};
            double nll = evaluate(q, th, NULL, 0, 1);
            if (i == 0 || nll < best_nll) /* the first on ties (and when the likelihood is undefined) */
                best = i, best_nll = nll;
        }
        t[0] = ru * hc[best], t[1] = rv * hc[best], t[2] = hc[best];
    }
    int settling = !isnan(settle);
    int n_eval = iterations > 1 ? iterations : 1;
    const float *Mprev = NULL;
    o->converged = 0, o->have_Si = 0;
    o->step_z = o->shape_z = INFINITY;
    o->nll = NAN;
    for (int it = 0; it < n_eval; it++) {
        o->nll = evaluate(q, t, Mprev, 1, settling || it == n_eval - 1);
        /* the next evaluation clips at this model: keep it, and write the next one into the other buffer */
        float *M = q->M;
        for (Py_ssize_t i = 0; i < q->n; i++) {
            float wi = 1.0f / (M[i] * M[i]);
            q->w[i] = wi;
            q->r[i] = (q->pc[i] - M[i]) * wi;
        }
        mm_fisher_info(q->dG, 3, q->n, q->G, q->b, q->w, q->r, q->starts, q->n_groups, o->S);
        q->M = q->Mprev;
        q->Mprev = M;
        Mprev = M;
        if (iterations == 0)
            break;
        o->have_Si = inv3(o->S, o->Si);
        if (!o->have_Si)
            break;
        double z;
        o->converged = fisher_step(t, o->Si, o->S + 9, settle_shape, &o->step_z, &z);
        if (settle_shape)
            o->shape_z = z;
        if (settling && (settle_shape ? o->shape_z : o->step_z) < settle)
            break;
    }
    memcpy(o->theta, t, sizeof t); /* (q->pc holds the last evaluation's clipped samples) */
}

static PyObject *tuple9(const double *a)
{
    return Py_BuildValue("(ddddddddd)", a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8]);
}

/* The buffers of objs[0..count): entries from `optional` on may be None (slot -1); objs[1] and objs[2] as long as
 * objs[0] (the samples'), objs[j] with same[j] >= 0 as long as objs[same[j]] (a stroke's s as its f). The views
 * go to v[0..*nbuf), slot[j] the view of objs[j]; on an error those got are released and 0 is returned. */
static int gather(PyObject **objs, int count, int optional, const char *types, const char **names, const int *same,
                  Py_buffer *v, int *slot, int *nbuf, Py_ssize_t *n)
{
    *nbuf = 0;
    *n = -1;
    for (int j = 0; j < count; j++) {
        slot[j] = -1;
        if (objs[j] == Py_None && j >= optional)
            continue;
        Py_ssize_t want = j == 1 || j == 2 ? *n : (same[j] >= 0 ? v[slot[same[j]]].len / 8 : -1);
        if (mm_get_typed(objs[j], &v[*nbuf], 0, want, names[j], types[j]) < 0) {
            for (int k = 0; k < *nbuf; k++)
                PyBuffer_Release(&v[k]);
            return 0;
        }
        slot[j] = (*nbuf)++;
        if (j == 0)
            *n = v[0].len / 4;
    }
    return 1;
}

PyObject *mm_fit_steps(PyObject *self, PyObject *args)
{
    PyObject *okx, *oky, *ooff, *op, *ost, *of, *os, *ohc;
    double U, V, H, settle, clip;
    int iterations, settle_shape;
    if (!PyArg_ParseTuple(args, "OOOOOOOdddidpdO", &okx, &oky, &ooff, &op, &ost, &of, &os, &U, &V, &H, &iterations,
                          &settle, &settle_shape, &clip, &ohc))
        return NULL;
    Py_buffer v[8];
    int got = 0;
    Py_ssize_t n = -1;
    int pieces = of != Py_None;
    if (pieces != (os != Py_None)) {
        PyErr_SetString(PyExc_ValueError, "f and s must both be given, or both None");
        return NULL;
    }
    PyObject *objs[8] = {okx, oky, op, ooff, ost, ohc, of, os};
    const char *names[8] = {"kx (float32)", "ky (float32)", "p (float32)", "offsets (float64, m x 2)",
                            "starts (int64)", "h_candidates (float64)", "f (float64)", "s (float64)"};
    const char types[8] = {'f', 'f', 'f', 'd', 'q', 'd', 'd', 'd'};
    const int same[8] = {-1, -1, -1, -1, -1, -1, -1, 6}; /* s as long as f */
    int slot[8];
    if (!gather(objs, 8, 5, types, names, same, v, slot, &got, &n))
        return NULL;
    int ok = 1;
    Problem q;
    memset(&q, 0, sizeof q);
    Py_ssize_t m = v[slot[3]].len / 16, n_h = slot[5] >= 0 ? v[slot[5]].len / 8 : 0;
    q.n_groups = v[slot[4]].len / 8;
    q.np_ = pieces ? v[slot[6]].len / 8 : 0;
    if (m < 1 || v[slot[3]].len != 16 * m || n < 1 || q.n_groups < 1 || (pieces && q.np_ < 1)) {
        PyErr_SetString(PyExc_ValueError, "fit_steps needs samples, at least one group and one (dx, dy) "
                                          "offset, and with a stroke at least one piece");
        ok = 0;
    }
    float *work = NULL;
    if (ok) {
        /* G, dG (3 n), b, two M, pc, w, r; the offsets as float32; the pieces' coefficients */
        work = PyMem_Malloc(sizeof(float) * (10 * n + 2 * m + 9 * q.np_ + 1));
        if (work == NULL) {
            PyErr_NoMemory();
            ok = 0;
        }
    }
    PyObject *res = NULL;
    if (ok) {
        q.kx = v[slot[0]].buf, q.ky = v[slot[1]].buf, q.p = v[slot[2]].buf, q.starts = v[slot[4]].buf;
        q.f = pieces ? v[slot[6]].buf : NULL, q.s = pieces ? v[slot[7]].buf : NULL;
        q.n = n, q.m = m, q.clip = (float)clip;
        q.G = work, q.dG = work + n, q.b = work + 4 * n, q.M = work + 5 * n, q.Mprev = work + 6 * n;
        q.pc = work + 7 * n, q.w = work + 8 * n, q.r = work + 9 * n;
        float *ox = work + 10 * n, *oy = ox + m;
        const double *off = v[slot[3]].buf;
        for (Py_ssize_t j = 0; j < m; j++)
            ox[j] = (float)off[2 * j], oy[j] = (float)off[2 * j + 1];
        q.ox = ox, q.oy = oy, q.coef = oy + m;
        const double *hc = slot[5] >= 0 ? v[slot[5]].buf : NULL;
        double theta0[3] = {U, V, H};
        Outcome o;
        double nll0;
        Py_BEGIN_ALLOW_THREADS
        run(&q, theta0, hc, n_h, iterations, settle, settle_shape, &o);
        nll0 = no_ridge_nll(&q);
        Py_END_ALLOW_THREADS
        PyObject *S = tuple9(o.S), *Si = o.have_Si ? tuple9(o.Si) : (Py_INCREF(Py_None), Py_None);
        if (S != NULL && Si != NULL)
            res = Py_BuildValue("(dddddOddOO)", o.theta[0], o.theta[1], o.theta[2], o.nll, nll0,
                                o.converged ? Py_True : Py_False, o.step_z, o.shape_z, S, Si);
        Py_XDECREF(S);
        Py_XDECREF(Si);
    }
    PyMem_Free(work);
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&v[j]);
    return res;
}

/* One stroke's power at theta (no gradient): pieces f, s (np_ of them) or, f NULL, the ideal V */
static void stroke_power(const Problem *q, const double *f, const double *s, Py_ssize_t np_, const double *t,
                         float *coef, float *out)
{
    if (f == NULL)
        mm_v_power(q->kx, q->ky, q->n, q->ox, q->oy, q->m, t[0], t[1], t[2], out, NULL);
    else {
        mm_pieces_coefs(f, s, np_, t[0], t[1], t[2], coef);
        mm_pieces_power(q->kx, q->ky, q->n, q->ox, q->oy, q->m, coef, np_, out, NULL);
    }
}

/* _model.profiled_scores with PowerDifference directions: the levels from rounds of reweighted least squares at
 * theta (once), then for each of the k directions (A_j - B) / scale (A_j the pieces fa, sa from the j-th start
 * in counts, na of them when counts is NULL; B the model's own power when fb is NULL and b_model), the 4 x 4
 * information and the Schur complement of the direction's; g and info of direction j into out[2 j], out[2 j + 1]
 * (NaN when not defined) */
static void score(Problem *q, const double *t, int rounds, const double *fa, const double *sa, Py_ssize_t na,
                  const long long *counts, Py_ssize_t k, const double *fb, const double *sb, Py_ssize_t nb,
                  int b_model, float scale, float *A, float *B, double *out)
{
    const float *Mprev = NULL;
    for (Py_ssize_t i = 0; i < q->n; i++)
        q->w[i] = 1.0f;
    for (int r = 0; r < (rounds > 1 ? rounds : 1); r++) {
        evaluate(q, t, Mprev, 1, 0);
        float *M = q->M;
        for (Py_ssize_t i = 0; i < q->n; i++)
            q->w[i] = 1.0f / (M[i] * M[i]);
        q->M = q->Mprev;
        q->Mprev = M;
        Mprev = M;
    }
    const float *M = Mprev;
    float *D = q->dG + 3 * q->n; /* the direction: the gradient's fourth row */
    const float *Bv = B;
    if (b_model && fb == NULL)
        Bv = q->G;
    else
        stroke_power(q, fb, sb, nb, t, q->coef, B);
    Py_ssize_t start = 0;
    for (Py_ssize_t j = 0; j < k; j++) {
        Py_ssize_t nj = counts != NULL ? (Py_ssize_t)counts[j] : na;
        stroke_power(q, fa == NULL ? NULL : fa + start, sa == NULL ? NULL : sa + start, nj, t, q->coef, A);
        start += nj;
        for (Py_ssize_t i = 0; i < q->n; i++) {
            D[i] = (A[i] - Bv[i]) / scale;
            q->r[i] = (q->pc[i] - M[i]) * q->w[i];
        }
        double S[20];
        mm_fisher_info(q->dG, 4, q->n, q->G, q->b, q->w, q->r, q->starts, q->n_groups, S);
        double S3[9] = {S[0], S[1], S[2], S[4], S[5], S[6], S[8], S[9], S[10]}, S3i[9];
        out[2 * j] = out[2 * j + 1] = NAN;
        if (!inv3(S3, S3i))
            continue;
        double c[3] = {S[3], S[7], S[11]}, cS[3], *g = S + 16;
        for (int i = 0; i < 3; i++)
            cS[i] = c[0] * S3i[i] + c[1] * S3i[3 + i] + c[2] * S3i[6 + i];
        double info = S[15] - (cS[0] * c[0] + cS[1] * c[1] + cS[2] * c[2]);
        if (!(info > 0))
            continue;
        out[2 * j] = g[3] - (cS[0] * g[0] + cS[1] * g[1] + cS[2] * g[2]);
        out[2 * j + 1] = info;
    }
}

PyObject *mm_profiled_score(PyObject *self, PyObject *args)
{
    PyObject *okx, *oky, *ooff, *op, *ost, *of, *os, *ofa, *osa, *ofb, *osb, *ocounts = Py_None;
    double U, V, H, clip, scale;
    int rounds, b_model;
    if (!PyArg_ParseTuple(args, "OOOOOOOdddidOOOOdp|O", &okx, &oky, &ooff, &op, &ost, &of, &os, &U, &V, &H, &rounds,
                          &clip, &ofa, &osa, &ofb, &osb, &scale, &b_model, &ocounts))
        return NULL;
    if ((of == Py_None) != (os == Py_None) || (ofa == Py_None) != (osa == Py_None) ||
        (ofb == Py_None) != (osb == Py_None)) {
        PyErr_SetString(PyExc_ValueError, "each stroke's f and s must both be given, or both None");
        return NULL;
    }
    if (ocounts != Py_None && ofa == Py_None) {
        PyErr_SetString(PyExc_ValueError, "the directions' counts need their strokes fa and sa");
        return NULL;
    }
    PyObject *objs[12] = {okx, oky, op, ooff, ost, of, os, ofa, osa, ofb, osb, ocounts};
    const char types[12] = {'f', 'f', 'f', 'd', 'q', 'd', 'd', 'd', 'd', 'd', 'd', 'q'};
    const char *names[12] = {"kx (float32)", "ky (float32)", "p (float32)", "offsets (float64, m x 2)",
                             "starts (int64)", "f (float64)", "s (float64)", "the direction's f (float64)",
                             "the direction's s (float64)", "the direction's second f (float64)",
                             "the direction's second s (float64)", "the directions' counts (int64)"};
    Py_buffer v[12];
    const int same[12] = {-1, -1, -1, -1, -1, -1, 5, -1, 7, -1, 9, -1}; /* each s as long as its f */
    int slot[12], nbuf = 0, ok = 1;
    Py_ssize_t n = -1;
    if (!gather(objs, 12, 5, types, names, same, v, slot, &nbuf, &n))
        return NULL;
    Problem q;
    memset(&q, 0, sizeof q);
    Py_ssize_t m = v[slot[3]].len / 16;
    Py_ssize_t na = slot[7] >= 0 ? v[slot[7]].len / 8 : 0, nb = slot[9] >= 0 ? v[slot[9]].len / 8 : 0;
    const long long *counts = slot[11] >= 0 ? v[slot[11]].buf : NULL;
    Py_ssize_t k = counts != NULL ? v[slot[11]].len / 8 : 1, namax = na, total = 0;
    for (Py_ssize_t j = 0; counts != NULL && j < k; j++) {
        if (counts[j] < 1)
            ok = 0;
        total += counts[j];
    }
    if (counts != NULL && (k < 1 || total != na))
        ok = 0;
    q.n_groups = v[slot[4]].len / 8;
    q.np_ = slot[5] >= 0 ? v[slot[5]].len / 8 : 0;
    if (!ok || m < 1 || v[slot[3]].len != 16 * m || n < 1 || q.n_groups < 1 || (slot[5] >= 0 && q.np_ < 1) ||
        (slot[7] >= 0 && na < 1) || (slot[9] >= 0 && nb < 1) || !(scale != 0.0)) {
        PyErr_SetString(PyExc_ValueError, "profiled_score needs samples, at least one group and one (dx, dy) "
                                          "offset, at least one piece in each stroke given, and a scale; the "
                                          "directions' counts at least one each, summing to fa's length");
        ok = 0;
    }
    Py_ssize_t npmax = q.np_ > namax ? q.np_ : namax;
    npmax = npmax > nb ? npmax : nb;
    float *work = NULL;
    double *out = NULL;
    if (ok) {
        /* G, dG and the direction (4 n), b, two M, pc, w, r, A, B; the offsets; the pieces' coefficients */
        work = PyMem_Malloc(sizeof(float) * (13 * n + 2 * m + 9 * npmax + 1));
        out = PyMem_Malloc(sizeof(double) * 2 * k);
        if (work == NULL || out == NULL) {
            PyErr_NoMemory();
            ok = 0;
        }
    }
    if (!ok) {
        PyMem_Free(work);
        PyMem_Free(out);
        for (int j = 0; j < nbuf; j++)
            PyBuffer_Release(&v[j]);
        return NULL;
    }
    q.kx = v[slot[0]].buf, q.ky = v[slot[1]].buf, q.p = v[slot[2]].buf, q.starts = v[slot[4]].buf;
    q.f = slot[5] >= 0 ? v[slot[5]].buf : NULL, q.s = slot[6] >= 0 ? v[slot[6]].buf : NULL;
    q.n = n, q.m = m, q.clip = (float)clip;
    q.G = work, q.dG = work + n, q.b = work + 5 * n, q.M = work + 6 * n, q.Mprev = work + 7 * n;
    q.pc = work + 8 * n, q.w = work + 9 * n, q.r = work + 10 * n;
    float *A = work + 11 * n, *B = work + 12 * n, *ox = work + 13 * n, *oy = ox + m;
    const double *off = v[slot[3]].buf;
    for (Py_ssize_t j = 0; j < m; j++)
        ox[j] = (float)off[2 * j], oy[j] = (float)off[2 * j + 1];
    q.ox = ox, q.oy = oy, q.coef = oy + m;
    const double *fa = slot[7] >= 0 ? v[slot[7]].buf : NULL, *sa = slot[8] >= 0 ? v[slot[8]].buf : NULL;
    const double *fb = slot[9] >= 0 ? v[slot[9]].buf : NULL, *sb = slot[10] >= 0 ? v[slot[10]].buf : NULL;
    double t[3] = {U, V, H};
    Py_BEGIN_ALLOW_THREADS
    score(&q, t, rounds, fa, sa, na, counts, k, fb, sb, nb, b_model, (float)scale, A, B, out);
    Py_END_ALLOW_THREADS
    PyObject *res;
    if (counts == NULL)
        res = Py_BuildValue("(dd)", out[0], out[1]);
    else {
        res = PyTuple_New(k);
        for (Py_ssize_t j = 0; res != NULL && j < k; j++) {
            PyObject *pair = Py_BuildValue("(dd)", out[2 * j], out[2 * j + 1]);
            if (pair == NULL) {
                Py_CLEAR(res);
                break;
            }
            PyTuple_SET_ITEM(res, j, pair);
        }
    }
    PyMem_Free(work);
    PyMem_Free(out);
    for (int j = 0; j < nbuf; j++)
        PyBuffer_Release(&v[j]);
    return res;
}

/* group_samples(p, kx, ky, group, n_groups, out_p, out_kx, out_ky, starts, sizes) -> groups or -1: the samples
 * sorted by group (a stable counting sort: the order of numpy's stable argsort) into the out arrays, and each
 * non-empty group's first sample and size; -1 (nothing written that counts) when a group lies outside
 * [0, n_groups). _Problem's set-up in one pass. */
PyObject *mm_group_samples(PyObject *self, PyObject *args)
{
    PyObject *o[10];
    Py_ssize_t n_groups;
    if (!PyArg_ParseTuple(args, "OOOOnOOOOO", &o[0], &o[1], &o[2], &o[3], &n_groups, &o[5], &o[6], &o[7], &o[8],
                          &o[9]))
        return NULL;
    if (n_groups < 1) {
        PyErr_SetString(PyExc_ValueError, "n_groups must be at least 1");
        return NULL;
    }
    const char types[10] = {'f', 'f', 'f', 'q', 0, 'f', 'f', 'f', 'q', 'q'};
    const char *names[10] = {"p (float32)", "kx (float32)", "ky (float32)", "group (int64)", NULL,
                             "out_p (float32)", "out_kx (float32)", "out_ky (float32)", "starts (int64, n_groups)",
                             "sizes (int64, n_groups)"};
    Py_buffer v[10];
    int got[10] = {0}, ok = 1;
    Py_ssize_t n = -1;
    for (int j = 0; j < 10 && ok; j++) {
        if (j == 4)
            continue;
        Py_ssize_t want = j == 0 ? -1 : (j >= 8 ? n_groups : n);
        if (mm_get_typed(o[j], &v[j], j >= 5, want, names[j], types[j]) < 0)
            ok = 0;
        else {
            got[j] = 1;
            if (j == 0)
                n = v[0].len / 4;
        }
    }
    Py_ssize_t count = -1;
    Py_ssize_t *pos = ok ? PyMem_Calloc((size_t)n_groups, sizeof(Py_ssize_t)) : NULL;
    if (ok && pos == NULL) {
        PyErr_NoMemory();
        ok = 0;
    }
    if (ok) {
        const float *p = v[0].buf, *kx = v[1].buf, *ky = v[2].buf;
        const long long *g = v[3].buf;
        float *op = v[5].buf, *okx = v[6].buf, *oky = v[7].buf;
        long long *starts = v[8].buf, *sizes = v[9].buf;
        Py_BEGIN_ALLOW_THREADS
        int inside = 1;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (g[i] < 0 || g[i] >= n_groups) {
                inside = 0;
                break;
            }
            pos[g[i]]++;
        }
        if (inside) {
            Py_ssize_t at = 0;
            count = 0;
            for (Py_ssize_t k = 0; k < n_groups; k++) {
                Py_ssize_t size = pos[k];
                pos[k] = at;
                if (size > 0) {
                    starts[count] = at;
                    sizes[count] = size;
                    count++;
                }
                at += size;
            }
            for (Py_ssize_t i = 0; i < n; i++) {
                Py_ssize_t j = pos[g[i]]++;
                op[j] = p[i], okx[j] = kx[i], oky[j] = ky[i];
            }
        }
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(pos);
    for (int j = 0; j < 10; j++)
        if (got[j])
            PyBuffer_Release(&v[j]);
    if (!ok)
        return NULL;
    return PyLong_FromSsize_t(count);
}
