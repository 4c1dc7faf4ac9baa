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


/* A split of a loop's n items into one contiguous chunk per thread that follows
 * the threads' measured speeds.  On a virtual machine the host may give one
 * virtual CPU a fraction of a core (on the 2-vCPU AMD VM of 2026-12-18 one
 * thread of two ran at ~58 % speed for whole runs in 3 of 7 runs), and on a
 * laptop with performance and efficiency cores the threads differ for good:
 * with the static split every step waits for the slowest thread.  ghill's two particle
 * loops (hill.c) take their chunks from the integrator's rp_split: each thread
 * adds the seconds of its own work to work[t] (rp_split_work), and after the
 * step rp_split_update moves the bounds towards chunks proportional to the
 * threads' rates (an average over ~8 steps, bounds on multiples of 64 items),
 * so both loops keep giving every thread the same particles (its cache).  The
 * results do not depend on the bounds: each iteration of those loops touches
 * its own particle and their reductions are exact in any grouping (the same
 * bits as one thread, tested).  No state is shared between simulations. */
#define RP_SPLIT_MAX 64
#define RP_SPLIT_ALIGN 64

struct rp_split {
    size_t n;                        /* items the bounds are for (0: not set) */
    int team;                        /* threads they are for */
    size_t bound[RP_SPLIT_MAX + 1];  /* thread t's chunk: [bound[t], bound[t + 1]) */
    double rate[RP_SPLIT_MAX];       /* items per second of each thread, averaged */
    double work[RP_SPLIT_MAX];       /* this step's seconds of work of each thread */
    int held;                        /* 1: the bounds stay as set (rp_ghill_hold_chunks) */
};

/* Before a step's loops over n items on nt threads (serial): bounds for them
 * (the static split when n or nt changed, or for nt > RP_SPLIT_MAX: the
 * loops then split statically), this step's work cleared. */
void rp_split_begin(struct rp_split* s, size_t n, int nt);

/* After the step's loops (serial): the rates updated from the work measured,
 * the bounds moved. */
void rp_split_update(struct rp_split* s);

/* For tests: the bounds after `steps` steps on threads of the given speeds (threads.c). */
int rp_split_simulate(size_t n, int team, const double* speed, int steps, size_t* bounds_out);

/* The calling thread's chunk [*lo, *hi) of the split's n items inside a
 * parallel region of the split's team; otherwise (another n or team size, or
 * s NULL) rp_static_range. */
static inline void rp_split_range(const struct rp_split* s, size_t n, size_t* lo, size_t* hi){
#ifdef RP_OPENMP
    const int team = omp_get_num_threads();
    if (s != NULL && s->n == n && s->team == team && team > 1){
        const int t = omp_get_thread_num();
        *lo = s->bound[t];
        *hi = s->bound[t + 1];
        return;
    }
#else
    (void)s;
#endif
    rp_static_range(n, lo, hi);
}

/* Wall-clock seconds for rp_split_work, when the split is in use (else 0: a
 * one-thread step reads no clock). */
static inline double rp_split_clock(const struct rp_split* s){
#ifdef RP_OPENMP
    return s != NULL && s->team > 1 ? omp_get_wtime() : 0.;
#else
    (void)s;
    return 0.;
#endif
}

/* Add the calling thread's seconds of work since t0 (from rp_split_clock) to
 * the split's work of this step, inside a parallel region of its team. */
static inline void rp_split_work(struct rp_split* s, double t0){
#ifdef RP_OPENMP
    if (s != NULL && s->team > 1 && s->team == omp_get_num_threads()){
        s->work[omp_get_thread_num()] += omp_get_wtime() - t0;
    }
#else
    (void)s;
    (void)t0;
#endif
}

#endif
