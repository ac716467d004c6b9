/* The master's communication-step loop in C (cosim/core/native_loop.py loads it).
 *
 * It makes exactly the FMI calls of the Python loop in cosim/core/master.py, in the same
 * order and with the same arguments, so a run gives the same numbers bit for bit: at each
 * communication point k every component's outputs go to row k of its record buffer (read
 * once until an input of a direct-feedthrough component changes), the links are resolved in
 * Gauss-Seidel or Jacobi order, the stop condition is checked on the complete row, and every
 * component steps from t_k = start + k h to t_k + h. No Python runs per step; an FMU's
 * logger callback runs only when the FMU reports an error.
 *
 * Compile with -ffp-contract=off (t_k must not become a fused multiply-add).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>

#define OK_OR_WARNING 1

typedef int (*get2_fn)(void *, const unsigned *, size_t, double *);
typedef int (*set2_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*get3_fn)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*set3_fn)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* One instantiated FMU: its instance, its version's get/set/step functions, its outputs. */
typedef struct {
    void *instance;
    int fmi;                    /* 2 or 3 */
    void *get, *set, *step;     /* fmi2GetReal/fmi3GetFloat64, ...SetReal/SetFloat64, DoStep */
    const unsigned *out_vr;     /* value references of the Real outputs */
    size_t nout;
    double *rec;                /* this component's first output in row 0 of the record */
    size_t stride;              /* values per row of the record (all components' outputs) */
    int feedthrough;            /* an output depends on an input */
    size_t base;                /* offset of the current row (set per point) */
    int fresh;                  /* the current row holds the outputs for the current inputs */
} lc_component;

/* All connections into one destination: one set call of n values. */
typedef struct {
    int dst;                    /* destination component */
    size_t n;
    const unsigned *vr;         /* its input value references */
    double *buf;                /* the n values */
    const int *src;             /* source component of each value */
    const size_t *index;        /* output index of each value in its source */
} lc_link;

/* Where a run ended and why. */
typedef struct {
    long recorded;              /* complete rows */
    int why;                    /* LC_* below */
    int comp;                   /* the component of an error or a terminate request */
    int call;                   /* 0 get, 1 set, 2 step */
    int fmi_status;
    double t;                   /* time of the point (error, stop condition) [s] */
    double value;               /* the watched output, LC_STOPPED */
} lc_result;

/* The settling event: the energy certificate's sublevel set reached (docs/certificates.md).
 * With Hd and theta_hat the outputs hd and th of component comp,
 *   W = Hd - hd_min + (theta_hat - theta)^2 inv2K < w_level,  Hd - hd_min < s_level  and
 *   th_low < theta_hat < th_high
 * at a recorded point t <= until ends the run (comp < 0: no such event). */
typedef struct {
    int comp;
    size_t hd, th;              /* output indices of Hd and theta_hat in comp */
    double hd_min, theta, inv2K, w_level, s_level, th_low, th_high, until;
} lc_settle;

enum { LC_RUNNING = 0, LC_DONE = 1, LC_STOPPED = 2, LC_TERMINATE = 3, LC_ERROR = 4,
       LC_SETTLED = 5 };
enum { CALL_GET = 0, CALL_SET = 1, CALL_STEP = 2 };

static int read_outputs(lc_component *c)
{
    if (c->fresh) return 0;
    double *row = c->rec + c->base;
    int s = c->fmi == 2 ? ((get2_fn)c->get)(c->instance, c->out_vr, c->nout, row)
                        : ((get3_fn)c->get)(c->instance, c->out_vr, c->nout, row, c->nout);
    if (s > OK_OR_WARNING) return s;
    c->fresh = 1;
    return 0;
}

static int gather(lc_component *cs, const lc_link *l, int *failed)
{
    for (size_t i = 0; i < l->n; i++) {
        lc_component *src = cs + l->src[i];
        int s = read_outputs(src);
        if (s) { *failed = l->src[i]; return s; }
        l->buf[i] = src->rec[src->base + l->index[i]];
    }
    return 0;
}

static int apply(lc_component *cs, const lc_link *l)
{
    lc_component *d = cs + l->dst;
    int s = d->fmi == 2 ? ((set2_fn)d->set)(d->instance, l->vr, l->n, l->buf)
                        : ((set3_fn)d->set)(d->instance, l->vr, l->n, l->buf, l->n);
    if (s > OK_OR_WARNING) return s;
    if (d->feedthrough) d->fresh = 0;
    return 0;
}

/* Every component steps from t to t + h, in order. Returns 0, or the failing status with
 * *who the component; an FMI 3.0 component that asks to end the simulation (with an OK or
 * warning status) stops the steps there: *terminate = 1, *who the component. */
