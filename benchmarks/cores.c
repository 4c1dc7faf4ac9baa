/*
 * cores.c: what two cores of this machine give to small kernels, with nothing of
 * ringplug in them (benchmarks/bench_cores.py compiles and drives it).
 *
 *     cores KERNEL THREADS SIZE REPS [wait]
 *
 * Each of THREADS OpenMP threads runs KERNEL on data of its own (SIZE units, set
 * up and touched by that thread) REPS times, then the program prints, per thread,
 * the wall time per unit in ns.  With "wait" it prints "ready" after the set-up and
 * waits for a line on stdin, so that a driver can start two processes' timed parts
 * together.  Kernels:
 *
 *   compute  16 independent multiply-add chains (no memory traffic); SIZE: iterations
 *   stream   read-modify-write of 128-byte records (REBOUND's particle size), in order
 *   random   4 independent pointer chases through a random cycle of 64-byte lines
 *   halves   one 128-byte-record array shared by the threads, each updating its own
 *            contiguous part, a barrier after every pass (a parallel loop in a step)
 *   serial   as halves, and after each barrier thread 0 alone updates the whole array
 *            (a serial pass between two parallel loops); per thread the parallel
 *            pass's time is printed, the serial pass's after it
 *   handoff  two threads pass a counter in one cache line back and forth; SIZE:
 *            hand-offs; ns per one-way hand-off (needs 2 threads)
 *   drift    ghill's step without contacts: a parallel region drifting each thread's
 *            part of one record array in the Hill flow (downwards), then one kicking
 *            and drifting it again (upwards), a fork and a join each; per thread the
 *            first region's work per record
 *
 * Compiled with -Dmain=cores_main -shared, the same runs from a Python process
 * through ctypes (bench_cores.py's `uneven` part).
 */
#define _POSIX_C_SOURCE 200112L
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>

struct rec { double v[16]; };

static double now(void){
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9*(double)t.tv_nsec;
}

static void update(struct rec* a, size_t lo, size_t hi){
    for (size_t i = lo; i < hi; i++){
        for (int k = 0; k < 6; k++) a[i].v[k] += 1e-9*a[i].v[k + 6];
        a[i].v[12] = a[i].v[0]*a[i].v[1];
    }
}

static void fill(struct rec* a, size_t lo, size_t hi){
    for (size_t i = lo; i < hi; i++){
        for (int k = 0; k < 16; k++) a[i].v[k] = 1. + k;
    }
}

static double compute(long n, double s){
    double a[16];
    for (int k = 0; k < 16; k++) a[k] = s + k;
    for (long i = 0; i < n; i++){
        for (int k = 0; k < 16; k++) a[k] = a[k]*0.9999999 + 1e-7;
    }
    double t = 0.;
    for (int k = 0; k < 16; k++) t += a[k];
    return t;
}

/* a random cycle through m lines of 8 size_t (64 bytes), as line offsets */
static void* lines(size_t bytes){
    void* p = NULL;
    if (posix_memalign(&p, 64, bytes) != 0) exit(3);
    return p;
}

/* the next of Marsaglia's xorshift64 numbers */
static inline uint64_t xorshift(uint64_t* x){
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    return *x;
}

static size_t* random_cycle(size_t m, uint64_t seed){
    size_t* next = lines(m*64);
    size_t* perm = malloc(m*sizeof(size_t));
    if (perm == NULL) exit(3);
    for (size_t i = 0; i < m; i++) perm[i] = i;
    uint64_t x = 88172645463325252ull ^ seed;
    for (size_t i = m - 1; i > 0; i--){
        const size_t j = xorshift(&x) % (i + 1), t = perm[i];
        perm[i] = perm[j];
        perm[j] = t;
    }
    for (size_t i = 0; i < m; i++) next[8*perm[i]] = 8*perm[(i + 1) % m];
    free(perm);
    return next;
}

static volatile long handoff_line __attribute__((aligned(64)));

