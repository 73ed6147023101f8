/* The parts of the compiled kernel (_ckernel.c) that the fused fit loop (_cfit.c) calls. */
#ifndef MMBVEL_CKERNEL_H
#define MMBVEL_CKERNEL_H

#ifndef PY_SSIZE_T_CLEAN
#define PY_SSIZE_T_CLEAN
#endif
#include <Python.h>

/* The ideal V's |K|^2 (and with dG not NULL its gradient, 3 x n) averaged over the m cubature points */
void mm_v_power(const float *kx, const float *ky, Py_ssize_t n, const float *ox, const float *oy, Py_ssize_t m,
                double U, double V, double H, float *G, float *dG);
/* A piecewise-linear stroke's coefficients (9 floats a piece) at (U, V, H), from its pieces f and s */
void mm_pieces_coefs(const double *f, const double *s, Py_ssize_t np_, double U, double V, double H, float *coef);
/* ...and its |K|^2 (and gradient) from them, as mm_v_power */
void mm_pieces_power(const float *kx, const float *ky, Py_ssize_t n, const float *ox, const float *oy, Py_ssize_t m,
                     const float *coef, Py_ssize_t np_, float *G, float *dG);
/* The groups' levels by weighted least squares, the model M, the clipped samples, Whittle's nll (with_nll) */
double mm_levels(const float *restrict G, const float *restrict p, const float *restrict w,
                 const float *restrict Mprev, float clip, const long long *restrict starts, Py_ssize_t n_groups,
                 Py_ssize_t n, float *restrict bo, float *restrict Mo, float *restrict pco, int with_nll);
/* The Fisher information (k x k) and score (k) with the groups' levels profiled out, into out */
void mm_fisher_info(const float *restrict dG, int k, Py_ssize_t n, const float *restrict G, const float *restrict b,
                    const float *restrict w, const float *restrict r, const long long *restrict starts,
                    Py_ssize_t n_groups, double *restrict out);
/* A contiguous buffer of n items of one type ('f', 'd', 'q' or 'B'; n < 0: any length) */
int mm_get_typed(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t n, const char *name, char type);

/* The fused Fisher-scoring loop of _model.fit_psf_power (_cfit.c) */
PyObject *mm_fit_steps(PyObject *self, PyObject *args);
#define MM_FIT_STEPS_DOC                                                                                         \
    "fit_steps(kx, ky, offsets, p, starts, f, s, U, V, H, iterations, settle, settle_shape, clip, h_candidates)\n" \
    "    -> (U, V, H, nll, no_ridge_nll, converged, step_z, shape_z, S, Si)\n\n"                                \
    "The H search and Fisher-scoring steps of _model.fit_psf_power in one call (see _cfit.c): offsets an\n"      \
    "m x 2 float64 array, f and s the stroke's pieces (float64) or None for the ideal V, settle NaN for none,\n" \
    "h_candidates a float64 array or None; S and Si 9-tuples (Si None when not inverted)."

/* _Problem's samples sorted by group and the groups' starts and sizes, in one pass (_cfit.c) */
PyObject *mm_group_samples(PyObject *self, PyObject *args);
#define MM_GROUP_SAMPLES_DOC                                                                                     \
    "group_samples(p, kx, ky, group, n_groups, out_p, out_kx, out_ky, starts, sizes) -> groups\n\n"            \
    "The samples (float32) sorted by group (int64; a stable counting sort) into the out arrays, and each\n"   \
    "non-empty group's first sample and size into starts and sizes (n_groups long): their first `groups`.\n"  \
    "-1 when a group lies outside [0, n_groups)."

/* _model.profiled_score with a PowerDifference direction in one call (_cfit.c) */
PyObject *mm_profiled_score(PyObject *self, PyObject *args);
#define MM_PROFILED_SCORE_DOC                                                                                    \
    "profiled_score(kx, ky, offsets, p, starts, f, s, U, V, H, rounds, clip, fa, sa, fb, sb, scale, b_model\n"   \
    "               [, counts]) -> (g, info), or with counts a tuple of them\n\n"                                 \
    "The efficient score and information of the direction (|K_a|^2 - |K_b|^2) / scale at the fit (U, V, H)\n"   \
    "with the stroke (f, s) (None: the ideal V), the levels from rounds of reweighted least squares; b_model:\n" \
    "K_b is the model's own (fb, sb None). counts (int64): fa and sa hold that many directions' strokes one\n"   \
    "after another, each counts[j] pieces, scored on one set of levels. NaN, NaN when not defined. See\n"        \
    "_score.profiled_scores."

#endif
