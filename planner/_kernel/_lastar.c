/* Compiled LA* (planner.lastar.plan_single) and its per-goal tables.
 *
 * The same search as the pure-Python planner/lastar.py, step for step: the same successor
 * order (the grid's neighbours, then the wait), the same heap key (f, h, push sequence)
 * and the same budget charges, so it pops the same states in the same order and returns
 * the same path, cost, conflict count and expansion count (tests/test_kernel.py).
 *
 * Keys. Python packs a cost vector into one integer (planner.costs.Packing) and puts the
 * conflict count into its own bit field (planner.lastar.Ranking). Here the same key is a
 * vector of W = width + 1 int64 words, one per field, highest first: the packed tiers in
 * rank order, with the conflict word after the last tier (exact ranking) or just before it
 * (relaxed ranking). Comparing such vectors lexicographically is comparing the Python
 * integers, as long as no field exceeds its bit width (which the packing guarantees for
 * costs, and 2^32 conflicts cannot happen). Every addition is overflow-checked.
 *
 * Objects are PyCapsules: "graph" (the grid's neighbours, built here from its free cells,
 * the step-cost tiers of one packing and, per ranking, their encoded steps) and "table"
 * (one goal under one ranking: exact cost-to-go h per cell, from a backward Dijkstra, or a
 * breadth-first search where every move costs the same). LA* iterates a cell's
 * successors from the graph, so a new goal costs one search over the map and nothing else.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t i64;
#define MAXW 8

#include "_map.h"
#include "_keycounts.h"

/* ---- vectors of W words --------------------------------------------------------------- */
static inline int vcmp(const i64 *a, const i64 *b, int n) {
    for (int i = 0; i < n; i++) {
        if (a[i] != b[i]) return a[i] < b[i] ? -1 : 1;
    }
    return 0;
}

/* out = a + b; -1 on overflow */
static inline int vadd(i64 *out, const i64 *a, const i64 *b, int w) {
    for (int i = 0; i < w; i++) {
        if (__builtin_add_overflow(a[i], b[i], &out[i])) return -1;
    }
    return 0;
}

/* ---- graph: neighbours and step-cost tiers ------------------------------------------- */
typedef struct {
    int size;
    int width;  /* packed cost tiers */
    int *off;   /* size + 1 */
    int *nbr;   /* CSR: each cell's neighbours in planner.grid.Grid's order */
    i64 *move;  /* size * width: tiers of entering a cell */
    i64 *wait;  /* size * width: tiers of waiting at a cell */
    /* every cell that has a neighbour costs the same to enter (ustep): the cost-to-go is
       the number of moves times ustep, so a breadth-first search computes it */
    int uniform;
    i64 ustep[MAXW];
    int *comp;  /* connected component of each cell */
    i64 *cmin;  /* per component: the least step tiers of any action inside it */
    /* per ranking ([0] exact, [1] relaxed), made by the first table of that ranking: the
       encoded (W-word) cost of entering (emove) and of waiting at (ewait) each cell */
    i64 *emove[2], *ewait[2];
} Graph;

static void graph_release(Graph *g) {
    if (!g) return;
    free(g->off);
    free(g->nbr);
    free(g->move);
    free(g->wait);
    free(g->comp);
    free(g->cmin);
    for (int r = 0; r < 2; r++) {
        free(g->emove[r]);
        free(g->ewait[r]);
    }
    free(g);
}

static void graph_free(PyObject *cap) {
    graph_release((Graph *)PyCapsule_GetPointer(cap, "mrcussp.graph"));
}

static int read_buffer(PyObject *obj, Py_buffer *view, Py_ssize_t itemsize, const char *what) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (view->itemsize != itemsize) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError, "%s: expected items of %zd bytes", what, itemsize);
        return -1;
    }
    return 0;
}

/* the grid's 4-neighbours, in Grid's order (x + 1, x - 1, y + 1, y - 1), as CSR; the
   connected components; 0, or -1 on memory error */
static int graph_cells(Graph *g, const unsigned char *free_, int cols) {
    const int size = g->size, rows = size / cols;
    g->off = (int *)malloc((size + 1) * sizeof(int));
    g->nbr = (int *)malloc((4 * (size_t)size + 1) * sizeof(int));
    g->comp = (int *)malloc(size * sizeof(int));
    if (!g->off || !g->nbr || !g->comp) return -1;
    int n = 0;
    for (int c = 0; c < size; c++) {
        g->off[c] = n;
        if (!free_[c]) continue;
        const int x = c % cols, y = c / cols;
        if (x + 1 < cols && free_[c + 1]) g->nbr[n++] = c + 1;
        if (x > 0 && free_[c - 1]) g->nbr[n++] = c - 1;
        if (y + 1 < rows && free_[c + cols]) g->nbr[n++] = c + cols;
        if (y > 0 && free_[c - cols]) g->nbr[n++] = c - cols;
    }
    g->off[size] = n;
    /* components, breadth first (g->comp doubles as the visited mark) */
    int *queue = (int *)malloc(size * sizeof(int));
    if (!queue) return -1;
    for (int c = 0; c < size; c++) g->comp[c] = -1;
    int ncomp = 0;
    for (int s = 0; s < size; s++) {
        if (g->comp[s] >= 0) continue;
        int head = 0, tail = 0;
        g->comp[s] = ncomp;
        queue[tail++] = s;
        while (head < tail) {
            const int u = queue[head++];
            for (int k = g->off[u]; k < g->off[u + 1]; k++) {
                const int p = g->nbr[k];
                if (g->comp[p] < 0) {
                    g->comp[p] = ncomp;
                    queue[tail++] = p;
                }
            }
        }
        ncomp++;
    }
    free(queue);
    /* per component the least action: waiting at any of its cells, entering any of its
       cells that has a neighbour (what planner.lastar.LowLevelEnv.least_step takes the
       minimum of, over the successors of the cells that reach a goal in it) */
    const int w = g->width;
    g->cmin = (i64 *)malloc((size_t)ncomp * w * sizeof(i64));
    char *seen = (char *)calloc(ncomp ? ncomp : 1, 1);
    if (!g->cmin || !seen) {
        free(seen);
        return -1;
    }
    for (int v = 0; v < size; v++) {
        i64 *m = g->cmin + (size_t)g->comp[v] * w;
        const i64 *wt = g->wait + (size_t)v * w;
        if (!seen[g->comp[v]] || vcmp(wt, m, w) < 0) memcpy(m, wt, w * sizeof(i64));
        seen[g->comp[v]] = 1;
        const i64 *mv = g->move + (size_t)v * w;
        if (g->off[v + 1] > g->off[v] && vcmp(mv, m, w) < 0) memcpy(m, mv, w * sizeof(i64));
    }
    free(seen);
    /* uniform entering costs */
    g->uniform = 1;
    int first = -1;
    for (int v = 0; v < size && g->uniform; v++) {
        if (g->off[v + 1] == g->off[v]) continue;
        if (first < 0) {
            first = v;
        } else if (vcmp(g->move + (size_t)v * w, g->move + (size_t)first * w, w) != 0) {
            g->uniform = 0;
        }
    }
    memset(g->ustep, 0, sizeof(g->ustep));
    if (first >= 0) memcpy(g->ustep, g->move + (size_t)first * w, w * sizeof(i64));
    return 0;
}

