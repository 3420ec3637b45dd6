/* Compiled scan of planner.cbs.conflicts.child_conflicts: the conflicts of one group's
 * new paths against the others, found from the others' occupancy counts.
 *
 * scan(paths, groups, members, vertex, edge, goal_owner, size) returns a list of
 * (kind, a, b, t, v, u) tuples, kind 0 = VERTEX, 1 = EDGE, 2 = RANGE (target), in the
 * order the Python loop of child_conflicts_python appends them (the carried-over parent
 * conflicts are not part of it). The loop, per member b with path p (goal p[-1], end
 * len(p) - 1), per time t with cell v (prev the cell at t - 1):
 *   1. pk = goal_owner.get(v, -1), cleared when t < len(paths[pk]) - 1 (not parked yet);
 *      pk of another group: (RANGE, pk, b, t, v);
 *   2. t < end and vertex[t * size + v] > 0: for each o of another group (ascending),
 *      o != pk, t < len(po), po[t] == v: (VERTEX, o, b, t, v);
 *   3. prev != v and edge[((t - 1) * size + v) * size + prev] != 0: for each such o with
 *      t < len(po), po[t] == prev, po[t - 1] == v: (EDGE, o, b, t - 1, prev, v);
 * then for each o of another group and t in [end, len(po)) with po[t] == goal:
 *   (RANGE, b, o, t, goal).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>

typedef long long ll;

typedef struct {
    PyObject *seq;   /* the PySequence_Fast of the path (owned) */
    PyObject **items;
    Py_ssize_t n;
} Path;

/* d.get(key, 0) as an integer; -1 with an exception set on error (*err = 1) */
static ll dget(PyObject *d, ll key, ll dflt, int *err) {
    PyObject *k = PyLong_FromLongLong(key);
    if (!k) {
        *err = 1;
        return -1;
    }
    PyObject *val = PyDict_GetItemWithError(d, k);
    Py_DECREF(k);
    if (!val) {
        if (PyErr_Occurred()) *err = 1;
        return dflt;
    }
    ll x = PyLong_AsLongLong(val);
    if (x == -1 && PyErr_Occurred()) *err = 1;
    return x;
}

/* the cell of path p at time t (0 <= t < p->n); -1 with *err = 1 on error */
static inline ll cell(const Path *p, Py_ssize_t t, int *err) {
    ll x = PyLong_AsLongLong(p->items[t]);
    if (x == -1 && PyErr_Occurred()) *err = 1;
    return x;
}

static int emit(PyObject *out, int kind, ll a, ll b, ll t, ll v, ll u) {
    PyObject *tup = Py_BuildValue("(iLLLLL)", kind, a, b, t, v, u);
    if (!tup) return -1;
    int rc = PyList_Append(out, tup);
    Py_DECREF(tup);
    return rc;
}

