/* The joint planner (tiarapost/interp/joint_plan.py, plan_blocks): §5.2.4–§5.4 block by block.
 *
 * Each block's plan starts from the slide state (p, v) the previous block leaves: the move
 * time (eq 5.7 and, in limit mode, the lower bound of min_move_time), the convergence loop of
 * §5.4 (eqs 5.27/5.28) with the S-curve times of eqs 5.17–5.24, the limit-mode stretching of
 * t_m, and the end state in closed form (eqs 5.12, 5.13, 5.16).
 *
 * The arithmetic is Python's on floats, operation for operation and in the same order (the
 * planner was written on Python floats first; tests/interp/test_joint_vectorized.py keeps that
 * planner as the oracle and compares the bits). Built with -ffp-contract=off (setup.py): no
 * fused multiply-add. What "the same" takes:
 *   - Python's max(a, b) is a unless b > a (NaN never wins as b, always stays as a), and
 *     max(generator) folds that left to right: py_max;
 *   - x ** (1.0 / 3.0) is the C library's pow (CPython calls it for a finite base >= 0);
 *   - math.sqrt, abs, math.isfinite are sqrt, fabs, isfinite; any(v) on floats is v[i] != 0.0
 *     (true for NaN, false for -0.0), as C's != is;
 *   - divisions by zero give inf/NaN here (Python would raise): the planner never divides by a
 *     zero move time (joint.py gives motion blocks a positive t_m0), and the NaN/inf results
 *     end in a failure code like every other non-finite state.
 * The constants (LIMIT_REL_TOL, BLEND_MAX_ITER, BLEND_DIVERGED_MM, DIVERGED_STRETCH,
 * STRETCH_FACTOR, MAX_STRETCH_ROUNDS) are passed in from Python: one source of truth.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* failure codes, exported as the module's FAIL_*: joint_plan.FAILURES names them */
#define FAIL_LOOP 1
#define FAIL_STRETCH 2
#define FAIL_STATE 3
#define AXES 6

typedef struct {
    double j, a, vel, blu;          /* InterpLimits: jerk, accel, vel, blu */
    double tol;                     /* scurve.LIMIT_REL_TOL */
    double diverged_mm;             /* scurve.BLEND_DIVERGED_MM */
    double diverged_stretch;        /* joint_plan.DIVERGED_STRETCH */
    double stretch_factor;          /* joint_plan.STRETCH_FACTOR */
    long long max_iter;             /* scurve.BLEND_MAX_ITER */
    long long max_rounds;           /* joint_plan.MAX_STRETCH_ROUNDS */
    int thesis;                     /* thesis_short_moves */
} Params;

/* Python's max(a, b): a unless b > a */
static inline double py_max(double a, double b) { return b > a ? b : a; }

/* max(abs(x) for x in v) */
static inline double max_abs(const double *v)
{
    double m = fabs(v[0]);
    for (int i = 1; i < AXES; i++)
        m = py_max(m, fabs(v[i]));
    return m;
}

/* acceleration times of one velocity change (eqs 5.17–5.20) */
static void accel_times(double dv, double j, double a, double *t_s, double *t_l)
{
    dv = fabs(dv);
    double ts = sqrt(dv / j);                                   /* 5.17 */
    double t_s_peak = a / j;                                    /* 5.18 */
    if (ts > t_s_peak) {                                        /* 5.19 */
        *t_s = t_s_peak;
        *t_l = dv / (j * t_s_peak) - t_s_peak;
    } else {                                                    /* 5.20 */
        *t_s = ts;
        *t_l = 0.0;
    }
}