/* graph(passable: bool[rows * cols], cols, move: int64[size * width], wait: ..., width) */
static PyObject *k_graph(PyObject *self, PyObject *args) {
    PyObject *o_free, *o_move, *o_wait;
    int cols, width;
    if (!PyArg_ParseTuple(args, "OiOOi", &o_free, &cols, &o_move, &o_wait, &width)) return NULL;
    if (width < 1 || width + 1 > MAXW) {
        PyErr_Format(PyExc_ValueError, "graph: width %d outside 1..%d", width, MAXW - 1);
        return NULL;
    }
    Py_buffer b_free, b_move, b_wait;
    if (read_buffer(o_free, &b_free, 1, "passable") < 0) return NULL;
    if (read_buffer(o_move, &b_move, 8, "move") < 0) goto e1;
    if (read_buffer(o_wait, &b_wait, 8, "wait") < 0) goto e2;
    Py_ssize_t size = b_free.len;
    if (cols < 1 || size < 1 || size % cols != 0 || size > INT32_MAX / 4 ||
        b_move.len / 8 != size * width || b_wait.len / 8 != size * width) {
        PyErr_SetString(PyExc_ValueError, "graph: inconsistent array sizes");
        goto e3;
    }
    for (Py_ssize_t i = 0; i < size * width; i++) {
        if (((const i64 *)b_move.buf)[i] < 0 || ((const i64 *)b_wait.buf)[i] < 0) {
            PyErr_SetString(PyExc_ValueError, "graph: negative step cost");
            goto e3;
        }
    }
    Graph *g = (Graph *)calloc(1, sizeof(Graph));
    if (!g) goto nomem;
    g->size = (int)size;
    g->width = width;
    g->move = (i64 *)malloc(b_move.len);
    g->wait = (i64 *)malloc(b_wait.len);
    if (!g->move || !g->wait) {
        graph_release(g);
        goto nomem;
    }
    memcpy(g->move, b_move.buf, b_move.len);
    memcpy(g->wait, b_wait.buf, b_wait.len);
    if (graph_cells(g, (const unsigned char *)b_free.buf, cols) < 0) {
        graph_release(g);
        goto nomem;
    }
    PyBuffer_Release(&b_free);
    PyBuffer_Release(&b_move);
    PyBuffer_Release(&b_wait);
    PyObject *cap = PyCapsule_New(g, "mrcussp.graph", graph_free);
    if (!cap) graph_release(g);
    return cap;
nomem:
    PyErr_NoMemory();
e3:
    PyBuffer_Release(&b_wait);
e2:
    PyBuffer_Release(&b_move);
e1:
    PyBuffer_Release(&b_free);
    return NULL;
}

/* steps(passable: bool[rows * cols], cols, target, banned) -> list: the number of moves
   from every cell to target (-1: unreachable), the edge banned-target cut; what
   planner.grid.Grid.step_distances returns */
static PyObject *k_steps(PyObject *self, PyObject *args) {
    PyObject *o_free;
    int cols, target, banned;
    if (!PyArg_ParseTuple(args, "Oiii", &o_free, &cols, &target, &banned)) return NULL;
    Py_buffer b;
    if (read_buffer(o_free, &b, 1, "passable") < 0) return NULL;
    const Py_ssize_t size = b.len;
    const unsigned char *free_ = (const unsigned char *)b.buf;
    if (cols < 1 || size < 1 || size % cols != 0 || size > INT32_MAX || target < 0 ||
        target >= size) {
        PyBuffer_Release(&b);
        PyErr_SetString(PyExc_ValueError, "steps: target outside the grid");
        return NULL;
    }
    const int rows = (int)(size / cols);
    int *d = (int *)malloc(size * sizeof(int));
    int *queue = (int *)malloc(size * sizeof(int));
    PyObject *out = NULL;
    if (!d || !queue) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t c = 0; c < size; c++) d[c] = -1;
    int head = 0, tail = 0;
    d[target] = 0;
    queue[tail++] = target;
    while (head < tail) {
        const int u = queue[head++];
        if (!free_[u]) continue; /* a blocked cell has no neighbours */
        const int x = u % cols, y = u / cols;
        int nb[4], n = 0;
        if (x + 1 < cols) nb[n++] = u + 1;
        if (x > 0) nb[n++] = u - 1;
        if (y + 1 < rows) nb[n++] = u + cols;
        if (y > 0) nb[n++] = u - cols;
        for (int k = 0; k < n; k++) {
            const int w = nb[k];
            if (!free_[w] || d[w] >= 0 || (u == target && w == banned)) continue;
            d[w] = d[u] + 1;
            queue[tail++] = w;
        }
    }
    out = PyList_New(size);
    if (!out) goto done;
    for (Py_ssize_t c = 0; c < size; c++) {
        PyObject *x = PyLong_FromLong(d[c]);
        if (!x) {
            Py_CLEAR(out);
            goto done;
        }
        PyList_SET_ITEM(out, c, x);
    }