static PyObject *c_scan(PyObject *self, PyObject *args) {
    PyObject *paths_o, *groups_o, *members_o, *vertex, *edge, *owner;
    ll size;
    if (!PyArg_ParseTuple(args, "OOOO!O!O!L", &paths_o, &groups_o, &members_o, &PyDict_Type,
                          &vertex, &PyDict_Type, &edge, &PyDict_Type, &owner, &size))
        return NULL;
    PyObject *out = NULL, *pseq = NULL, *gseq = NULL, *mseq = NULL;
    Path *paths = NULL;
    ll *groups = NULL;
    Py_ssize_t *rest = NULL;
    Py_ssize_t k = 0, nrest = 0, opened = 0;
    int err = 0;

    pseq = PySequence_Fast(paths_o, "scan: paths must be a sequence of paths");
    if (!pseq) goto fail;
    gseq = PySequence_Fast(groups_o, "scan: groups must be a sequence of ints");
    if (!gseq) goto fail;
    mseq = PySequence_Fast(members_o, "scan: members must be a sequence of ints");
    if (!mseq) goto fail;
    k = PySequence_Fast_GET_SIZE(pseq);
    if (PySequence_Fast_GET_SIZE(gseq) != k) {
        PyErr_SetString(PyExc_ValueError, "scan: groups and paths differ in length");
        goto fail;
    }
    Py_ssize_t nm = PySequence_Fast_GET_SIZE(mseq);
    if (nm == 0) {
        PyErr_SetString(PyExc_ValueError, "scan: members is empty");
        goto fail;
    }
    paths = calloc((size_t)k + 1, sizeof(Path));
    groups = malloc(((size_t)k + 1) * sizeof(ll));
    rest = malloc(((size_t)k + 1) * sizeof(Py_ssize_t));
    if (!paths || !groups || !rest) {
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        PyObject *s = PySequence_Fast(PySequence_Fast_GET_ITEM(pseq, i),
                                      "scan: a path must be a sequence of cells");
        if (!s) goto fail;
        paths[i].seq = s;
        paths[i].items = PySequence_Fast_ITEMS(s);
        paths[i].n = PySequence_Fast_GET_SIZE(s);
        opened = i + 1;
        if (paths[i].n == 0) {
            PyErr_SetString(PyExc_ValueError, "scan: empty path");
            goto fail;
        }
        groups[i] = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(gseq, i));
        if (groups[i] == -1 && PyErr_Occurred()) goto fail;
    }
    ll m0 = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(mseq, 0));
    if (m0 == -1 && PyErr_Occurred()) goto fail;
    if (m0 < 0 || m0 >= k) {
        PyErr_SetString(PyExc_IndexError, "scan: member out of range");
        goto fail;
    }
    ll gid = groups[m0];
    for (Py_ssize_t j = 0; j < k; j++)
        if (groups[j] != gid) rest[nrest++] = j;
    out = PyList_New(0);
    if (!out) goto fail;

    for (Py_ssize_t mi = 0; mi < nm; mi++) {
        ll b = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(mseq, mi));
        if (b == -1 && PyErr_Occurred()) goto fail;
        if (b < 0 || b >= k) {
            PyErr_SetString(PyExc_IndexError, "scan: member out of range");
            goto fail;
        }
        const Path *p = &paths[b];
        Py_ssize_t end = p->n - 1;
        ll goal = cell(p, end, &err);
        if (err) goto fail;
        ll prev = -1;
        for (Py_ssize_t t = 0; t <= end; t++) {
            ll v = cell(p, t, &err);
            if (err) goto fail;
            /* 1. the owner of v once parked there: a target conflict */
            ll pk = dget(owner, v, -1, &err);
            if (err) goto fail;
            if (pk >= 0) {
                if (pk >= k) {
                    PyErr_SetString(PyExc_IndexError, "scan: goal owner out of range");
                    goto fail;
                }
                if (t < paths[pk].n - 1) pk = -1;
            }
            if (pk >= 0 && groups[pk] != gid && emit(out, 2, pk, b, t, v, -1) < 0) goto fail;
            /* 2. vertex conflicts, looked up where the counts say someone is */
            if (t < end) {
                ll c = dget(vertex, (ll)t * size + v, 0, &err);
                if (err) goto fail;
                if (c > 0) {
                    for (Py_ssize_t r = 0; r < nrest; r++) {
                        Py_ssize_t o = rest[r];
                        if (o == pk || t >= paths[o].n) continue;
                        ll x = cell(&paths[o], t, &err);
                        if (err) goto fail;
                        if (x == v && emit(out, 0, o, b, t, v, -1) < 0) goto fail;
                    }
                }
            }
            /* 3. swaps: someone moving v -> prev between t - 1 and t */
            if (prev >= 0 && prev != v) {
                ll c = dget(edge, (((ll)t - 1) * size + v) * size + prev, 0, &err);
                if (err) goto fail;
                if (c != 0) {
                    for (Py_ssize_t r = 0; r < nrest; r++) {
                        Py_ssize_t o = rest[r];
                        if (t >= paths[o].n) continue;
                        ll x = cell(&paths[o], t, &err);
                        if (err) goto fail;
                        if (x != prev) continue;
                        ll y = cell(&paths[o], t - 1, &err);
                        if (err) goto fail;
                        if (y == v && emit(out, 1, o, b, t - 1, prev, v) < 0) goto fail;
                    }
                }
            }
            prev = v;
        }
        /* robots passing b's goal once b is parked there */
        for (Py_ssize_t r = 0; r < nrest; r++) {
            Py_ssize_t o = rest[r];
            for (Py_ssize_t t = end; t < paths[o].n; t++) {
                ll x = cell(&paths[o], t, &err);
                if (err) goto fail;
                if (x == goal && emit(out, 2, b, o, t, goal, -1) < 0) goto fail;
            }
        }
    }
    goto done;
fail:
    Py_CLEAR(out);
done:
    for (Py_ssize_t i = 0; i < opened; i++) Py_XDECREF(paths[i].seq);
    free(paths);
    free(groups);
    free(rest);
    Py_XDECREF(pseq);
    Py_XDECREF(gseq);
    Py_XDECREF(mseq);
    return out;
}

static PyMethodDef methods[] = {
    {"scan", c_scan, METH_VARARGS,
     "scan(paths, groups, members, vertex, edge, goal_owner, size): the new conflicts of"
     " child_conflicts as (kind, a, b, t, v, u) tuples, kind 0 vertex, 1 edge, 2 range"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "planner._kernel._conflicts",
    "Compiled conflict scan of planner.cbs.conflicts.child_conflicts; see"
    " planner/_kernel/__init__.py.",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__conflicts(void) { return PyModule_Create(&module); }
