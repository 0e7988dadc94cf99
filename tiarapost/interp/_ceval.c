/* Uniform sampling of polynomial phases: the joint mode's sample evaluator (docs/native.md).
 *
 * cubics(starts, rows, origin, coeffs, period, out, col0, accumulate)
 *
 *   for every phase q and row i < rows[q]:
 *     tau = origin[q] + i * period
 *     out[starts[q] + i, col0 + c] (+)= c0 + tau (c1 + tau (c2 + tau c3))     (c = 0 .. C-1)
 *
 * with coeffs[q] the (4, C) power-basis coefficients of phase q (row r multiplies tau^r, thesis
 * eqs 5.2-5.5). starts, rows: int64 (M,); origin: float64 (M,); coeffs: float64 (M, 4, C);
 * out: float64 (N, W), C-contiguous and writable, col0 + C <= W. Phases may overlap only when
 * accumulating (their values then add up in phase order). Every index is checked before anything
 * is written; the arithmetic runs without the GIL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#if defined(_MSC_VER) && !defined(__clang__)
#define restrict __restrict    /* MSVC's C has restrict only from /std:c11 on */
#endif

/* the element format of a buffer, without a native byte-order prefix */
static const char *elem_format(const Py_buffer *b)
{
    const char *f = b->format ? b->format : "B";
    if (*f == '@' || *f == '=' || *f == '<')
        f++;
    return f;
}

/* a C-contiguous buffer of ndim dimensions and float64 ('d') or int64 ('q'/'l') elements */
static int get_array(PyObject *obj, Py_buffer *b, int ndim, char kind, int writable,
                     const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, b, flags) < 0)
        return -1;
    const char *f = elem_format(b);
    int ok_kind = kind == 'd' ? (strcmp(f, "d") == 0)
                              : ((strcmp(f, "q") == 0 || strcmp(f, "l") == 0) && b->itemsize == 8);
    if (!ok_kind || b->itemsize != 8 || b->ndim != ndim) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous %dD array of %s", name, ndim,
                     kind == 'd' ? "float64" : "int64");
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* one phase: rows rows of n_cols columns (restrict: the coefficients and the output are
 * distinct arrays, so the column loop vectorises) */
#if defined(__GNUC__) && defined(__x86_64__) && defined(__linux__)
/* wider vectors where the CPU has them, chosen when the module loads (the same bits: no
 * contraction, elementwise operations) */
__attribute__((target_clones("avx2", "arch=x86-64-v2", "default")))
#endif
static void phase(const double *restrict c, Py_ssize_t n_cols, double *restrict row,
                  Py_ssize_t width, int64_t rows, double origin, double period, int accumulate)
{
    const double *restrict c0 = c, *restrict c1 = c + n_cols, *restrict c2 = c + 2 * n_cols,
                 *restrict c3 = c + 3 * n_cols;
    for (int64_t i = 0; i < rows; i++, row += width) {
        const double tau = origin + (double)i * period;
        if (accumulate) {
            for (Py_ssize_t k = 0; k < n_cols; k++)
                row[k] += c0[k] + tau * (c1[k] + tau * (c2[k] + tau * c3[k]));
        } else {
            for (Py_ssize_t k = 0; k < n_cols; k++)
                row[k] = c0[k] + tau * (c1[k] + tau * (c2[k] + tau * c3[k]));
        }
    }
}

static PyObject *cubics(PyObject *self, PyObject *args)
{
    PyObject *o_starts, *o_rows, *o_origin, *o_coeffs, *o_out;
    double period;
    Py_ssize_t col0;
    int accumulate;
    if (!PyArg_ParseTuple(args, "OOOOdOnp:cubics", &o_starts, &o_rows, &o_origin, &o_coeffs,
                          &period, &o_out, &col0, &accumulate))
        return NULL;
    Py_buffer bs, br, bo, bc, bout;
    int got = 0;
    PyObject *result = NULL;
    if (get_array(o_starts, &bs, 1, 'q', 0, "starts") < 0) goto done;
    got = 1;
    if (get_array(o_rows, &br, 1, 'q', 0, "rows") < 0) goto done;
    got = 2;
    if (get_array(o_origin, &bo, 1, 'd', 0, "origin") < 0) goto done;
    got = 3;
    if (get_array(o_coeffs, &bc, 3, 'd', 0, "coeffs") < 0) goto done;
    got = 4;
    if (get_array(o_out, &bout, 2, 'd', 1, "out") < 0) goto done;
    got = 5;

    const Py_ssize_t m = bs.shape[0], n_cols = bc.shape[2];
    const Py_ssize_t n_out = bout.shape[0], width = bout.shape[1];
    if (br.shape[0] != m || bo.shape[0] != m || bc.shape[0] != m || bc.shape[1] != 4) {
        PyErr_SetString(PyExc_ValueError, "cubics: starts, rows, origin (M,) and coeffs "
                                          "(M, 4, C) disagree");
        goto done;
    }
    if (col0 < 0 || col0 > width || n_cols > width - col0) {
        PyErr_SetString(PyExc_ValueError, "cubics: columns col0 .. col0 + C lie outside out");
        goto done;
    }
    const int64_t *starts = bs.buf, *rows = br.buf;
    for (Py_ssize_t q = 0; q < m; q++) {
        if (rows[q] < 0 || starts[q] < 0 || starts[q] > n_out || rows[q] > n_out - starts[q]) {
            PyErr_Format(PyExc_ValueError, "cubics: phase %zd (rows %lld .. +%lld) lies "
                         "outside out (%zd rows)", q, (long long)starts[q], (long long)rows[q],
                         n_out);
            goto done;
        }
    }
    const double *origin = bo.buf, *coeffs = bc.buf;
    double *out = bout.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t q = 0; q < m; q++)
        phase(coeffs + 4 * n_cols * q, n_cols, out + width * starts[q] + col0, width, rows[q],
              origin[q], period, accumulate);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    if (got >= 5) PyBuffer_Release(&bout);
    if (got >= 4) PyBuffer_Release(&bc);
    if (got >= 3) PyBuffer_Release(&bo);
    if (got >= 2) PyBuffer_Release(&br);
    if (got >= 1) PyBuffer_Release(&bs);
    return result;
}

static PyMethodDef methods[] = {
    {"cubics", cubics, METH_VARARGS,
     "cubics(starts, rows, origin, coeffs, period, out, col0, accumulate): out[starts[q] + i, "
     "col0:col0 + C] (+)= the cubic coeffs[q] at tau = origin[q] + i * period."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ceval",
                                    "Uniform sampling of polynomial phases (docs/native.md).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__ceval(void) { return PyModule_Create(&module); }
