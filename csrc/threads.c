/**
 * threads.c: the thread setting of a simulation (see threads.h).
 *
 * A simulation has no field of its own for it, so the setting lives in each
 * ringplug state attached to it (integrator, contacts, gravity);
 * rp_sim_set_threads writes it into all of them.  Nothing here is global.
 *
 * Fork: GNU libgomp keeps its thread pool across fork() but not its threads,
 * so a child whose parent ran a parallel region would wait for ever in its
 * first one.  A forked child (multiprocessing, Dask's nanny) therefore runs
 * single-threaded: the pid that first resolved a thread count > 1 is compared
 * with getpid() (a process-wide fact, not a setting shared between
 * simulations).
 */
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "ringplug.h"
#include "threads.h"

int* rp_integrator_threads_slot(struct reb_simulation* r);            /* hill.c */
int* rp_contacts_threads_slot(struct reb_simulation* r, struct rebx_force* f);   /* contact.c */
int* rp_gravity_threads_slot(struct reb_simulation* r, struct rebx_force* f);    /* gravity.c */

int rp_openmp_enabled(void){
#ifdef RP_OPENMP
    return 1;
#else
    return 0;
#endif
}

#ifdef RP_OPENMP
/* Pid of the process whose libgomp pool ringplug may use (0: none yet). */
static pid_t rp_pool_pid = 0;
#endif

int rp_threads_resolve(int setting){
#ifdef RP_OPENMP
    int n = setting;
    if (n <= 0){
        /* Read now, not at library load, so a process may set it late; the first
         * entry of a nested list ("4,2"); unparsable: OpenMP's own reading. */
        const char* env = getenv("OMP_NUM_THREADS");
        n = 1;
        if (env != NULL && env[0] != '\0'){
            char* end = NULL;
            const long v = strtol(env, &end, 10);
            n = (end != env && v > 0 && v <= 1024) ? (int)v : omp_get_max_threads();
        }
    }
    if (n <= 1) return 1;
    const pid_t me = getpid();
    if (rp_pool_pid == 0) rp_pool_pid = me;
    else if (rp_pool_pid != me) return 1;   /* a forked child: see the head comment */
    return n;
#else
    (void)setting;
    return 1;
#endif
}

/* Threads the loops of simulation r will use: its integrator's setting if it
 * is one of ringplug's, else its first ringplug force's, resolved. */
int rp_sim_threads(struct reb_simulation* r){
    int* slot = r ? rp_integrator_threads_slot(r) : NULL;
    if (slot == NULL && r != NULL && r->extras != NULL){
        const struct rebx_extras* rebx = r->extras;
        for (const struct rebx_node* nd = rebx->additional_forces; nd && !slot; nd = nd->next){
            struct rebx_force* f = nd->object;
            if (f == NULL) continue;
            slot = rp_contacts_threads_slot(r, f);
            if (slot == NULL) slot = rp_gravity_threads_slot(r, f);
        }
    }
    return rp_threads_resolve(slot ? *slot : 0);
}

/* Set the thread setting (>= 0, 0: the default) of every ringplug state of r.
 * Returns how many states were set, or -1 for a negative setting. */
int rp_sim_set_threads(struct reb_simulation* r, int threads){
    if (r == NULL || threads < 0) return -1;
    int n = 0;
    int* slot = rp_integrator_threads_slot(r);
    if (slot){
        *slot = threads;
        n++;
    }
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return n;
    for (const struct rebx_node* nd = rebx->additional_forces; nd; nd = nd->next){
        struct rebx_force* f = nd->object;
        if (f == NULL) continue;
        slot = rp_contacts_threads_slot(r, f);
        if (slot == NULL) slot = rp_gravity_threads_slot(r, f);
        if (slot){
            *slot = threads;
            n++;
        }
    }
    return n;
}

/* ------------------------------------------------------------ rp_split --- */

static void rp_split_static(struct rp_split* s, size_t n, int team){
    s->n = n;
    s->team = team;
    const size_t q = n/(size_t)team, rem = n%(size_t)team;
    for (int t = 0; t <= team; t++){
        const size_t u = (size_t)t;
        s->bound[t] = u*q + (u < rem ? u : rem);
        if (t < team) s->rate[t] = 0.;
    }
}

void rp_split_begin(struct rp_split* s, size_t n, int nt){
    if (s == NULL) return;
    if (nt < 2 || nt > RP_SPLIT_MAX){
        s->n = 0;   /* the loops split statically */
        s->team = 0;
        return;
    }
    if (s->n != n || s->team != nt){
        rp_split_static(s, n, nt);
        s->held = 0;
    }
    for (int t = 0; t < nt; t++) s->work[t] = 0.;
}

void rp_split_update(struct rp_split* s){
    if (s == NULL || s->n == 0 || s->team < 2 || s->held) return;
    const int team = s->team;
    const size_t n = s->n;
    double sum = 0.;
    for (int t = 0; t < team; t++){
        const double items = (double)(s->bound[t + 1] - s->bound[t]);
        const double w = s->work[t];
        /* a thread without work or time measured keeps its rate */
        if (items > 0. && w > 0.){
            const double r = items/w;
            s->rate[t] = s->rate[t] > 0. ? s->rate[t] + 0.125*(r - s->rate[t]) : r;
        }
        if (!(s->rate[t] > 0.)) return;   /* not every thread measured yet */
        sum += s->rate[t];
    }
    /* chunks proportional to the rates, bounds on multiples of RP_SPLIT_ALIGN,
     * each chunk at least one of them (when n allows) */
    const size_t a = RP_SPLIT_ALIGN, min_chunk = n >= (size_t)team*a ? a : 0;
    double acc = 0.;
    size_t prev = 0;
    for (int t = 1; t < team; t++){
        acc += s->rate[t - 1];
        size_t b = (size_t)(acc/sum*(double)n/(double)a + 0.5)*a;
        const size_t lo = prev + min_chunk, hi = n - (size_t)(team - t)*min_chunk;
        b = b < lo ? lo : (b > hi ? hi : b);
        /* the rates are averages of noisy timings: a bound moves by two steps of
         * the alignment or more (or off the first, unaligned, static split) */
        const size_t old = s->bound[t];
        const size_t d = b > old ? b - old : old - b;
        if (d >= 2*a || old % a != 0) s->bound[t] = b;
        prev = s->bound[t];
    }
}

/* For tests: the split's bounds after `steps` steps of n items on team threads whose
 * speeds (items per second) are speed[t], each step's work being its chunk over its
 * speed, from the static split; bounds_out gets team + 1 bounds.  Returns 0, or -1
 * for a team outside 2 .. RP_SPLIT_MAX or a speed not > 0. */
int rp_split_simulate(size_t n, int team, const double* speed, int steps, size_t* bounds_out){
    if (team < 2 || team > RP_SPLIT_MAX) return -1;
    for (int t = 0; t < team; t++) if (!(speed[t] > 0.)) return -1;
    struct rp_split s;
    memset(&s, 0, sizeof s);
    for (int k = 0; k < steps; k++){
        rp_split_begin(&s, n, team);
        for (int t = 0; t < team; t++){
            s.work[t] = (double)(s.bound[t + 1] - s.bound[t])/speed[t];
        }
        rp_split_update(&s);
    }
    if (steps <= 0) rp_split_begin(&s, n, team);
    for (int t = 0; t <= team; t++) bounds_out[t] = s.bound[t];
    return 0;
}