static int step_all(lc_component *cs, int nc, double t, double h, int *who, int *terminate)
{
    for (int i = 0; i < nc; i++) {
        lc_component *c = cs + i;
        int s;
        if (c->fmi == 2) {
            s = ((step2_fn)c->step)(c->instance, t, h, 1);
        } else {
            bool event = false, quit = false, early = false;
            double last = 0.0;
            s = ((step3_fn)c->step)(c->instance, t, h, true, &event, &quit, &early, &last);
            if (quit && s <= OK_OR_WARNING) { *who = i; *terminate = 1; return 0; }
        }
        if (s > OK_OR_WARNING) { *who = i; return s; }
    }
    return 0;
}

static int fail(lc_result *r, int why, int comp, int call, int status, double t)
{
    r->why = why;
    r->comp = comp;
    r->call = call;
    r->fmi_status = status;
    r->t = t;
    return why;
}

/* Points k0 .. k1 - 1 (and n, the last, without a step): exchange, record, check, step.
 * ``watch_comp`` < 0: no stop condition; else |rec[watch_index]| > limit or not finite ends
 * the run. ``settle`` (NULL or comp < 0: none): its event, checked after the stop condition,
 * ends the run with LC_SETTLED (r->value: W). Returns r->why: LC_RUNNING (k1 reached),
 * LC_DONE (point n recorded), or why it ended; r->recorded counts the complete rows. */
int lc_run(lc_component *cs, int nc, const lc_link *links, int nl, int jacobi, double start,
           double h, long k0, long k1, long n, int watch_comp, size_t watch_index,
           double limit, const lc_settle *settle, lc_result *r)
{
    if (settle && settle->comp < 0) settle = NULL;
    r->why = LC_RUNNING;
    r->recorded = k0;
    for (long k = k0; k < k1 && k <= n; k++) {
        double t = start + (double)k * h;
        for (int i = 0; i < nc; i++) {
            cs[i].base = (size_t)k * cs[i].stride;
            cs[i].fresh = 0;
        }
        int s, who = -1;
        if (jacobi) {                           /* every output before any input changes */
            for (int i = 0; i < nc; i++)
                if ((s = read_outputs(cs + i))) return fail(r, LC_ERROR, i, CALL_GET, s, t);
            for (int j = 0; j < nl; j++)
                if ((s = gather(cs, links + j, &who)))
                    return fail(r, LC_ERROR, who, CALL_GET, s, t);
            for (int j = 0; j < nl; j++)
                if ((s = apply(cs, links + j)))
                    return fail(r, LC_ERROR, links[j].dst, CALL_SET, s, t);
        } else {                                /* each connection reads its source now */
            for (int j = 0; j < nl; j++) {
                if ((s = gather(cs, links + j, &who)))
                    return fail(r, LC_ERROR, who, CALL_GET, s, t);
                if ((s = apply(cs, links + j)))
                    return fail(r, LC_ERROR, links[j].dst, CALL_SET, s, t);
            }
            for (int i = 0; i < nc; i++)
                if ((s = read_outputs(cs + i))) return fail(r, LC_ERROR, i, CALL_GET, s, t);
        }
        r->recorded = k + 1;
        if (watch_comp >= 0) {
            double v = cs[watch_comp].rec[cs[watch_comp].base + watch_index];
            if (!(fabs(v) <= limit)) {
                r->value = v;
                return fail(r, LC_STOPPED, watch_comp, CALL_GET, 0, t);
            }
        }
        if (settle && t <= settle->until) {
            const lc_component *c = cs + settle->comp;
            double s = c->rec[c->base + settle->hd] - settle->hd_min;
            double e = c->rec[c->base + settle->th] - settle->theta;
            double w = s + e * e * settle->inv2K;
            double th = c->rec[c->base + settle->th];
            if (w < settle->w_level && s < settle->s_level && th > settle->th_low
                && th < settle->th_high) {
                r->value = w;
                return fail(r, LC_SETTLED, settle->comp, CALL_GET, 0, t);
            }
        }
        if (k == n) { r->why = LC_DONE; return LC_DONE; }
        int terminate = 0;
        s = step_all(cs, nc, t, h, &who, &terminate);
        if (terminate) return fail(r, LC_TERMINATE, who, CALL_STEP, s, t);
        if (s) return fail(r, LC_ERROR, who, CALL_STEP, s, t);
    }
    return LC_RUNNING;
}

/* The FMI floor: ``n`` steps of the links' get/set calls and a step of every component,
 * each output read once per step into row 0, no recording, no stop condition, no checks
 * beyond the statuses. Returns 0 or the first failing status. */
int lc_floor(lc_component *cs, int nc, const lc_link *links, int nl, double start, double h,
             long n)
{
    for (long k = 0; k < n; k++) {
        double t = start + (double)k * h;
        int s, who = -1;
        for (int i = 0; i < nc; i++) {
            cs[i].base = 0;
            cs[i].fresh = 0;
        }
        for (int j = 0; j < nl; j++) {
            if ((s = gather(cs, links + j, &who)) || (s = apply(cs, links + j))) return s;
        }
        int terminate = 0;
        if ((s = step_all(cs, nc, t, h, &who, &terminate))) return s;
    }
    return 0;
}