done:
    free(d);
    free(queue);
    PyBuffer_Release(&b);
    return out;
}

/* neighbors(graph) -> tuple of per-cell neighbour tuples (what Grid.neighbors holds); for
   tests */
static PyObject *k_neighbors(PyObject *self, PyObject *cap) {
    Graph *g = (Graph *)PyCapsule_GetPointer(cap, "mrcussp.graph");
    if (!g) return NULL;
    PyObject *out = PyTuple_New(g->size);
    if (!out) return NULL;
    for (int v = 0; v < g->size; v++) {
        PyObject *item = PyTuple_New(g->off[v + 1] - g->off[v]);
        if (!item) {
            Py_DECREF(out);
            return NULL;
        }
        for (int k = g->off[v]; k < g->off[v + 1]; k++) {
            PyObject *x = PyLong_FromLong(g->nbr[k]);
            if (!x) {
                Py_DECREF(item);
                Py_DECREF(out);
                return NULL;
            }
            PyTuple_SET_ITEM(item, k - g->off[v], x);
        }
        PyTuple_SET_ITEM(out, v, item);
    }
    return out;
}

/* ---- a binary min-heap of fixed-width i64 records, keyed on their first `cmpw` words -- */
/* n words from s to d: the record sizes LA* uses (2 W + 4 for 1..4 tiers) as constant-size
   copies the compiler inlines, instead of a libc call per heap level */
static inline void rcopy(i64 *d, const i64 *s, int n) {
    switch (n) {
    case 8: memcpy(d, s, 8 * sizeof(i64)); return;
    case 10: memcpy(d, s, 10 * sizeof(i64)); return;
    case 12: memcpy(d, s, 12 * sizeof(i64)); return;
    case 14: memcpy(d, s, 14 * sizeof(i64)); return;
    default: memcpy(d, s, (size_t)n * sizeof(i64));
    }
}

typedef struct {
    i64 *a;
    size_t n, cap;
    int rec;  /* words per record */
    int cmpw; /* words compared */
} Heap;

static int heap_init(Heap *h, int rec, int cmpw) {
    h->rec = rec;
    h->cmpw = cmpw;
    h->n = 0;
    h->cap = 256;
    h->a = (i64 *)malloc(h->cap * rec * sizeof(i64));
    return h->a ? 0 : -1;
}

static int heap_push(Heap *h, const i64 *r) {
    int R = h->rec;
    if (h->n == h->cap) {
        i64 *na = (i64 *)realloc(h->a, 2 * h->cap * R * sizeof(i64));
        if (!na) return -1;
        h->a = na;
        h->cap *= 2;
    }
    size_t i = h->n++;
    while (i > 0) {
        size_t p = (i - 1) / 2;
        if (vcmp(r, h->a + p * R, h->cmpw) >= 0) break;
        rcopy(h->a + i * R, h->a + p * R, R);
        i = p;
    }
    rcopy(h->a + i * R, r, R);
    return 0;
}

/* pop the minimum into out (h->n > 0) */
static void heap_pop(Heap *h, i64 *out) {
    int R = h->rec, C = h->cmpw;
    rcopy(out, h->a, R);
    size_t n = --h->n;
    if (n == 0) return;
    i64 *last = h->a + n * R;
    size_t i = 0;
    for (;;) {
        size_t l = 2 * i + 1;
        if (l >= n) break;
        size_t c = l;
        if (l + 1 < n && vcmp(h->a + (l + 1) * R, h->a + l * R, C) < 0) c = l + 1;
        if (vcmp(h->a + c * R, last, C) >= 0) break;
        rcopy(h->a + i * R, h->a + c * R, R);
        i = c;
    }
    rcopy(h->a + i * R, last, R);
}

/* out = n * step, word by word (n >= 0); -1 on overflow */
static inline int wait_bound(i64 *out, const i64 *step, i64 n, int w) {
    for (int i = 0; i < w; i++) {
        if (__builtin_mul_overflow(step[i], n, &out[i])) return -1;
    }
    return 0;
}

/* ---- table: one goal under one ranking ------------------------------------------------ */
typedef struct {
    PyObject *graph; /* owned reference: keeps the Graph (and its encoded steps) alive */
    const Graph *g;
    int size, W, ccpos, goal;
    i64 *h;           /* size * W, encoded; h[v*W] < 0: v cannot reach the goal */
    const i64 *emove; /* the graph's encoded cost of entering each cell (size * W) */
    const i64 *ewait; /* ... and of waiting at it */
    i64 mstep[MAXW];  /* the least encoded step cost of any successor (lexicographic) */
} Table;

static void table_free(PyObject *cap) {
    Table *t = (Table *)PyCapsule_GetPointer(cap, "mrcussp.table");
    if (!t) return;
    Py_XDECREF(t->graph);
    free(t->h);
    free(t);
}

/* tiers (width words) -> encoded key (W words, conflict word at ccpos = 0) */
static inline void encode(i64 *out, const i64 *tiers, int width, int ccpos) {
    int j = 0;
    for (int i = 0; i <= width; i++) out[i] = (i == ccpos) ? 0 : tiers[j++];
}