/* (t_s, t_l, t_c) of one block: eqs 5.17–5.21 and, with short_moves, 5.22–5.24 */
static void scurve_times(double dv, double t_m, double j, double a, int short_moves,
                         double *t_s, double *t_l, double *t_c)
{
    accel_times(dv, j, a, t_s, t_l);
    if (!short_moves) {
        *t_c = (t_m - 2.0 * *t_s) - *t_l;
        return;
    }
    double t_a = 2.0 * *t_s + *t_l;
    if (t_a <= t_m) {
        *t_c = t_m - t_a;                                       /* 5.21 */
        return;
    }
    double t_s_peak = a / j;                                    /* 5.22: t_a = t_m, t_c = 0 */
    double half = 0.5 * t_m;
    if (half < t_s_peak) {                                      /* 5.23 */
        *t_s = half;
        *t_l = 0.0;
    } else {                                                    /* 5.24 */
        *t_s = t_s_peak;
        *t_l = t_m - 2.0 * t_s_peak;
    }
    *t_c = 0.0;
}

/* shortest t_m of a single move of the largest axis distance d within the limits */
static double min_move_time(double d, double j, double a, double vel)
{
    d = fabs(d);
    if (d == 0.0)
        return 0.0;
    double t = pow((4.0 * d) / j, 1.0 / 3.0);
    if ((t > 0.0 ? d / t : 0.0) > (a * a) / j) {
        double r = a / j;
        t = 0.5 * (r + sqrt(r * r + (4.0 * d) / a));
    }
    return py_max(t, d / vel);
}

/* the velocity change of eq 5.17: max(max(abs(x - y), abs(x)) for x, y in zip(v, v_prev)) */
static inline double dv_of(const double *v, const double *vp)
{
    double dv = 0.0;
    for (int i = 0; i < AXES; i++) {
        double m = py_max(fabs(v[i] - vp[i]), fabs(v[i]));
        dv = i ? py_max(dv, m) : m;
    }
    return dv;
}

/* the convergence loop of §5.4 for one block; returns whether it converged below 1 BLU.
 * v is the target velocity at the exit, *it the passes through steps 2–4. */
static int blend_loop(const double *p_rem, const double *vp, const double *p_move, double t_m,
                      const Params *P, double *v, double *t_s, double *t_l, double *t_c,
                      long long *it)
{
    double c1[AXES], c2[AXES];
    for (int i = 0; i < AXES; i++) {
        c1[i] = p_rem[i] / t_m;                                 /* eq 5.27: v = c1 − c2 t_a */
        c2[i] = (0.5 * vp[i]) / t_m;
    }
    double gain = t_m * max_abs(c2);
    double ts, tl, tc;
    for (int i = 0; i < AXES; i++)
        v[i] = p_move[i] / t_m;                                 /* step 1, eq 5.9 */
    scurve_times(dv_of(v, vp), t_m, P->j, P->a, P->thesis, &ts, &tl, &tc);
    for (long long k = 1;; k++) {                               /* max_iter >= 1 (checked) */
        double t_a = 2.0 * ts + tl;
        for (int i = 0; i < AXES; i++)
            v[i] = c1[i] - c2[i] * t_a;                         /* step 2 */
        scurve_times(dv_of(v, vp), t_m, P->j, P->a, P->thesis, &ts, &tl, &tc);  /* step 3 */
        double err = gain * fabs(t_a - (2.0 * ts + tl));        /* step 4, eq 5.28 */
        int done = err < P->blu;
        if (done || !(err <= P->diverged_mm) || k == P->max_iter) {
            *t_s = ts;
            *t_l = tl;
            *t_c = tc;
            *it = k;
            return done;
        }
    }
}

/* Plan n blocks. Inputs: lam_start, lam_end (6, n) axes first; t_m0, motion, blend (n,);
 * p, v (6,) the start state, overwritten with the end state. Outputs: p0, v0, v_c (n, 6);
 * times (4, n) rows t_s, t_l, t_c, t_m; iters (n,). Returns the failure code (0: all planned)
 * and sets *k_fail, *total of the failing block. */
