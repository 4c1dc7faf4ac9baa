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
