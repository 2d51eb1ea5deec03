/* The buffer helpers both compiled modules use (faceedit/render/_kernels.c, faceedit/fit/_kernels.c):
 * plain C over the buffer protocol, only Python's headers needed.  Included once per module (static). */
#ifndef FACEEDIT_BUFFERS_H
#define FACEEDIT_BUFFERS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* A C-contiguous buffer of exactly `count` items of `itemsize` bytes (count < 0: any whole number of
 * items); None is allowed only with `allow_none` (then view->buf stays NULL). */
static int get_buffer(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t itemsize, Py_ssize_t count,
                      const char *name, int allow_none) {
    view->obj = NULL;
    view->buf = NULL;
    if (obj == Py_None) {
        if (allow_none) return 0;
        PyErr_Format(PyExc_TypeError, "%s must not be None", name);
        return -1;
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT;
    if (writable) flags |= PyBUF_WRITABLE;
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    if (view->itemsize != itemsize || (count >= 0 && view->len != count * itemsize) || view->len % itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes, got %zd bytes of %zd-byte items",
                     name, count, itemsize, view->len, view->itemsize);
        PyBuffer_Release(view);
        view->obj = NULL;
        return -1;
    }
    return 0;
}

static void release(Py_buffer *v) {
    if (v->obj != NULL) PyBuffer_Release(v);
    v->obj = NULL;
}

#endif
