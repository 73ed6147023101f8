/* A grey PNG decoded in one call without the interpreter's lock: chunks, zlib's inflate, the scanlines'
 * filters (PNG specification, W3C second edition; filter types 0-4, section 9).
 *
 * mmbvel.io._png calls decode_file(path) or decode_buffer(data). An 8- or 16-bit grey, non-interlaced
 * PNG gives (width, height, depth, pixels) with pixels a bytearray of the rows (16-bit big-endian, as
 * the file holds them); anything else, or any damage, gives None and the caller lets OpenCV decode the
 * file or name what is wrong. libpng reconstructs the filtered rows one at a time through its
 * callbacks; here the image data is inflated straight into one buffer and unfiltered in one loop, the
 * lock let go once for the whole frame (a thread decoding a folder ahead of the estimator then takes it
 * once a frame, as OpenCV's imread does).
 *
 * Built by pip at install as the optional extension mmbvel.io._cpng (it links zlib); without it
 * OpenCV decodes every PNG.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include <zlib.h>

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


static inline unsigned long be32(const unsigned char *p)
{
    return ((unsigned long)p[0] << 24) | ((unsigned long)p[1] << 16) | ((unsigned long)p[2] << 8) | p[3];
}

/* ancillary chunks that leave the pixels as they are (text, time, physical size, background colour) */
static int harmless(const unsigned char *t)
{
    static const char *ok[] = {"tEXt", "zTXt", "iTXt", "tIME", "pHYs", "bKGD"};
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++)
        if (memcmp(t, ok[i], 4) == 0)
            return 1;
    return 0;
}

typedef struct {
    unsigned long width, height;
    int depth;
    unsigned char *pixels; /* height * rowbytes, malloc'd */
} GreyPng;

/* Decode the n bytes of a PNG file at d into g; 0 on success, -1 for anything this decoder does not take
 * (no Python calls: run without the interpreter's lock). */
static int decode_grey(const unsigned char *d, size_t n, GreyPng *g)
{
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    g->pixels = NULL;
    if (n < 8 + 25 || memcmp(d, sig, 8) != 0)
        return -1;
    size_t pos = 8;
    int header = 0, ended = 0, idat = 0, done = 0;
    unsigned long w = 0, h = 0;
    int depth = 0;
    size_t rowbytes = 0, size = 0;
    unsigned char *raw = NULL;
    z_stream z;
    memset(&z, 0, sizeof z);
    int zok = 0, status = -1;
    while (pos + 12 <= n) {
        unsigned long length = be32(d + pos);
        const unsigned char *kind = d + pos + 4, *body = d + pos + 8;
        if (length > n - pos - 12)
            goto out; /* truncated */
        size_t end = pos + 12 + length;
        int is_idat = memcmp(kind, "IDAT", 4) == 0;
        if (!(is_idat && header)) {
            /* the image data's integrity is its zlib stream's Adler-32 (and its inflating at all) */
            unsigned long crc = crc32(crc32(0L, Z_NULL, 0), kind, 4);
            crc = crc32(crc, body, (uInt)length);
            if (crc != be32(d + end - 4))
                goto out;
        }
        if (!header) {
            if (memcmp(kind, "IHDR", 4) != 0 || length != 13)
                goto out;
            w = be32(body);
            h = be32(body + 4);
            depth = body[8];
            /* grey (colour type 0), 8 or 16 bits, deflate, the standard filters, not interlaced */
            if (body[9] != 0 || (depth != 8 && depth != 16) || body[10] || body[11] || body[12] || !w || !h ||
                w > 0x7fffffffUL || h > 0x7fffffffUL)
                goto out;
            rowbytes = (size_t)w * (size_t)(depth / 8);
            if (rowbytes > ((size_t)1 << 40) / h)
                goto out;
            size = h * (rowbytes + 1);
            raw = (unsigned char *)malloc(size);
            g->pixels = (unsigned char *)malloc(h * rowbytes);
            if (!raw || !g->pixels || inflateInit(&z) != Z_OK)
                goto out;
            zok = 1;
            z.next_out = raw;
            z.avail_out = (uInt)size;
            if ((size_t)z.avail_out != size)
                goto out; /* over 4 GB */
            header = 1;
        } else if (is_idat) {
            if (done) {
                if (length)
                    goto out; /* data after the stream's end */
            } else if (length) { /* (an empty IDAT chunk would make inflate report no progress) */
                z.next_in = (Bytef *)body;
                z.avail_in = (uInt)length;
                int r = inflate(&z, Z_NO_FLUSH);
                if (r == Z_STREAM_END) {
                    done = 1;
                    if (z.avail_in)
                        goto out; /* unused data */
                } else if (r != Z_OK || (z.avail_out == 0 && z.avail_in)) {
                    goto out; /* damaged, or inflating past the image's size */
                }
            }
            idat = 1;
        } else if (memcmp(kind, "IEND", 4) == 0) {
            ended = end == n;
            break;
        } else if (!harmless(kind)) {
            goto out;
        }
        pos = end;
    }
    if (!header || !ended || !idat || !done || z.avail_out != 0)
        goto out;
    if (unfilter_rows(raw, g->pixels, (Py_ssize_t)h, (Py_ssize_t)rowbytes, depth / 8) != 0)
        goto out;
    g->width = w;
    g->height = h;
    g->depth = depth;
    status = 0;
out:
    if (zok)
        inflateEnd(&z);
    free(raw);
    if (status != 0) {
        free(g->pixels);
        g->pixels = NULL;
    }
    return status;
}

