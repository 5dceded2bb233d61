/* The condensed MPC's per-step arithmetic in one call (``kernel.py``): the shortcut test and the QP's
 * vectors of ``controller.py``, with the same BLAS calls on the same arrays (scipy's own OpenBLAS,
 * through the function pointers scipy.linalg.cython_blas exports), so the same bits, without the
 * Python calls between them.
 *
 * StepKernel(samples, width, qp_width, n_lower, maps_x, offsets, thresholds, first_threshold,
 *            qp_rows, qp_offsets, q, states, active, inputs, statuses, iterations, qp_solved, shortcut)
 *   maps_x (4 + m', 12) Fortran order; offsets (K, 4 + m'); thresholds (m',); qp_rows (12, L)
 *   Fortran order; qp_offsets (K, L + n_lower); q (L + n_lower,) the case's QP vectors (the backend
 *   reads them in place); states (K, 12), active (K,) int64, inputs (K, 4): the case's record;
 *   statuses (K,) object, iterations (K,) int64, qp_solved (K,) bool: the case's log.
 * step(k, x): states[k] = x; y = maps_x x + offsets[k]; when max |y[4:]| <= 1 (and the shortcut is
 *   on), inputs[k] = y[:4] (and active[k] = the rows at or above their threshold, when any may be)
 *   and returns the row inputs[k]; otherwise writes q = [qp_rows' x; -L x] + qp_offsets[k] and
 *   returns None (a QP step).
 * solved(k, z, status, iterations): a QP step's usable answer: statuses[k] = status, iterations[k],
 *   qp_solved[k] = True, inputs[k] = q[:4] + z[:4] (u_0 = Mu_0 x + Nu_0 z, Nu_0 = [I 0]); the row.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef void (*dgemv_t)(char *, int *, int *, double *, double *, int *, double *, int *, double *,
                        double *, int *);
typedef void (*daxpy_t)(int *, double *, double *, int *, double *, int *);
typedef int (*idamax_t)(int *, double *, int *);

static dgemv_t blas_dgemv;
static daxpy_t blas_daxpy;
static idamax_t blas_idamax;

enum { N_U = 4, N_X = 12, N_BUFFERS = 11 };
enum { MAPS_X, OFFSETS, THRESHOLDS, QP_ROWS, QP_OFFSETS, Q, STATES, ACTIVE, INPUTS, ITERATIONS, QP_SOLVED };

typedef struct {
    PyObject_HEAD
    Py_buffer buffers[N_BUFFERS];
    int acquired;           /* buffers held */
    int ready;              /* __init__ completed: step and solved may run */
    PyObject *rows;         /* list of the K rows of inputs, as arrays */
    PyObject *statuses;     /* the log's (K,) statuses */
    double first_threshold;
    int shortcut;
    int samples, width, n_rows, qp_width, n_lower, q_width;
    double *y;              /* (4 + m',) scratch */
} StepKernel;

static void kernel_dealloc(StepKernel *self) {
    for (int i = 0; i < self->acquired; i++) PyBuffer_Release(&self->buffers[i]);
    Py_XDECREF(self->rows);
    Py_XDECREF(self->statuses);
    PyMem_Free(self->y);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* The buffer of a float64 ('d'), int64 ('l') or bool ('?') array of ``size`` items, C or Fortran
 * contiguous as ``order`` says ('C', 'F'), writable when ``writable``. */
static int take_buffer(StepKernel *self, PyObject *array, int index, const char *name, Py_ssize_t size,
                       char order, int writable, char type) {
    Py_buffer *view = &self->buffers[index];
    int flags = PyBUF_FORMAT | PyBUF_STRIDES | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(array, view, flags) < 0) return -1;
    self->acquired = index + 1;
    const char *format = view->format ? view->format : "B";
    if (format[0] == '<' || format[0] == '=' || format[0] == '@') format++;
    int type_ok = type == 'l' ? view->itemsize == 8 && (strcmp(format, "l") == 0 || strcmp(format, "q") == 0)
                              : format[0] == type && format[1] == 0;
    Py_ssize_t itemsize = type == '?' ? 1 : 8;
    if (!type_ok || view->itemsize != itemsize || view->len != size * itemsize || !PyBuffer_IsContiguous(view, order)) {
        PyErr_Format(PyExc_ValueError, "StepKernel: %s must be %zd %s items, %c-contiguous", name, size,
                     type == 'd' ? "float64" : type == 'l' ? "int64" : "bool", order);
        return -1;
    }
    return 0;
}