/* the graph's encoded step costs under one ranking, made once; -1 on memory error */
static int graph_encoded(Graph *g, int relaxed) {
    if (g->emove[relaxed]) return 0;
    const int w = g->width, W = w + 1, ccpos = relaxed ? w - 1 : w;
    i64 *em = (i64 *)malloc((size_t)g->size * W * sizeof(i64));
    i64 *ew = (i64 *)malloc((size_t)g->size * W * sizeof(i64));
    if (!em || !ew) {
        free(em);
        free(ew);
        return -1;
    }
    for (int v = 0; v < g->size; v++) {
        encode(em + (size_t)v * W, g->move + (size_t)v * w, w, ccpos);
        encode(ew + (size_t)v * W, g->wait + (size_t)v * w, w, ccpos);
    }
    g->emove[relaxed] = em;
    g->ewait[relaxed] = ew;
    return 0;
}

/* breadth first from goal: hops[v] moves to the goal (-1: unreachable); 0 or -1 (memory) */
static int bfs(const Graph *g, int goal, int *hops) {
    int *queue = (int *)malloc(g->size * sizeof(int));
    if (!queue) return -1;
    for (int v = 0; v < g->size; v++) hops[v] = -1;
    int head = 0, tail = 0;
    hops[goal] = 0;
    queue[tail++] = goal;
    while (head < tail) {
        const int u = queue[head++];
        for (int k = g->off[u]; k < g->off[u + 1]; k++) {
            const int p = g->nbr[k];
            if (hops[p] < 0) {
                hops[p] = hops[u] + 1;
                queue[tail++] = p;
            }
        }
    }
    free(queue);
    return 0;
}

/* backward Dijkstra from goal: dist (size*width tiers), dist[v*width] = -1 unreachable.
   Where every cell with a neighbour costs the same to enter (g->uniform), the cost-to-go
   is the number of moves times that cost, what the Dijkstra finds: a breadth-first search
   computes it. 0, or -1 with an exception set */
static int dijkstra(const Graph *g, int goal, i64 *dist) {
    int w = g->width;
    for (int i = 0; i < g->size * w; i++) dist[i] = -1;
    if (g->uniform) {
        int *hops = (int *)malloc(g->size * sizeof(int));
        if (!hops || bfs(g, goal, hops) < 0) {
            free(hops);
            PyErr_NoMemory();
            return -1;
        }
        for (int v = 0; v < g->size; v++) {
            if (hops[v] < 0) continue;
            if (wait_bound(dist + (size_t)v * w, g->ustep, hops[v], w) < 0) {
                free(hops);
                PyErr_SetString(PyExc_OverflowError, "cost-to-go exceeds 64 bits in a tier");
                return -1;
            }
        }
        free(hops);
        return 0;
    }
    Heap hp;
    /* record: d (w words), u */
    if (heap_init(&hp, w + 1, w + 1) < 0) {
        PyErr_NoMemory();
        return -1;
    }
    i64 rec[MAXW + 1], nd[MAXW];
    memset(dist + (size_t)goal * w, 0, w * sizeof(i64));
    memset(rec, 0, sizeof(rec));
    rec[w] = goal;
    if (heap_push(&hp, rec) < 0) goto nomem;
    while (hp.n) {
        heap_pop(&hp, rec);
        int u = (int)rec[w];
        if (vcmp(rec, dist + (size_t)u * w, w) != 0) continue;
        if (vadd(nd, rec, g->move + (size_t)u * w, w) < 0) goto overflow;
        for (int k = g->off[u]; k < g->off[u + 1]; k++) {
            int p = g->nbr[k];
            i64 *dp = dist + (size_t)p * w;
            if (dp[0] < 0 || vcmp(nd, dp, w) < 0) {
                memcpy(dp, nd, w * sizeof(i64));
                memcpy(rec, nd, w * sizeof(i64));
                rec[w] = p;
                if (heap_push(&hp, rec) < 0) goto nomem;
            }
        }
    }
    free(hp.a);
    return 0;
nomem:
    free(hp.a);
    PyErr_NoMemory();
    return -1;
overflow:
    free(hp.a);
    PyErr_SetString(PyExc_OverflowError, "cost-to-go exceeds 64 bits in a tier");
    return -1;
}

/* table(graph, goal, relaxed): the goal's cost-to-go h per cell; LA* takes the successors
   of a cell from the graph (its neighbours in order, then the wait, the cells that cannot
   reach the goal left out) and their step costs from the graph's encoded steps */
static PyObject *k_table(PyObject *self, PyObject *args) {
    PyObject *gcap;
    int goal, relaxed;
    if (!PyArg_ParseTuple(args, "Oip", &gcap, &goal, &relaxed)) return NULL;
    Graph *g = (Graph *)PyCapsule_GetPointer(gcap, "mrcussp.graph");
    if (!g) return NULL;
    if (goal < 0 || goal >= g->size) {
        PyErr_SetString(PyExc_ValueError, "table: goal out of range");
        return NULL;
    }
    int w = g->width, W = w + 1, size = g->size;
    if (relaxed && w < 2) {
        PyErr_SetString(PyExc_ValueError, "table: a relaxed ranking needs two tiers");
        return NULL;
    }
    int ccpos = relaxed ? w - 1 : w;
    if (graph_encoded(g, relaxed) < 0) return PyErr_NoMemory();
    Table *t = (Table *)calloc(1, sizeof(Table));
    i64 *dist = (i64 *)malloc((size_t)size * w * sizeof(i64));
    if (t) t->h = (i64 *)malloc((size_t)size * W * sizeof(i64));
    if (!t || !dist || !t->h) {
        if (t) free(t->h);
        free(t);
        free(dist);
        return PyErr_NoMemory();
    }
    if (dijkstra(g, goal, dist) < 0) {
        free(t->h);
        free(t);
        free(dist);
        return NULL;
    }
    t->g = g;
    t->size = size;
    t->W = W;
    t->ccpos = ccpos;
    t->goal = goal;
    t->emove = g->emove[relaxed];
    t->ewait = g->ewait[relaxed];
    for (int v = 0; v < size; v++) {
        if (dist[(size_t)v * w] < 0) {
            for (int i = 0; i < W; i++) t->h[(size_t)v * W + i] = -1;
        } else {
            encode(t->h + (size_t)v * W, dist + (size_t)v * w, w, ccpos);
        }
    }
    free(dist);
    /* the cheapest step, for the wait-aware bound of plan(): every step toward the goal
       costs at least the least action of the goal's component (graph_cells) */
    encode(t->mstep, g->cmin + (size_t)g->comp[goal] * w, w, ccpos);
    Py_INCREF(gcap);
    t->graph = gcap;
    PyObject *cap = PyCapsule_New(t, "mrcussp.table", table_free);
    if (!cap) {
        Py_DECREF(gcap);
        t->graph = NULL;
        free(t->h);
        free(t);
    }
    return cap;
}