static int plan_chain(Py_ssize_t n, const double *lam_start, const double *lam_end,
                      const double *t_m0, const unsigned char *motion,
                      const unsigned char *blend, double *p, double *v, const Params *P,
                      double *p0, double *v0, double *v_c, double *times, int64_t *iters,
                      Py_ssize_t *k_fail, long long *total_fail)
{
    for (Py_ssize_t k = 0; k < n; k++) {
        memcpy(p0 + AXES * k, p, AXES * sizeof(double));
        memcpy(v0 + AXES * k, v, AXES * sizeof(double));
        if (!motion[k]) {                                       /* a dwell holds the state */
            for (int i = 0; i < AXES; i++)
                v_c[AXES * k + i] = 0.0;
            for (int r = 0; r < 4; r++)
                times[r * n + k] = 0.0;
            iters[k] = 0;
            continue;
        }
        double p_move[AXES], p_rem[AXES];
        for (int i = 0; i < AXES; i++) {
            p_move[i] = lam_end[i * n + k] - lam_start[i * n + k];        /* eq 5.8 */
            p_rem[i] = lam_end[i * n + k] - p[i];
        }
        double t_m = t_m0[k];
        if (!P->thesis) {
            int moving = 0;
            for (int i = 0; i < AXES; i++)
                moving |= v[i] != 0.0;
            if (!moving) {
                t_m = py_max(t_m, min_move_time(max_abs(p_rem), P->j, P->a, P->vel));
            } else {
                double ts, tl;
                accel_times(0.5 * max_abs(v), P->j, P->a, &ts, &tl);
                t_m = py_max(t_m, 2.0 * ts + tl);
            }
        }
        long long total = 0;
        int code = 0;
        int finite = isfinite(t_m);
        for (int i = 0; i < AXES; i++)
            finite = finite && isfinite(p_rem[i]) && isfinite(v[i]);
        if (!finite)
            code = FAIL_STATE;
        double vc[AXES], t_s = 0.0, t_l = 0.0, t_c = 0.0;
        int found = 0;
        for (long long r = 0; r < (code ? 0 : P->max_rounds); r++) {
            long long it;
            int ok = blend_loop(p_rem, v, p_move, t_m, P, vc, &t_s, &t_l, &t_c, &it);
            if (P->thesis) {
                if (ok)
                    total += it;
                else {
                    total = it;
                    code = FAIL_LOOP;
                }
                found = 1;
                break;
            }
            if (!ok) {                                          /* loop diverged */
                t_m = t_m * P->diverged_stretch;
                continue;
            }
            total += it;
            double v_max = max_abs(vc);
            if (v_max > P->vel * (1.0 + P->tol)) {
                t_m = t_m * ((v_max / P->vel) * (1.0 + P->tol));
            } else if (t_c < (-P->tol) * t_m) {                 /* short move */
                t_m = py_max(2.0 * t_s + t_l, t_m) * P->stretch_factor;
            } else {
                found = 1;
                break;
            }
        }
        if (!found && !code)
            code = FAIL_STRETCH;
        if (code) {
            *k_fail = k;
            *total_fail = total;
            return code;
        }
        t_c = t_c < 0.0 ? 0.0 : t_c;
        memcpy(v_c + AXES * k, vc, AXES * sizeof(double));
        times[k] = t_s;
        times[n + k] = t_l;
        times[2 * n + k] = t_c;
        times[3 * n + k] = t_m;
        iters[k] = (int64_t)total;
        /* end state in closed form: eqs 5.12, 5.13 (blended) and 5.16 (return to stop) */
        double t_a = 2.0 * t_s + t_l;
        for (int i = 0; i < AXES; i++)
            p[i] = (p[i] + (0.5 * (v[i] + vc[i])) * t_a) + vc[i] * t_c;
        if (blend[k]) {
            memcpy(v, vc, AXES * sizeof(double));
        } else {
            for (int i = 0; i < AXES; i++) {
                p[i] = p[i] + (0.5 * vc[i]) * t_a;
                v[i] = 0.0;
            }
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ argument checking */

/* the buffer's item type: 'd' float64, 'i' a 64-bit integer, 'b' a one-byte bool/uint8 */
static int format_ok(const Py_buffer *b, char kind)
{
    const char *f = b->format ? b->format : "B";
    if (*f == '@' || *f == '=')
        f++;
#if PY_LITTLE_ENDIAN
    else if (*f == '<')
        f++;
#else
    else if (*f == '>' || *f == '!')
        f++;
#endif
    if (f[0] == '\0' || f[1] != '\0')
        return 0;
    switch (kind) {
    case 'd':
        return f[0] == 'd' && b->itemsize == 8;
    case 'i':
        return (f[0] == 'q' || f[0] == 'l') && b->itemsize == 8;
    default:
        return (f[0] == '?' || f[0] == 'B') && b->itemsize == 1;
    }
}

static const char *kind_name(char kind)
{
    return kind == 'd' ? "float64" : kind == 'i' ? "int64" : "bool or uint8";
}

/* Get a C-contiguous buffer of the given item kind and shape (d1 < 0: one-dimensional (d0,)).
 * Returns 0 with an exception set on failure (the buffer then needs no release). */
static int get_buffer(PyObject *obj, Py_buffer *b, const char *name, char kind, int writable,
                      Py_ssize_t d0, Py_ssize_t d1)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, b, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "plan: %s must be a C-contiguous%s %s array", name,
                     writable ? " writable" : "", kind_name(kind));
        return 0;
    }
    if (!format_ok(b, kind)) {
        PyErr_Format(PyExc_TypeError, "plan: %s must be a %s array (buffer format '%s')",
                     name, kind_name(kind), b->format ? b->format : "B");
        PyBuffer_Release(b);
        return 0;
    }
    int ndim = d1 < 0 ? 1 : 2;
    int ok = b->ndim == ndim && b->shape != NULL && b->shape[0] == d0 &&
             (ndim == 1 || b->shape[1] == d1) && b->len == d0 * (ndim == 2 ? d1 : 1) * b->itemsize;
    if (!ok) {
        if (ndim == 1)
            PyErr_Format(PyExc_ValueError, "plan: %s must have shape (%zd,)", name, d0);
        else
            PyErr_Format(PyExc_ValueError, "plan: %s must have shape (%zd, %zd)", name, d0, d1);
        PyBuffer_Release(b);
        return 0;
    }
    return 1;
}