static int kernel_init(StepKernel *self, PyObject *args, PyObject *Py_UNUSED(kwargs)) {
    PyObject *maps_x, *offsets, *thresholds, *qp_rows, *qp_offsets, *q, *states, *active, *inputs;
    PyObject *statuses, *iterations, *qp_solved;
    int samples, width, qp_width, n_lower;
    if (self->acquired) {
        PyErr_SetString(PyExc_TypeError, "StepKernel is initialised once");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "iiiiOOOdOOOOOOOOOp", &samples, &width, &qp_width, &n_lower, &maps_x,
                          &offsets, &thresholds, &self->first_threshold, &qp_rows, &qp_offsets, &q, &states,
                          &active, &inputs, &statuses, &iterations, &qp_solved, &self->shortcut))
        return -1;
    if (samples < 0 || width < N_U || qp_width < N_U || n_lower < 0) {
        PyErr_SetString(PyExc_ValueError, "StepKernel: bad sizes");
        return -1;
    }
    self->samples = samples, self->width = width, self->n_rows = width - N_U;
    self->qp_width = qp_width, self->n_lower = n_lower, self->q_width = qp_width + n_lower;
    Py_ssize_t k = samples;
    if (take_buffer(self, maps_x, MAPS_X, "maps_x", (Py_ssize_t)width * N_X, 'F', 0, 'd') < 0 ||
        take_buffer(self, offsets, OFFSETS, "offsets", k * width, 'C', 0, 'd') < 0 ||
        take_buffer(self, thresholds, THRESHOLDS, "thresholds", self->n_rows, 'C', 0, 'd') < 0 ||
        take_buffer(self, qp_rows, QP_ROWS, "qp_rows", (Py_ssize_t)N_X * qp_width, 'F', 0, 'd') < 0 ||
        take_buffer(self, qp_offsets, QP_OFFSETS, "qp_offsets", k * self->q_width, 'C', 0, 'd') < 0 ||
        take_buffer(self, q, Q, "q", self->q_width, 'C', 1, 'd') < 0 ||
        take_buffer(self, states, STATES, "states", k * N_X, 'C', 1, 'd') < 0 ||
        take_buffer(self, active, ACTIVE, "active", k, 'C', 1, 'l') < 0 ||
        take_buffer(self, inputs, INPUTS, "inputs", k * N_U, 'C', 1, 'd') < 0 ||
        take_buffer(self, iterations, ITERATIONS, "iterations", k, 'C', 1, 'l') < 0 ||
        take_buffer(self, qp_solved, QP_SOLVED, "qp_solved", k, 'C', 1, '?') < 0)
        return -1;
    if (!PyArray_Check(statuses) || PyArray_TYPE((PyArrayObject *)statuses) != NPY_OBJECT ||
        !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)statuses) || !PyArray_ISWRITEABLE((PyArrayObject *)statuses) ||
        PyArray_SIZE((PyArrayObject *)statuses) != k) {
        PyErr_SetString(PyExc_ValueError,
                        "StepKernel: statuses must be a contiguous, writable object array of K items");
        return -1;
    }
    Py_INCREF(statuses);
    self->statuses = statuses;
    if (n_lower > qp_width - N_U) {
        PyErr_SetString(PyExc_ValueError, "StepKernel: more lower bounds than upper ones");
        return -1;
    }
    self->rows = PySequence_List(inputs); /* inputs[k] as arrays, made once */
    self->y = PyMem_Malloc(sizeof(double) * width);
    if (self->rows == NULL || self->y == NULL) {
        if (self->y == NULL) PyErr_NoMemory();
        return -1;
    }
    self->ready = 1; /* (a failed __init__ leaves sizes set but buffers, rows or y missing) */
    return 0;
}

