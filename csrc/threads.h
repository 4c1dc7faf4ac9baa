/**
 * threads.h: how many OpenMP threads a ringplug loop may use.
 *
 * Every state that runs a threaded loop (the integrators of hill.c, the
 * contact and gravity forces) keeps its own thread setting, so two
 * simulations in one process never share one; set from Python by
 * ringplug.set_threads (rp_sim_set_threads, threads.c).  0 means "the
 * default": OMP_NUM_THREADS if it is set, else 1 thread (a process that runs
 * several simulations, a Dask worker, would otherwise start one thread per
 * core in each).  Built without OpenMP (RP_OPENMP undefined) everything runs
 * on one thread and the pragmas are ignored.
 *
 * Results do not depend on the thread count: loops either write only their
 * own particle's data, or reduce with max/min/bitwise operations (exact in
 * any order), or sum in a fixed order that does not depend on the threads
 * (chunks of fixed size, or a serial pass in particle order).
 */
#ifndef RP_THREADS_H
#define RP_THREADS_H

#include <stddef.h>

#ifdef RP_OPENMP
#include <omp.h>
#endif

/* Below this many items a loop runs on one thread: starting a team costs
 * ~1-5 us, a particle a few ns. */
#define RP_OMP_MIN 2048

/* The thread count of a setting (0: the default above), at least 1. */
int rp_threads_resolve(int setting);

/* The resolved thread count of a simulation's ringplug states (threads.c). */
struct reb_simulation;
int rp_sim_threads(struct reb_simulation* r);

/* 1 if this library was built with OpenMP. */
int rp_openmp_enabled(void);

/* Threads a loop over n items should use under `setting`. */
static inline int rp_threads_for(int setting, size_t n){
#ifdef RP_OPENMP
    if (n < RP_OMP_MIN) return 1;
    return rp_threads_resolve(setting);
#else
    (void)setting;
    (void)n;
    return 1;
#endif
}

/* The calling thread's items [*lo, *hi) of n under a static schedule, split as
 * libgomp splits `schedule(static)` (the first n % team threads one item more),
 * so that a loop split by hand touches the particles each thread owns in the
 * other loops.  Outside a parallel region, or without OpenMP: [0, n). */
static inline void rp_static_range(size_t n, size_t* lo, size_t* hi){
#ifdef RP_OPENMP
    const size_t t = (size_t)omp_get_thread_num(), team = (size_t)omp_get_num_threads();
#else
    const size_t t = 0, team = 1;
#endif
    const size_t q = n/team, rem = n%team;
    *lo = t*q + (t < rem ? t : rem);
    *hi = *lo + q + (t < rem ? 1u : 0u);
}

#endif