/* heuristic(table) -> tuple of per-cell tier tuples (None: unreachable); for tests */
static PyObject *k_heuristic(PyObject *self, PyObject *cap) {
    Table *t = (Table *)PyCapsule_GetPointer(cap, "mrcussp.table");
    if (!t) return NULL;
    PyObject *out = PyTuple_New(t->size);
    if (!out) return NULL;
    for (int v = 0; v < t->size; v++) {
        const i64 *hv = t->h + (size_t)v * t->W;
        PyObject *item;
        if (hv[0] < 0) {
            item = Py_NewRef(Py_None);
        } else {
            item = PyTuple_New(t->W - 1);
            if (!item) goto fail;
            int j = 0;
            for (int i = 0; i < t->W; i++) {
                if (i == t->ccpos) continue;
                PyObject *x = PyLong_FromLongLong(hv[i]);
                if (!x) {
                    Py_DECREF(item);
                    goto fail;
                }
                PyTuple_SET_ITEM(item, j++, x);
            }
        }
        PyTuple_SET_ITEM(out, v, item);
    }
    return out;
fail:
    Py_DECREF(out);
    return NULL;
}

/* least_step(table) -> the tiers of the least step cost of any successor (what
   planner.lastar.LowLevelEnv.least_step is to the Python search); for tests */
static PyObject *k_least_step(PyObject *self, PyObject *cap) {
    Table *t = (Table *)PyCapsule_GetPointer(cap, "mrcussp.table");
    if (!t) return NULL;
    PyObject *out = PyTuple_New(t->W - 1);
    if (!out) return NULL;
    for (int i = 0, j = 0; i < t->W; i++) {
        if (i == t->ccpos) continue;
        PyObject *x = PyLong_FromLongLong(t->mstep[i]);
        if (!x) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, j++, x);
    }
    return out;
}

/* packed(table, bits) -> list of Python ints: the Packing's integer of each cell's h (None:
 * unreachable), sum(tier_r << bits * (width - 1 - r)); what planner.lastar.backward_dijkstra
 * returns for the same goal */
static PyObject *k_packed(PyObject *self, PyObject *args) {
    PyObject *cap;
    int bits;
    if (!PyArg_ParseTuple(args, "Oi", &cap, &bits)) return NULL;
    Table *t = (Table *)PyCapsule_GetPointer(cap, "mrcussp.table");
    if (!t) return NULL;
    if (bits < 1) {
        PyErr_SetString(PyExc_ValueError, "packed: bits must be positive");
        return NULL;
    }
    const int width = t->W - 1;
    const int small = (long long)bits * width <= 62;
    PyObject *shift = PyLong_FromLong(bits);
    PyObject *out = PyList_New(t->size);
    if (!shift || !out) goto fail;
    for (int v = 0; v < t->size; v++) {
        const i64 *hv = t->h + (size_t)v * t->W;
        PyObject *item = NULL;
        if (hv[0] < 0) {
            item = Py_NewRef(Py_None);
        } else if (small) {
            i64 acc = 0;
            for (int i = 0; i < t->W; i++) {
                if (i == t->ccpos) continue;
                if (hv[i] >> bits) {
                    PyErr_SetString(PyExc_OverflowError, "packed: a tier exceeds its bits");
                    goto fail;
                }
                acc = (acc << bits) | hv[i];
            }
            item = PyLong_FromLongLong(acc);
        } else {
            item = PyLong_FromLong(0);
            for (int i = 0; item && i < t->W; i++) {
                if (i == t->ccpos) continue;
                PyObject *x = PyLong_FromLongLong(hv[i]);
                PyObject *sh = x ? PyNumber_Lshift(item, shift) : NULL;
                PyObject *sum = sh ? PyNumber_Add(sh, x) : NULL;
                Py_XDECREF(x);
                Py_XDECREF(sh);
                Py_DECREF(item);
                item = sum;
            }
        }
        if (!item) goto fail;
        PyList_SET_ITEM(out, v, item);
    }
    Py_DECREF(shift);
    return out;
fail:
    Py_XDECREF(shift);
    Py_XDECREF(out);
    return NULL;
}

/* ---- LA* ------------------------------------------------------------------------------ */
/* heap record: f (W), h (W), seq | cell, t, key */
#define R_SEQ(W) (2 * (W))
#define R_CELL(W) (2 * (W) + 1)
#define R_T(W) (2 * (W) + 2)
#define R_KEY(W) (2 * (W) + 3)

/* ---- the state index: state key -> state number ------------------------------------
 * A search numbers the states it reaches. Their keys t' * size + v have t' <= t_stat, so
 * they lie below (t_stat + 1) * size. When that fits SCRATCH_MAX the index is one dense
 * array shared by every search, whose slots count only when they carry the search's
 * generation (nothing is cleared between searches, and the states of neighbouring cells
 * sit side by side); otherwise, and while a search that called back into Python holds the
 * array, a hash map. */
typedef struct {
    uint32_t gen;
    int32_t idx;
} Slot;

#define SCRATCH_MAX ((size_t)1 << 21) /* slots (16 MiB) */
static Slot *scratch;
static size_t scratch_n;
static uint32_t scratch_gen;
static int scratch_busy;