/* (width, height, depth, bytearray of the rows) of a decoded g (freed), or None */
static PyObject *grey_result(int status, GreyPng *g)
{
    if (status != 0)
        Py_RETURN_NONE;
    size_t rowbytes = g->width * (size_t)(g->depth / 8);
    PyObject *rows = PyByteArray_FromStringAndSize((const char *)g->pixels, (Py_ssize_t)(g->height * rowbytes));
    free(g->pixels);
    if (!rows)
        return NULL;
    return Py_BuildValue("kkiN", g->width, g->height, g->depth, rows);
}

static PyObject *decode_buffer(PyObject *self, PyObject *args)
{
    PyObject *obj;
    if (!PyArg_ParseTuple(args, "O", &obj))
        return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(obj, &b, PyBUF_SIMPLE) < 0)
        return NULL;
    GreyPng g;
    int status;
    Py_BEGIN_ALLOW_THREADS
    status = decode_grey((const unsigned char *)b.buf, (size_t)b.len, &g);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&b);
    return grey_result(status, &g);
}

static PyObject *decode_file(PyObject *self, PyObject *args)
{
    PyObject *opath;
    if (!PyArg_ParseTuple(args, "O&", PyUnicode_FSConverter, &opath))
        return NULL;
    const char *path = PyBytes_AS_STRING(opath);
    GreyPng g;
    g.pixels = NULL;
    int status = -1;
    Py_BEGIN_ALLOW_THREADS
    FILE *fh = fopen(path, "rb");
    if (fh) {
        unsigned char *data = NULL;
        long n = -1;
        if (fseek(fh, 0, SEEK_END) == 0 && (n = ftell(fh)) > 0 && fseek(fh, 0, SEEK_SET) == 0 &&
            (data = (unsigned char *)malloc((size_t)n)) != NULL && fread(data, 1, (size_t)n, fh) == (size_t)n)
            status = decode_grey(data, (size_t)n, &g);
        free(data);
        fclose(fh);
    }
    Py_END_ALLOW_THREADS
    Py_DECREF(opath);
    return grey_result(status, &g);
}

static PyMethodDef methods[] = {
    {"decode_file", decode_file, METH_VARARGS,
     "decode_file(path) -> (width, height, depth, rows) or None\n\n"
     "An 8- or 16-bit grey, non-interlaced PNG file read and decoded without the interpreter's lock: rows a\n"
     "bytearray of height * width * depth / 8 bytes (16-bit big-endian). None for any other file, an\n"
     "unreadable one or any damage (OpenCV then decodes it or names what is wrong)."},
    {"decode_buffer", decode_buffer, METH_VARARGS,
     "decode_buffer(data) -> (width, height, depth, rows) or None\n\n"
     "decode_file of a PNG file's bytes."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cpng", "A grey PNG decoded.", -1,
                                     methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__cpng(void) { return PyModule_Create(&module); }