static PyObject *row_of(StepKernel *self, Py_ssize_t k) {
    PyObject *row = PyList_GET_ITEM(self->rows, k);
    Py_INCREF(row);
    return row;
}

static int step_index(StepKernel *self, PyObject *index, Py_ssize_t *k) {
    if (!self->ready) {
        PyErr_SetString(PyExc_RuntimeError, "StepKernel is not initialised");
        return -1;
    }
    *k = PyNumber_AsSsize_t(index, PyExc_IndexError);
    if (*k == -1 && PyErr_Occurred()) return -1;
    if (*k < 0 || *k >= self->samples) {
        PyErr_SetString(PyExc_IndexError, "StepKernel: step out of range");
        return -1;
    }
    return 0;
}

/* The first n entries of ``array``, a contiguous float64 numpy array of at least n, into ``out``
 * (numpy's own accessors: its buffer export costs several times the copy). */
static int read_vector(PyObject *array, Py_ssize_t n, double *out) {
    if (!PyArray_Check(array) || PyArray_TYPE((PyArrayObject *)array) != NPY_DOUBLE ||
        !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)array) || PyArray_SIZE((PyArrayObject *)array) < n) {
        PyErr_SetString(PyExc_ValueError, "StepKernel: expected a contiguous float64 vector");
        return -1;
    }
    memcpy(out, PyArray_DATA((PyArrayObject *)array), n * sizeof(double));
    return 0;
}

static PyObject *kernel_step(StepKernel *self, PyObject *const *args, Py_ssize_t nargs) {
    Py_ssize_t k;
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "step(k, x)");
        return NULL;
    }
    if (step_index(self, args[0], &k) < 0) return NULL;
    double *x = (double *)self->buffers[STATES].buf + k * N_X;
    if (read_vector(args[1], N_X, x) < 0) return NULL;
    /* y = maps_x x + offsets[k] (dgemv, then daxpy, as controller.py) */
    int m = self->width, n = N_X, one = 1;
    double alpha = 1.0, beta = 0.0;
    double *y = self->y, *offset = (double *)self->buffers[OFFSETS].buf + k * self->width;
    blas_dgemv("N", &m, &n, &alpha, self->buffers[MAPS_X].buf, &m, x, &one, &beta, y, &one);
    blas_daxpy(&m, &alpha, offset, &one, y, &one);
    double worst = 0.0;
    if (self->n_rows) worst = fabs(y[N_U + blas_idamax(&self->n_rows, y + N_U, &one) - 1]);
    if (worst <= 1.0 && self->shortcut) { /* the unconstrained minimiser is feasible: the optimum */
        double *u = (double *)self->buffers[INPUTS].buf + k * N_U;
        memcpy(u, y, sizeof(double) * N_U);
        if (worst >= self->first_threshold) {
            const double *thresholds = self->buffers[THRESHOLDS].buf;
            int64_t count = 0;
            for (int i = 0; i < self->n_rows; i++) count += fabs(y[N_U + i]) >= thresholds[i];
            ((int64_t *)self->buffers[ACTIVE].buf)[k] = count;
        }
        return row_of(self, k);
    }
    /* q[:L] = qp_rows' x; q[L:] = the -L x rows (q[L - n_lower:L]); q += qp_offsets[k] */
    double *q = self->buffers[Q].buf;
    int rows = N_X, columns = self->qp_width, width = self->q_width;
    blas_dgemv("T", &rows, &columns, &alpha, self->buffers[QP_ROWS].buf, &rows, x, &one, &beta, q, &one);
    memcpy(q + self->qp_width, q + self->qp_width - self->n_lower, sizeof(double) * self->n_lower);
    blas_daxpy(&width, &alpha, (double *)self->buffers[QP_OFFSETS].buf + k * self->q_width, &one, q, &one);
    Py_RETURN_NONE;
}