typedef struct {
    /* own copies of the constraint sets and parked cells that came as Python objects; a
       KeyCounts is read in place (vx, ed, rg, tp point at the map actually read) */
    Map vertex, edge, ranges, tparked, best;
    const Map *vx, *ed, *rg, *tp;
    Slot *slots; /* the dense state index (NULL: best is the index) */
    uint32_t gen;
    i64 *g;      /* per state index: g (W words) */
    i64 *parent; /* per state index: parent key (-1: start) */
    size_t nstates, capstates;
    Heap heap;
} Work;

/* open the state index for keys below need; -1 on memory error */
static int index_open(Work *k, long long t_stat, int size) {
    size_t need = (size_t)(t_stat + 1) * (size_t)size;
    if (!scratch_busy && t_stat < (long long)SCRATCH_MAX && need <= SCRATCH_MAX) {
        if (need > scratch_n) {
            size_t n = scratch_n ? scratch_n : 4096;
            while (n < need) n *= 2;
            Slot *a = (Slot *)realloc(scratch, n * sizeof(Slot));
            if (a) {
                memset(a + scratch_n, 0, (n - scratch_n) * sizeof(Slot));
                scratch = a;
                scratch_n = n;
            }
        }
        if (need <= scratch_n) {
            if (++scratch_gen == 0) { /* wrapped: no slot may look current */
                memset(scratch, 0, scratch_n * sizeof(Slot));
                scratch_gen = 1;
            }
            scratch_busy = 1;
            k->slots = scratch;
            k->gen = scratch_gen;
            return 0;
        }
    }
    return map_init(&k->best, 64);
}

/* the state number of key (-1: not reached) */
static inline i64 index_get(const Work *k, i64 key) {
    if (k->slots) {
        const Slot *s = &k->slots[key];
        return s->gen == k->gen ? s->idx : -1;
    }
    i64 *p = map_find(&k->best, key);
    return p ? *p : -1;
}

static inline int index_put(Work *k, i64 key, i64 idx) {
    if (k->slots) {
        k->slots[key].gen = k->gen;
        k->slots[key].idx = (int32_t)idx;
        return 0;
    }
    return map_put(&k->best, key, idx);
}

static void work_free(Work *k) {
    map_free(&k->vertex);
    map_free(&k->edge);
    map_free(&k->ranges);
    map_free(&k->tparked);
    map_free(&k->best);
    if (k->slots) scratch_busy = 0;
    free(k->g);
    free(k->parent);
    free(k->heap.a);
}

/* a new state: its index, or -1 on memory error */
static i64 new_state(Work *k, int W, const i64 *g, i64 parent) {
    if (k->nstates >= INT32_MAX) return -1; /* the dense index holds 31-bit numbers */
    if (k->nstates == k->capstates) {
        size_t nc = k->capstates ? 2 * k->capstates : 128;
        i64 *ng = (i64 *)realloc(k->g, nc * W * sizeof(i64));
        if (!ng) return -1;
        k->g = ng;
        i64 *np = (i64 *)realloc(k->parent, nc * sizeof(i64));
        if (!np) return -1;
        k->parent = np;
        k->capstates = nc;
    }
    size_t i = k->nstates++;
    memcpy(k->g + i * W, g, W * sizeof(i64));
    k->parent[i] = parent;
    return (i64)i;
}

/* *use = the map of a KeyCounts, read in place, or of a copy of any other dict or
   iterable of ints, made into own */
static int map_view(Map *own, const Map **use, PyObject *obj) {
    if (KeyCounts_Check(obj)) {
        *use = &((KeyCounts *)obj)->m;
        return 0;
    }
    *use = own;
    return map_from(own, obj);
}

static PyObject *reconstruct(Work *k, i64 key, int size, i64 t_end) {
    /* count first, then fill from the end */
    Py_ssize_t n = 0;
    for (i64 q = key; q >= 0; n++) {
        q = k->parent[index_get(k, q)];
    }
    if (n != t_end + 1) {
        PyErr_Format(PyExc_AssertionError, "path of %zd cells ends at time %lld", n,
                     (long long)t_end);
        return NULL;
    }
    PyObject *cells = PyTuple_New(n);
    if (!cells) return NULL;
    Py_ssize_t i = n;
    for (i64 q = key; q >= 0;) {
        PyObject *c = PyLong_FromLongLong(q % size);
        if (!c) {
            Py_DECREF(cells);
            return NULL;
        }
        PyTuple_SET_ITEM(cells, --i, c);
        q = k->parent[index_get(k, q)];
    }
    return cells;
}

/*
 * plan(table, start, vertex, edge, ranges, min_finish, goal_vertex_last, last_c,
 *      tvertex, tedge, tparked, tlast, t_stat, horizon, charge, check_every[, limit])
 * -> None when the search does not start (start cannot reach the goal, or is forbidden at
 *    time 0), else (cells | None, cost tiers | None, conflicts, uncharged expansions, pruned)
 * limit: None, or cost tiers (highest first) of an exact-ranking table: only paths costing
 * less are sought (states with f >= limit are not generated)
 */
