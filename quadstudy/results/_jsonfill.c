/* The messages of a log from their templates and its values' JSON texts (``jsonrows.fill``): every
 * message of every row in one call, instead of a ``bytes %`` over a tuple of every token.
 *
 * fill(pieces, parts, index) -> list of bytes
 *   pieces: a tuple of P templates, each a tuple of its literal pieces (bytes; a slot between two);
 *   parts:  a tuple of the tokens' parts, in order: an orjson array of numbers (bytes "[a,b,...]",
 *           whose tokens lie between its commas: numbers hold none) or a tuple of tokens (bytes);
 *           token i is the i-th of all parts';
 *   index:  (K, S) int64, C-contiguous: row k's tokens for the slots of every template in order
 *           (S = the templates' slots in all).
 * Returns the K * P messages row by row: row k's message of each template in order. Raises
 * TypeError or ValueError (nothing returned) on arguments that do not fit together.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

/* A C-contiguous, aligned 2-D buffer of this machine's 8-byte signed integers. */
static int int64_matrix(PyObject *object, Py_buffer *view, const char *name) {
    if (PyObject_GetBuffer(object, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        return -1;
    }
    const int little_endian = *(const unsigned char *)&(const int){1} == 1;
    const char *format = view->format;
    if (*format == '=' || *format == '@' || (*format == '<' && little_endian)) {
        format++;
    }
    int integer = (*format == 'q' || *format == 'l') && format[1] == '\0' && view->itemsize == 8;
    int aligned = (uintptr_t)view->buf % sizeof(int64_t) == 0;
    if (!integer || !aligned || view->ndim != 2) {
        PyErr_Format(PyExc_ValueError, "%s must be an aligned, C-contiguous 2-D int64 array", name);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

typedef struct {
    const char **data; /* every template's pieces, template after template */
    Py_ssize_t *length;
    Py_ssize_t *first; /* template t's pieces: first[t] .. first[t + 1] - 1 */
    Py_ssize_t *fixed; /* the bytes of template t's pieces */
    Py_ssize_t templates, slots;
} Templates;

static void free_templates(Templates *t) {
    PyMem_Free(t->data);
    PyMem_Free(t->length);
    PyMem_Free(t->first);
    PyMem_Free(t->fixed);
}

static int read_templates(PyObject *pieces, Templates *t) {
    Py_ssize_t count = PyTuple_GET_SIZE(pieces), total = 0;
    memset(t, 0, sizeof(*t));
    for (Py_ssize_t i = 0; i < count; i++) {
        PyObject *template = PyTuple_GET_ITEM(pieces, i);
        if (!PyTuple_Check(template) || PyTuple_GET_SIZE(template) == 0) {
            PyErr_SetString(PyExc_TypeError, "each template must be a non-empty tuple of bytes");
            return -1;
        }
        total += PyTuple_GET_SIZE(template);
    }
    t->templates = count;
    t->data = PyMem_Malloc(sizeof(char *) * (total + 1));
    t->length = PyMem_Malloc(sizeof(Py_ssize_t) * (total + 1));
    t->first = PyMem_Malloc(sizeof(Py_ssize_t) * (count + 1));
    t->fixed = PyMem_Malloc(sizeof(Py_ssize_t) * (count + 1));
    if (!t->data || !t->length || !t->first || !t->fixed) {
        free_templates(t);
        PyErr_NoMemory();
        return -1;
    }
    Py_ssize_t at = 0;
    for (Py_ssize_t i = 0; i < count; i++) {
        PyObject *template = PyTuple_GET_ITEM(pieces, i);
        t->first[i] = at;
        t->fixed[i] = 0;
        for (Py_ssize_t j = 0; j < PyTuple_GET_SIZE(template); j++, at++) {
            PyObject *piece = PyTuple_GET_ITEM(template, j);
            if (!PyBytes_Check(piece)) {
                free_templates(t);
                PyErr_SetString(PyExc_TypeError, "each template must be a non-empty tuple of bytes");
                return -1;
            }
            t->data[at] = PyBytes_AS_STRING(piece);
            t->length[at] = PyBytes_GET_SIZE(piece);
            t->fixed[i] += t->length[at];
        }
        t->slots += PyTuple_GET_SIZE(template) - 1;
    }
    t->first[count] = at;
    return 0;
}

typedef struct {
    const char *data;
    Py_ssize_t length;
} Token;

/* The tokens of an orjson array text "[a,b,...]" ("[]": none) into ``out``, which has room for
 * (size + 1) / 2 (tokens are not empty: a token and its comma take two bytes or more): their
 * count, or -1 with an exception. */
static Py_ssize_t array_tokens(PyObject *part, Token *out) {
    const char *text = PyBytes_AS_STRING(part), *end = text + PyBytes_GET_SIZE(part) - 1;
    if (PyBytes_GET_SIZE(part) < 2 || text[0] != '[' || *end != ']') {
        PyErr_SetString(PyExc_ValueError, "a part of numbers must be a JSON array");
        return -1;
    }
    Py_ssize_t count = 0;
    if (PyBytes_GET_SIZE(part) == 2) {
        return 0;
    }
    for (const char *start = text + 1;; count++) {
        const char *comma = memchr(start, ',', end - start);
        const char *stop = comma != NULL ? comma : end;
        if (stop == start) {
            PyErr_SetString(PyExc_ValueError, "a part of numbers holds an empty token");
            return -1;
        }
        out[count].data = start;
        out[count].length = stop - start;
        if (comma == NULL) {
            return count + 1;
        }
        start = comma + 1;
    }
    return count;
}

/* Every part's tokens in order (``*count`` of them; PyMem_Free it), or NULL with an exception. */
static Token *read_tokens(PyObject *parts, Py_ssize_t *count) {
    Py_ssize_t room = 0;
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(parts); i++) {
        PyObject *part = PyTuple_GET_ITEM(parts, i);
        if (PyBytes_Check(part)) {
            room += (PyBytes_GET_SIZE(part) + 1) / 2;
        } else if (PyTuple_Check(part)) {
            room += PyTuple_GET_SIZE(part);
        } else {
            PyErr_SetString(PyExc_TypeError, "each part must be bytes (numbers) or a tuple of bytes (tokens)");
            return NULL;
        }
    }
    Token *tokens = PyMem_Malloc(sizeof(Token) * (room + 1)), *at = tokens;
    if (tokens == NULL) {
        PyErr_NoMemory();
        return NULL;
    }
    for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(parts); i++) {
        PyObject *part = PyTuple_GET_ITEM(parts, i);
        if (PyBytes_Check(part)) {
            Py_ssize_t found = array_tokens(part, at);
            if (found < 0) {
                PyMem_Free(tokens);
                return NULL;
            }
            at += found;
            continue;
        }
        for (Py_ssize_t j = 0; j < PyTuple_GET_SIZE(part); j++, at++) {
            PyObject *token = PyTuple_GET_ITEM(part, j);
            if (!PyBytes_Check(token)) {
                PyMem_Free(tokens);
                PyErr_SetString(PyExc_TypeError, "a part of tokens must be a tuple of bytes");
                return NULL;
            }
            at->data = PyBytes_AS_STRING(token);
            at->length = PyBytes_GET_SIZE(token);
        }
    }
    *count = at - tokens;
    return tokens;
}

/* A row's message of template t from its tokens ``slot`` on, or NULL with an exception. */
static PyObject *message(const Templates *t, Py_ssize_t template, const int64_t *slot, const Token *tokens,
                         Py_ssize_t count) {
    Py_ssize_t first = t->first[template], last = t->first[template + 1] - 1, size = t->fixed[template];
    for (Py_ssize_t j = 0; j < last - first; j++) {
        if (slot[j] < 0 || slot[j] >= count) {
            PyErr_Format(PyExc_ValueError, "token index %lld is not one of the %zd tokens", (long long)slot[j],
                         count);
            return NULL;
        }
        size += tokens[slot[j]].length;
    }
    PyObject *bytes = PyBytes_FromStringAndSize(NULL, size);
    if (bytes == NULL) {
        return NULL;
    }
    char *out = PyBytes_AS_STRING(bytes);
    for (Py_ssize_t j = 0; j < last - first; j++) {
        memcpy(out, t->data[first + j], t->length[first + j]);
        out += t->length[first + j];
        memcpy(out, tokens[slot[j]].data, tokens[slot[j]].length);
        out += tokens[slot[j]].length;
    }
    memcpy(out, t->data[last], t->length[last]);
    return bytes;
}

static PyObject *messages(const Templates *t, const Token *tokens, Py_ssize_t count, const Py_buffer *index) {
    Py_ssize_t rows = index->shape[0];
    const int64_t *slots = index->buf;
    if (t->templates != 0 && rows > PY_SSIZE_T_MAX / t->templates) {
        PyErr_SetString(PyExc_ValueError, "too many messages");
        return NULL;
    }
    PyObject *out = PyList_New(rows * t->templates);
    if (out == NULL) {
        return NULL;
    }
    for (Py_ssize_t k = 0; k < rows; k++) {
        const int64_t *slot = slots + k * t->slots;
        for (Py_ssize_t template = 0; template < t->templates; template++) {
            PyObject *bytes = message(t, template, slot, tokens, count);
            if (bytes == NULL) {
                Py_DECREF(out);
                return NULL;
            }
            PyList_SET_ITEM(out, k * t->templates + template, bytes);
            slot += t->first[template + 1] - t->first[template] - 1;
        }
    }
    return out;
}

static PyObject *fill(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *pieces, *parts, *index_object, *out = NULL;
    Py_buffer index;
    Templates templates;
    if (!PyArg_ParseTuple(args, "O!O!O", &PyTuple_Type, &pieces, &PyTuple_Type, &parts, &index_object)) {
        return NULL;
    }
    if (int64_matrix(index_object, &index, "index") < 0) {
        return NULL;
    }
    if (read_templates(pieces, &templates) == 0) {
        Py_ssize_t count = 0;
        Token *tokens = NULL;
        if (templates.slots != index.shape[1]) {
            PyErr_Format(PyExc_ValueError, "index has %zd columns, the templates %zd slots", index.shape[1],
                         templates.slots);
        } else if ((tokens = read_tokens(parts, &count)) != NULL) {
            out = messages(&templates, tokens, count, &index);
        }
        PyMem_Free(tokens);
        free_templates(&templates);
    }
    PyBuffer_Release(&index);
    return out;
}

static PyMethodDef methods[] = {
    {"fill", fill, METH_VARARGS, "fill(pieces, parts, index) -> list of bytes: see jsonrows.fill."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_jsonfill", NULL, -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__jsonfill(void) { return PyModule_Create(&module); }
