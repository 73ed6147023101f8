/* A PNG image's scanlines unfiltered (PNG specification, section 9: filter types 0-4), compiled.
 *
 * mmbvel.io._png inflates a PNG's image data with Python's zlib and hands the filtered scanlines here:
 * each row is a filter-type byte and rowbytes bytes, undone against the row above (the reconstructed
 * one) and the bytes bpp to the left. libpng does the same, one row a callback; in one loop over the
 * whole image it takes a few hundredths of a millisecond for a 256 x 192 frame.
 *
 * Built by pip at install as the optional extension mmbvel.io._cpng; without it OpenCV decodes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>

/* The Paeth predictor (PNG specification 9.4): of left a, up b and up-left c, the one nearest a + b - c */
static inline unsigned char paeth(int a, int b, int c)
{
    int p = a + b - c;
    int pa = abs(p - a), pb = abs(p - b), pc = abs(p - c);
    if (pa <= pb && pa <= pc)
        return (unsigned char)a;
    return (unsigned char)(pb <= pc ? b : c);
}

/* Undo the filters of h rows from src (h * (rowbytes + 1) bytes) into out (h * rowbytes); -1 at an unknown
 * filter type, else 0. The bytes to the left are carried in registers (a byte's reconstruction waits on
 * its left neighbour's: read back from memory, each would wait for the store before it). */
static int unfilter_rows(const unsigned char *restrict src, unsigned char *restrict out, Py_ssize_t h,
                         Py_ssize_t rowbytes, Py_ssize_t bpp)
{
    for (Py_ssize_t r = 0; r < h; r++) {
        const unsigned char *restrict x = src + r * (rowbytes + 1) + 1;
        unsigned char type = x[-1];
        unsigned char *restrict cur = out + r * rowbytes;
        const unsigned char *restrict up = r > 0 ? cur - rowbytes : NULL; /* the first row's "up" is all zero */
        Py_ssize_t i, j;
        switch (type) {
        case 0: /* None */
            memcpy(cur, x, (size_t)rowbytes);
            break;
        case 1: /* Sub */
            if (bpp == 1) {
                unsigned char a = 0;
                for (i = 0; i < rowbytes; i++) {
                    a = (unsigned char)(a + x[i]);
                    cur[i] = a;
                }
            } else if (bpp == 2) {
                unsigned char a0 = 0, a1 = 0;
                for (i = 0; i + 1 < rowbytes; i += 2) {
                    a0 = (unsigned char)(a0 + x[i]);
                    a1 = (unsigned char)(a1 + x[i + 1]);
                    cur[i] = a0;
                    cur[i + 1] = a1;
                }
                if (i < rowbytes)
                    cur[i] = (unsigned char)(a0 + x[i]);
            } else {
                for (i = 0; i < rowbytes; i++)
                    cur[i] = (unsigned char)(x[i] + (i >= bpp ? cur[i - bpp] : 0));
            }
            break;
        case 2: /* Up */
            if (up)
                for (i = 0; i < rowbytes; i++)
                    cur[i] = (unsigned char)(x[i] + up[i]);
            else
                memcpy(cur, x, (size_t)rowbytes);
            break;
        case 3: /* Average */
        case 4: /* Paeth */
            for (j = 0; j < bpp && j < rowbytes; j++) {
                /* each of a pixel's bpp bytes is a chain of its own: left, up and up-left carried */
                int left = 0, corner = 0;
                for (i = j; i < rowbytes; i += bpp) {
                    int b = up ? up[i] : 0;
                    unsigned char v = type == 3 ? (unsigned char)(x[i] + ((left + b) >> 1))
                                                : (unsigned char)(x[i] + paeth(left, b, corner));
                    cur[i] = v;
                    left = v;
                    corner = b;
                }
            }
            break;
        default:
            return -1;
        }
    }
    return 0;
}

static PyObject *unfilter(PyObject *self, PyObject *args)
{
    PyObject *osrc, *oout;
    Py_ssize_t h, rowbytes, bpp;
    if (!PyArg_ParseTuple(args, "OOnnn", &osrc, &oout, &h, &rowbytes, &bpp))
        return NULL;
    if (h < 0 || rowbytes < 1 || bpp < 1 || bpp > 8) {
        PyErr_SetString(PyExc_ValueError, "unfilter: h >= 0, rowbytes >= 1 and 1 <= bpp <= 8");
        return NULL;
    }
    Py_buffer src, out;
    if (PyObject_GetBuffer(osrc, &src, PyBUF_SIMPLE) < 0)
        return NULL;
    if (PyObject_GetBuffer(oout, &out, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
        PyBuffer_Release(&src);
        return NULL;
    }
    int status;
    if (src.len != h * (rowbytes + 1) || out.len != h * rowbytes) {
        PyErr_SetString(PyExc_ValueError, "unfilter: src needs h * (rowbytes + 1) bytes, out h * rowbytes");
        status = -2;
    } else {
        /* with the interpreter's lock held: a frame's rows take a few hundredths of a millisecond, less than
         * the thread switch that letting the lock go may cost */
        status = unfilter_rows((const unsigned char *)src.buf, (unsigned char *)out.buf, h, rowbytes, bpp);
    }
    PyBuffer_Release(&src);
    PyBuffer_Release(&out);
    if (status == -2)
        return NULL;
    return PyBool_FromLong(status == 0);
}

static PyMethodDef methods[] = {
    {"unfilter", unfilter, METH_VARARGS,
     "unfilter(src, out, h, rowbytes, bpp) -> bool\n\n"
     "The h filtered scanlines of src (each a filter-type byte and rowbytes bytes) reconstructed into out\n"
     "(writable, h * rowbytes bytes); bpp the bytes a pixel (at least 1). False at an unknown filter type."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cpng", "A PNG image's scanlines unfiltered.", -1,
                                     methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__cpng(void) { return PyModule_Create(&module); }