/* The exact Hill flow over h of one record (x, y, z, vx, vy, vz in v[0..6)), as
 * ghill's drift computes it, for Saturn-like Omega = kappa = nu. */
struct flow { double two_omega, x0_per_c, c, s_k, k_s, omc_k2, psi_h, za, zb, zd; };

static struct flow flow_make(double omega, double h){
    const double s = sin(0.5*omega*h);
    const struct flow f = {2.*omega, 2./omega, cos(omega*h), sin(omega*h)/omega,
                           omega*sin(omega*h), 2.*s*s/(omega*omega), -1.5*omega*h,
                           cos(omega*h), sin(omega*h)/omega, -omega*sin(omega*h)};
    return f;
}

static inline void flow_apply(const struct flow* f, double* p){
    const double C = p[4] + f->two_omega*p[0], x0 = f->x0_per_c*C, X = p[0] - x0;
    const double vx = p[3], x = x0 + X*f->c + vx*f->s_k;
    p[1] += f->psi_h*x0 - f->two_omega*(X*f->s_k + vx*f->omc_k2);
    p[0] = x;
    p[3] = vx*f->c - X*f->k_s;
    p[4] = C - f->two_omega*x;
    const double z = p[2], vz = p[5];
    p[2] = f->za*z + f->zb*vz;
    p[5] = f->zd*z + f->za*vz;
}

/* reps steps of the two regions over n records on nt threads; t_work[t]: thread t's
 * time in the first region's loop (s) */
static void drift_steps(struct rec* a, size_t n, long reps, int nt, double* t_work){
    const struct flow f = flow_make(1.947e-4, 1.25);
    for (long r = 0; r < reps; r++){
        #pragma omp parallel num_threads(nt)
        {
            const int t = omp_get_thread_num();
            const size_t lo = n*t/nt, hi = n*(t + 1)/nt;
            const double s = now();
            for (size_t i = hi; i-- > lo;){
                flow_apply(&f, a[i].v);
                a[i].v[6] = a[i].v[7] = a[i].v[8] = 0.;
            }
            t_work[t] += now() - s;
        }
        #pragma omp parallel num_threads(nt)
        {
            const int t = omp_get_thread_num();
            const size_t lo = n*t/nt, hi = n*(t + 1)/nt;
            for (size_t i = lo; i < hi; i++){
                for (int k = 0; k < 3; k++) a[i].v[3 + k] += a[i].v[6 + k]*2.5;
                flow_apply(&f, a[i].v);
                if (!(fabs(a[i].v[1]) <= 150.)) a[i].v[1] -= a[i].v[1] > 0. ? 300. : -300.;
            }
        }
    }
}