enum { LAM_START, LAM_END, T_M0, MOTION, BLEND, P_START, V_START,
       P0, V0, V_C, TIMES, ITERS, P_END, V_END, N_BUF };

static PyObject *plan(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *obj[N_BUF];
    Params P;
    if (!PyArg_ParseTuple(args, "OOOOOOO(dddd)p(dLdddL)OOOOOOO:plan", &obj[LAM_START],
                          &obj[LAM_END], &obj[T_M0], &obj[MOTION], &obj[BLEND], &obj[P_START],
                          &obj[V_START], &P.j, &P.a, &P.vel, &P.blu, &P.thesis, &P.tol,
                          &P.max_iter, &P.diverged_mm, &P.diverged_stretch, &P.stretch_factor,
                          &P.max_rounds, &obj[P0], &obj[V0], &obj[V_C], &obj[TIMES],
                          &obj[ITERS], &obj[P_END], &obj[V_END]))
        return NULL;
    if (P.max_iter < 1 || P.max_rounds < 0) {
        PyErr_SetString(PyExc_ValueError,
                        "plan: BLEND_MAX_ITER must be >= 1 and MAX_STRETCH_ROUNDS >= 0");
        return NULL;
    }
    static const char *names[N_BUF] = {"lam_start", "lam_end", "t_m0", "motion", "blend_out",
                                       "p_start", "v_start", "p0_out", "v0_out", "v_c_out",
                                       "times_out", "iters_out", "p_end_out", "v_end_out"};
    static const char kinds[N_BUF] = {'d', 'd', 'd', 'b', 'b', 'd', 'd',
                                      'd', 'd', 'd', 'd', 'i', 'd', 'd'};
    Py_buffer buf[N_BUF];
    int got = 0;
    Py_ssize_t n = 0;
    /* t_m0 first: its length is the number of blocks */
    {
        Py_buffer *b = &buf[T_M0];
        if (PyObject_GetBuffer(obj[T_M0], b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
            PyErr_Clear();
            PyErr_SetString(PyExc_TypeError, "plan: t_m0 must be a C-contiguous float64 array");
            return NULL;
        }
        if (b->ndim != 1 || b->shape == NULL) {
            PyBuffer_Release(b);
            PyErr_SetString(PyExc_ValueError, "plan: t_m0 must be one-dimensional");
            return NULL;
        }
        n = b->shape[0];
        PyBuffer_Release(b);
    }
    for (; got < N_BUF; got++) {
        Py_ssize_t d0, d1;
        switch (got) {
        case LAM_START: case LAM_END: d0 = AXES; d1 = n; break;
        case T_M0: case MOTION: case BLEND: case ITERS: d0 = n; d1 = -1; break;
        case P_START: case V_START: case P_END: case V_END: d0 = AXES; d1 = -1; break;
        case TIMES: d0 = 4; d1 = n; break;
        default: d0 = n; d1 = AXES; break;                    /* p0, v0, v_c */
        }
        if (!get_buffer(obj[got], &buf[got], names[got], kinds[got], got >= P0, d0, d1))
            break;
    }
    if (got < N_BUF) {
        for (int i = 0; i < got; i++)
            PyBuffer_Release(&buf[i]);
        return NULL;
    }
    double p[AXES], v[AXES];
    memcpy(p, buf[P_START].buf, sizeof p);
    memcpy(v, buf[V_START].buf, sizeof v);
    Py_ssize_t k_fail = -1;
    long long total = 0;
    int code;
    Py_BEGIN_ALLOW_THREADS
    code = plan_chain(n, buf[LAM_START].buf, buf[LAM_END].buf, buf[T_M0].buf, buf[MOTION].buf,
                      buf[BLEND].buf, p, v, &P, buf[P0].buf, buf[V0].buf, buf[V_C].buf,
                      buf[TIMES].buf, buf[ITERS].buf, &k_fail, &total);
    Py_END_ALLOW_THREADS
    if (!code) {
        memcpy(buf[P_END].buf, p, sizeof p);
        memcpy(buf[V_END].buf, v, sizeof v);
    }
    for (int i = 0; i < N_BUF; i++)
        PyBuffer_Release(&buf[i]);
    return Py_BuildValue("niL", k_fail, code, total);
}

static PyMethodDef methods[] = {
    {"plan", plan, METH_VARARGS,
     "plan(lam_start, lam_end, t_m0, motion, blend_out, p_start, v_start,\n"
     "     (jerk, accel, vel, blu), thesis,\n"
     "     (LIMIT_REL_TOL, BLEND_MAX_ITER, BLEND_DIVERGED_MM, DIVERGED_STRETCH, STRETCH_FACTOR,\n"
     "      MAX_STRETCH_ROUNDS),\n"
     "     p0_out, v0_out, v_c_out, times_out, iters_out, p_end_out, v_end_out)\n"
     "-> (k_fail, code, total)\n\n"
     "Plan the chain of B blocks from the slide state (p_start, v_start), block by block.\n"
     "lam_start, lam_end: (6, B) float64; t_m0: (B,) float64; motion, blend_out: (B,) bool;\n"
     "p_start, v_start: (6,) float64. Writes p0_out, v0_out, v_c_out (B, 6) float64,\n"
     "times_out (4, B) float64 (t_s, t_l, t_c, t_m), iters_out (B,) int64 and, when every\n"
     "block was planned, the end state p_end_out, v_end_out (6,). Returns (-1, 0, 0), or the\n"
     "first block that could not be planned, its failure code (joint_plan.FAILURES) and its\n"
     "iterations; the blocks before it are written. All arrays C-contiguous."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_cplan",
    "The joint planner's kernel (tiarapost.interp.joint_plan.plan_blocks): the chain of blocks\n"
    "planned block by block, the arithmetic of Python floats in the same order.",
    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__cplan(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m && (PyModule_AddIntConstant(m, "FAIL_LOOP", FAIL_LOOP) < 0 ||
              PyModule_AddIntConstant(m, "FAIL_STRETCH", FAIL_STRETCH) < 0 ||
              PyModule_AddIntConstant(m, "FAIL_STATE", FAIL_STATE) < 0)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
