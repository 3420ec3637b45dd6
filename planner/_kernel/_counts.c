/* Compiled planner.constraints.Occupancy.add: vertex and edge counts of one path.
 *
 * The same updates in the same order as the Python loop (so the dicts end equal, key
 * order included): for each time t, vertex[t * size + v] += sign, and for each move
 * prev -> v (prev != v) between t - 1 and t, edge[((t - 1) * size + prev) * size + v] += sign.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

typedef long long ll;

/* d[key] = d.get(key, 0) + sign */
static int bump(PyObject *d, ll key, ll sign) {
    PyObject *k = PyLong_FromLongLong(key);
    if (!k) return -1;
    PyObject *old = PyDict_GetItemWithError(d, k);
    ll val = 0;
    if (old) {
        val = PyLong_AsLongLong(old);
        if (val == -1 && PyErr_Occurred()) {
            Py_DECREF(k);
            return -1;
        }
    } else if (PyErr_Occurred()) {
        Py_DECREF(k);
        return -1;
    }
    PyObject *nv = PyLong_FromLongLong(val + sign);
    if (!nv) {
        Py_DECREF(k);
        return -1;
    }
    int rc = PyDict_SetItem(d, k, nv);
    Py_DECREF(k);
    Py_DECREF(nv);
    return rc;
}

/* add(vertex, edge, path, size, sign) */
static PyObject *c_add(PyObject *self, PyObject *args) {
    PyObject *vertex, *edge, *path;
    ll size, sign;
    if (!PyArg_ParseTuple(args, "O!O!OLL", &PyDict_Type, &vertex, &PyDict_Type, &edge, &path,
                          &size, &sign))
        return NULL;
    PyObject *seq = PySequence_Fast(path, "add: path must be a sequence of cells");
    if (!seq) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    ll prev = -1;
    for (Py_ssize_t t = 0; t < n; t++) {
        ll v = PyLong_AsLongLong(items[t]);
        ll key, ek;
        if (v == -1 && PyErr_Occurred()) goto fail;
        if (__builtin_mul_overflow((ll)t, size, &key) || __builtin_add_overflow(key, v, &key))
            goto overflow;
        if (bump(vertex, key, sign) < 0) goto fail;
        if (prev >= 0 && prev != v) {
            if (__builtin_mul_overflow((ll)(t - 1), size, &ek) ||
                __builtin_add_overflow(ek, prev, &ek) || __builtin_mul_overflow(ek, size, &ek) ||
                __builtin_add_overflow(ek, v, &ek))
                goto overflow;
            if (bump(edge, ek, sign) < 0) goto fail;
        }
        prev = v;
    }
    Py_DECREF(seq);
    Py_RETURN_NONE;
overflow:
    PyErr_SetString(PyExc_OverflowError, "add: a count key exceeds 64 bits");
fail:
    Py_DECREF(seq);
    return NULL;
}

static PyMethodDef methods[] = {
    {"add", c_add, METH_VARARGS, "add(vertex, edge, path, size, sign): Occupancy.add"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "planner._kernel._counts",
    "Compiled Occupancy.add (planner.constraints); see planner/_kernel/__init__.py.", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__counts(void) { return PyModule_Create(&module); }