static PyObject *kernel_solved(StepKernel *self, PyObject *const *args, Py_ssize_t nargs) {
    Py_ssize_t k;
    double z[N_U];
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "solved(k, z, status, iterations)");
        return NULL;
    }
    if (step_index(self, args[0], &k) < 0 || read_vector(args[1], N_U, z) < 0) return NULL;
    long long iterations = PyLong_AsLongLong(args[3]);
    if (iterations == -1 && PyErr_Occurred()) return NULL;
    PyObject **status = (PyObject **)PyArray_DATA((PyArrayObject *)self->statuses) + k;
    Py_INCREF(args[2]);
    Py_XSETREF(*status, args[2]);
    ((int64_t *)self->buffers[ITERATIONS].buf)[k] = (int64_t)iterations;
    ((char *)self->buffers[QP_SOLVED].buf)[k] = 1;
    double *u = (double *)self->buffers[INPUTS].buf + k * N_U, *q = self->buffers[Q].buf;
    for (int i = 0; i < N_U; i++) u[i] = q[i] + z[i];
    return row_of(self, k);
}

static PyMethodDef kernel_methods[] = {
    {"step", (PyCFunction)(void (*)(void))kernel_step, METH_FASTCALL,
     "step(k, x): the input row of a shortcut step, or None after writing the QP's vectors."},
    {"solved", (PyCFunction)(void (*)(void))kernel_solved, METH_FASTCALL,
     "solved(k, z, status, iterations): logs a QP step's usable answer; its input row Mu_0 x + z[:4]."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepKernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "quadstudy.controllers.mpc._kernel.StepKernel",
    .tp_basicsize = sizeof(StepKernel),
    .tp_dealloc = (destructor)kernel_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The condensed MPC's per-step arithmetic (see the module source).",
    .tp_methods = kernel_methods,
    .tp_init = (initproc)kernel_init,
    .tp_new = PyType_GenericNew,
};

/* The pointer of scipy.linalg.cython_blas's function ``name``. */
static void *blas_function(PyObject *capi, const char *name) {
    PyObject *capsule = PyDict_GetItemString(capi, name);
    if (capsule == NULL) {
        PyErr_Format(PyExc_ImportError, "scipy.linalg.cython_blas has no %s", name);
        return NULL;
    }
    return PyCapsule_GetPointer(capsule, PyCapsule_GetName(capsule));
}

static struct PyModuleDef kernel_module = {
    PyModuleDef_HEAD_INIT, .m_name = "_kernel", .m_size = -1,
    .m_doc = "The condensed MPC's per-step arithmetic in C."};

PyMODINIT_FUNC PyInit__kernel(void) {
    import_array();
    PyObject *blas = PyImport_ImportModule("scipy.linalg.cython_blas");
    if (blas == NULL) return NULL;
    PyObject *capi = PyObject_GetAttrString(blas, "__pyx_capi__");
    Py_DECREF(blas);
    if (capi == NULL) return NULL;
    blas_dgemv = (dgemv_t)blas_function(capi, "dgemv");
    blas_daxpy = blas_dgemv ? (daxpy_t)blas_function(capi, "daxpy") : NULL;
    blas_idamax = blas_daxpy ? (idamax_t)blas_function(capi, "idamax") : NULL;
    Py_DECREF(capi);
    if (blas_idamax == NULL) return NULL;
    if (PyType_Ready(&StepKernelType) < 0) return NULL;
    PyObject *module = PyModule_Create(&kernel_module);
    if (module == NULL) return NULL;
    Py_INCREF(&StepKernelType);
    if (PyModule_AddObject(module, "StepKernel", (PyObject *)&StepKernelType) < 0) {
        Py_DECREF(&StepKernelType);
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