int main(int argc, char** argv){
    if (argc < 5){
        fprintf(stderr, "usage: cores KERNEL THREADS SIZE REPS [wait]\n");
        return 2;
    }
    const char* kernel = argv[1];
    const int nt = atoi(argv[2]);
    const size_t n = (size_t)atol(argv[3]);
    const long reps = atol(argv[4]);
    const int wait = argc > 5 && strcmp(argv[5], "wait") == 0;
    const int shared = !strcmp(kernel, "halves") || !strcmp(kernel, "serial");
    if (nt < 1 || nt > 64 || n < 2 || reps < 1) return 2;
    if (!strcmp(kernel, "handoff") && nt != 2) return 2;
    if (!strcmp(kernel, "drift")){
        struct rec* a = lines(n*sizeof(struct rec));
        uint64_t x = 88172645463325252ull;
        for (size_t i = 0; i < n; i++){
            for (int k = 0; k < 16; k++) a[i].v[k] = (double)(xorshift(&x) >> 11)*0x1p-53 - 0.5;
            for (int k = 0; k < 3; k++) a[i].v[k] *= 300.;   /* m in a 300 m box */
            for (int k = 3; k < 6; k++) a[i].v[k] *= 1e-3;   /* m/s */
        }
        double t_work[64] = {0};
        drift_steps(a, n, 20, nt, t_work);   /* the threads started, the records touched */
        for (int t = 0; t < nt; t++) t_work[t] = 0.;
        drift_steps(a, n, reps, nt, t_work);
        for (int t = 0; t < nt; t++){
            const double units = (double)(n*(t + 1)/nt - n*t/nt)*(double)reps;
            printf("%.4f%s", 1e9*t_work[t]/units, t + 1 < nt ? " " : "\n");
        }
        fflush(stdout);
        free(a);
        return 0;
    }
    double t_par[64] = {0}, t_ser[64] = {0}, sink[64] = {0};
    struct rec* all = shared ? lines(n*sizeof(struct rec)) : NULL;
    #pragma omp parallel num_threads(nt)
    {
        const int me = omp_get_thread_num();
        const size_t lo = shared ? n*me/nt : 0, hi = shared ? n*(me + 1)/nt : n;
        struct rec* a = NULL;
        size_t* next = NULL;
        if (shared){
            a = all;
            fill(a, lo, hi);
        }else if (!strcmp(kernel, "stream")){
            a = lines(n*sizeof(struct rec));
            fill(a, 0, n);
        }else if (!strcmp(kernel, "random")){
            next = random_cycle(n, (uint64_t)me);
        }
        #pragma omp barrier
        #pragma omp master
        if (wait){
            printf("ready\n");
            fflush(stdout);
            char line[16];
            if (fgets(line, sizeof line, stdin) == NULL) exit(4);
        }
        #pragma omp barrier
        const double t0 = now();
        if (!strcmp(kernel, "compute")){
            double s = 0.;
            for (long r = 0; r < reps; r++) s += compute((long)n, me + r);
            sink[me] = s;
            t_par[me] = now() - t0;
        }else if (!strcmp(kernel, "stream")){
            for (long r = 0; r < reps; r++) update(a, 0, n);
            t_par[me] = now() - t0;
        }else if (!strcmp(kernel, "random")){
            size_t p0 = 0, p1 = next[0], p2 = next[p1], p3 = next[p2];
            for (long r = 0; r < reps; r++){
                for (size_t k = 0; k < n; k++){
                    p0 = next[p0];
                    p1 = next[p1];
                    p2 = next[p2];
                    p3 = next[p3];
                }
            }
            sink[me] = (double)(p0 + p1 + p2 + p3);
            t_par[me] = now() - t0;
        }else if (shared){
            const int with_serial = !strcmp(kernel, "serial");
            for (long r = 0; r < reps; r++){
                const double s = now();
                update(a, lo, hi);
                #pragma omp barrier
                t_par[me] += now() - s;
                if (with_serial){
                    #pragma omp master
                    {
                        const double s2 = now();
                        update(a, 0, n);
                        t_ser[me] += now() - s2;
                    }
                    #pragma omp barrier
                }
            }
        }else if (!strcmp(kernel, "handoff")){
            for (long k = 0; k < (long)n; k++){
                const long want = 2*k + me;
                while (handoff_line != want){
                }
                handoff_line = want + 1;
            }
            t_par[me] = now() - t0;
        }else{
            exit(2);
        }
    }
    /* per unit: records (stream, halves, serial: of the thread's part), accesses
     * (random), iterations (compute), one-way hand-offs (handoff) */
    for (int t = 0; t < nt; t++){
        double units = (double)n*(double)reps;
        if (shared) units = (double)(n*(t + 1)/nt - n*t/nt)*(double)reps;
        if (!strcmp(kernel, "random")) units *= 4.;
        if (!strcmp(kernel, "handoff")) units = 2.*(double)n;
        printf("%.4f", 1e9*t_par[t]/units);
        if (!strcmp(kernel, "serial") && t == 0) printf(" %.4f", 1e9*t_ser[0]/((double)n*(double)reps));
        printf(t + 1 < nt ? " " : "\n");
    }
    if (sink[0] == 12345.678) printf("#\n");
    return 0;
}