static PyObject *k_plan(PyObject *self, PyObject *args) {
    PyObject *tcap, *o_vertex, *o_edge, *o_ranges, *o_tv, *o_te, *o_tp, *charge;
    PyObject *o_limit = Py_None;
    int start;
    long long min_finish, goal_vlast, last_c, tlast, t_stat, horizon, check_every;
    if (!PyArg_ParseTuple(args, "OiOOOLLLOOOLLLOL|O", &tcap, &start, &o_vertex, &o_edge,
                          &o_ranges, &min_finish, &goal_vlast, &last_c, &o_tv, &o_te, &o_tp,
                          &tlast, &t_stat, &horizon, &charge, &check_every, &o_limit))
        return NULL;
    Table *T = (Table *)PyCapsule_GetPointer(tcap, "mrcussp.table");
    if (!T) return NULL;
    const int W = T->W, size = T->size, goal = T->goal, ccpos = T->ccpos;
    const Graph *G = T->g;
    /* the cost limit, encoded with a zero conflict word: f >= lim  <=>  cost >= limit */
    i64 lim[MAXW];
    const int has_limit = o_limit != Py_None;
    if (has_limit) {
        if (ccpos != W - 1 || !PyTuple_Check(o_limit) || PyTuple_GET_SIZE(o_limit) != W - 1) {
            PyErr_SetString(PyExc_ValueError, "plan: limit must be the tiers of an exact table");
            return NULL;
        }
        for (int i = 0; i < W - 1; i++) {
            lim[i] = PyLong_AsLongLong(PyTuple_GET_ITEM(o_limit, i));
            if (lim[i] == -1 && PyErr_Occurred()) return NULL;
        }
        lim[W - 1] = 0;
    }
    if (start < 0 || start >= size) {
        PyErr_SetString(PyExc_ValueError, "plan: start out of range");
        return NULL;
    }
    if (check_every < 1) {
        PyErr_SetString(PyExc_ValueError, "plan: check_every must be positive");
        return NULL;
    }
    if (t_stat < 0) {
        PyErr_SetString(PyExc_ValueError, "plan: t_stat must be non-negative");
        return NULL;
    }
    if (T->h[(size_t)start * W] < 0) Py_RETURN_NONE;
    Work k;
    memset(&k, 0, sizeof(k));
    PyObject *result = NULL;
    if (map_view(&k.ranges, &k.rg, o_ranges) < 0) goto done;
    i64 *rs = map_find(k.rg, start);
    if (rs && *rs <= 0) {
        result = Py_NewRef(Py_None);
        goto done;
    }
    const int use_table = tlast >= 0;
    if (map_view(&k.vertex, &k.vx, o_vertex) < 0 || map_view(&k.edge, &k.ed, o_edge) < 0)
        goto done;
    /* the table's vertex and edge counts are looked up in place (they are large and a
       search reads few of them); its parked cells, one per other robot, are copied
       unless they are a KeyCounts */
    if (use_table) {
        if (!(PyDict_Check(o_tv) || KeyCounts_Check(o_tv)) ||
            !(PyDict_Check(o_te) || KeyCounts_Check(o_te))) {
            PyErr_SetString(PyExc_TypeError, "plan: the table's counts must be dicts");
            goto done;
        }
        if (map_view(&k.tparked, &k.tp, o_tp) < 0) goto done;
    }
    if (index_open(&k, t_stat, size) < 0 || heap_init(&k.heap, 2 * W + 4, 2 * W + 1) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    const int has_ranges = k.rg->n > 0;
    /* the edge constraints' presence bits per (t, cell left), when they keep them */
    const Map *epre = NULL;
    if (KeyCounts_Check(o_edge) && ((KeyCounts *)o_edge)->prefix == size)
        epre = &((KeyCounts *)o_edge)->pre;
    const int goal_blocked = map_find(k.rg, goal) != NULL;
    i64 zero[MAXW], one[MAXW];
    memset(zero, 0, sizeof(zero));
    memset(one, 0, sizeof(one));
    one[ccpos] = 1;
    i64 rec[2 * MAXW + 4], nrec[2 * MAXW + 4], gcc[MAXW], ngcc[MAXW], tmp[MAXW];
    if (new_state(&k, W, zero, -1) < 0 || index_put(&k, start, 0) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    /* wait-aware bound: no parking before t_park, so a state (u, t) with t < t_park has
       at least t_park - t steps to go, each costing at least mstep; the heuristic is
       max(h(u), (t_park - t) mstep), consistent as a maximum of two consistent bounds
       (planner/lastar.py, plan_single_python) */
    i64 t_park = (min_finish > goal_vlast ? min_finish : goal_vlast) + 1;
    if (goal_blocked || t_park < 0) t_park = 0;
    if (t_park > t_stat) t_park = t_stat;
    i64 hw[MAXW];
    const i64 *h0 = T->h + (size_t)start * W;
    if (t_park > 0) {
        if (wait_bound(hw, T->mstep, t_park, W) < 0) goto overflow;
        if (vcmp(hw, h0, W) > 0) h0 = hw;
    }
    if (has_limit && vcmp(h0, lim, W) >= 0) { /* no path below the limit: none at all */
        result = Py_BuildValue("(OOLLO)", Py_None, Py_None, 0LL, 0LL, Py_False);
        goto done;
    }
    memcpy(rec, h0, W * sizeof(i64));
    memcpy(rec + W, h0, W * sizeof(i64));
    rec[R_SEQ(W)] = 0;
    rec[R_CELL(W)] = start;
    rec[R_T(W)] = 0;
    rec[R_KEY(W)] = start;
    if (heap_push(&k.heap, rec) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    i64 seq = 1, expanded = 0;
    int pruned = 0;
    while (k.heap.n) {
        heap_pop(&k.heap, rec);
        const i64 v = rec[R_CELL(W)], t = rec[R_T(W)], key = rec[R_KEY(W)];
        if (v < 0) { /* the parked terminal: done */
            PyObject *cells = reconstruct(&k, key, size, t);
            if (!cells) goto done;
            PyObject *tiers = PyTuple_New(W - 1);
            if (!tiers) {
                Py_DECREF(cells);
                goto done;
            }
            int j = 0;
            for (int i = 0; i < W; i++) {
                if (i == ccpos) continue;
                PyTuple_SET_ITEM(tiers, j++, PyLong_FromLongLong(rec[i]));
            }
            result = Py_BuildValue("(NNLLO)", cells, tiers, (long long)rec[ccpos],
                                   (long long)expanded, pruned ? Py_True : Py_False);
            goto done;
        }
        for (int i = 0; i < W; i++) gcc[i] = rec[i] - rec[W + i];
        i64 idx = index_get(&k, key);
        if (vcmp(k.g + (size_t)idx * W, gcc, W) != 0) continue;
        expanded++;
        if (charge != Py_None && expanded % check_every == 0) {
            PyObject *r = PyObject_CallFunction(charge, "L", check_every);
            if (!r) goto done;
            Py_DECREF(r);
            expanded = 0;
        }
        if (v == goal && !goal_blocked && t > min_finish && t > goal_vlast) {
            /* may park for good at the goal: later visits of others are conflicts */
            memcpy(nrec, gcc, W * sizeof(i64));
            if (use_table) {
                i64 extra = 0, c;
                for (i64 tt = t + 1; tt <= tlast; tt++) {
                    if (counts_get0(o_tv, tt * size + goal, &c) < 0) goto done;
                    extra += c;
                }
                if (__builtin_add_overflow(nrec[ccpos], extra, &nrec[ccpos])) goto overflow;
            }
            memset(nrec + W, 0, W * sizeof(i64));
            nrec[R_SEQ(W)] = seq++;
            nrec[R_CELL(W)] = -1;
            nrec[R_T(W)] = t;
            nrec[R_KEY(W)] = key;
            if (heap_push(&k.heap, nrec) < 0) goto nomem;
        }
        const i64 nt = t + 1;
        if (nt == horizon + 1) {
            pruned = 1;
            continue;
        }
        const i64 kt = (nt < t_stat ? nt : t_stat) * size;
        const i64 base_e = t * size;
        const int constrained = nt <= last_c;
        const int edges_here = constrained && (!epre || map_has(epre, base_e + v));
        /* successors: the neighbours in the grid's order, then the wait; cells that
           cannot reach the goal left out (none do, next to a cell that can) */
        const int deg = G->off[v + 1] - G->off[v];
        const int *nbv = G->nbr + G->off[v];
        for (int s = 0; s <= deg; s++) {
            const int u = s < deg ? nbv[s] : (int)v;
            const i64 *hu = T->h + (size_t)u * W;
            if (hu[0] < 0) continue;
            if (constrained &&
                (map_has(k.vx, nt * size + u) ||
                 (edges_here && map_has(k.ed, (base_e + v) * size + u))))
                continue;
            if (has_ranges) {
                i64 *r = map_find(k.rg, u);
                if (r && nt >= *r) continue;
            }
            const i64 *step = s < deg ? T->emove + (size_t)u * W : T->ewait + (size_t)v * W;
            if (vadd(ngcc, gcc, step, W) < 0) goto overflow;
            if (use_table) {
                /* keys past the table's last time are absent: skip the lookups */
                i64 c = 0, e = 0;
                if (nt <= tlast && counts_get0(o_tv, nt * size + u, &c) < 0) goto done;
                i64 *p = map_find(k.tp, u);
                if (p && nt > *p) c += 1;
                if (u != v && t <= tlast) {
                    if (counts_get0(o_te, (base_e + u) * size + v, &e) < 0) goto done;
                    c += e;
                }
                if (__builtin_add_overflow(ngcc[ccpos], c, &ngcc[ccpos])) goto overflow;
            }
            if (nt < t_park) {
                if (wait_bound(hw, T->mstep, t_park - nt, W) < 0) goto overflow;
                if (vcmp(hw, hu, W) > 0) hu = hw;
            }
            if (vadd(tmp, ngcc, hu, W) < 0) goto overflow;
            if (has_limit && vcmp(tmp, lim, W) >= 0) continue;
            const i64 nkey = kt + u;
            const i64 old = index_get(&k, nkey);
            if (old >= 0) {
                if (vcmp(k.g + (size_t)old * W, ngcc, W) <= 0) continue;
                memcpy(k.g + (size_t)old * W, ngcc, W * sizeof(i64));
                k.parent[old] = key;
            } else {
                i64 ix = new_state(&k, W, ngcc, key);
                if (ix < 0 || index_put(&k, nkey, ix) < 0) goto nomem;
            }
            memcpy(nrec, tmp, W * sizeof(i64));
            memcpy(nrec + W, hu, W * sizeof(i64));
            nrec[R_SEQ(W)] = seq++;
            nrec[R_CELL(W)] = u;
            nrec[R_T(W)] = nt;
            nrec[R_KEY(W)] = nkey;
            if (heap_push(&k.heap, nrec) < 0) goto nomem;
        }
    }
    result = Py_BuildValue("(OOLLO)", Py_None, Py_None, 0LL, (long long)expanded,
                           pruned ? Py_True : Py_False);
    goto done;
nomem:
    PyErr_NoMemory();
    goto done;
overflow:
    PyErr_SetString(PyExc_OverflowError, "LA* key exceeds 64 bits in a field");
done:
    work_free(&k);
    return result;
}

static PyMethodDef methods[] = {
    {"graph", k_graph, METH_VARARGS, "graph(passable, cols, move, wait, width) -> capsule"},
    {"neighbors", k_neighbors, METH_O, "neighbors(graph) -> per-cell neighbour tuples"},
    {"steps", k_steps, METH_VARARGS, "steps(passable, cols, target, banned) -> moves to target"},
    {"table", k_table, METH_VARARGS, "table(graph, goal, relaxed) -> capsule"},
    {"heuristic", k_heuristic, METH_O, "heuristic(table) -> per-cell cost-to-go tiers"},
    {"least_step", k_least_step, METH_O, "least_step(table) -> tiers of the least step"},
    {"packed", k_packed, METH_VARARGS, "packed(table, bits) -> per-cell packed cost-to-go"},
    {"plan", k_plan, METH_VARARGS, "LA* on one table (see planner/_kernel/__init__.py)"},
    {"count", k_count, METH_VARARGS,
     "count(vertex, edge, path, size, sign, reverse): a path's counts into two KeyCounts"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "planner._kernel._lastar",
    "Compiled LA* (planner.lastar); see planner/_kernel/__init__.py.", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__lastar(void) {
    if (PyType_Ready(&KeyCountsType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    if (PyModule_AddObjectRef(m, "KeyCounts", (PyObject *)&KeyCountsType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
