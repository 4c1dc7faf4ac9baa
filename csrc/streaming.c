/**
 * streaming.c: the streaming momentum flux across the planes z = 0 and x = 0,
 * accumulated at every step (two REBOUNDx operators: "ringplug_streaming_start"
 * before each step, "ringplug_streaming" after it).
 *
 * The streaming part of the paper's pressures (its eq. C.6) is the momentum the
 * particles carry across a plane per unit time and area:
 *     p_z,str = (1/(A_z dt)) sum over particles whose z changed sign in dt of m |v_z|,
 * and likewise p_x,str with x and v_x.  Sampled between two states at an output
 * time it sees a handful of crossings (tau = 0.05: ~0.2 per output); summed over
 * every step it sees them all.  The start operator records x, z, x', z' of every
 * particle before the step; the end operator, after the integrator's step and
 * before REBOUND's boundary wraps the particles, adds m |(v(start) + v(end))/2|
 * for each particle whose z (x) changed sign during the step: the velocity at the
 * crossing with the force taken constant over the step, the convention of
 * ringplug.diagnostics.streaming_pressure, so that both estimators agree exactly
 * over a single step.  A particle counts as being below the plane when its
 * coordinate has its sign bit set (numpy's signbit, as that function).  Because
 * REBOUND wraps only after the end operator, a passage through a periodic x or z
 * face never looks like a crossing; a jump of more than half the box (which no
 * particle makes in a step) is ignored as well, for safety.  The step is the one
 * REBOUND reports (dt_last_done), so adaptive integrators are summed correctly;
 * a step whose start was not recorded (particles added or removed in between) is
 * not summed.
 *
 * Why operators: the flux then works with every integrator (ghill, rk4,
 * REBOUND's own).  Their two passes over REBOUND's particle array, though, are
 * memory traffic that grows with N (at N = 1e6 every pass goes to main memory),
 * so under ghill they are folded into ghill's own loops when nothing else can
 * tell (streaming.h): the start operator then only arms the step and leaves the
 * record to ghill's first drift loop, which writes each particle's x, z, x', z'
 * before drifting it; ghill's last loop (after its kick, drift and boundary
 * hand-over wrap: the state the end operator would read) marks the crossings
 * and counts them; the end operator adds the sums from the marks as it always
 * does.  The same records, the same marks, the same serial block sums: the
 * same bits.  "Nothing else can tell": the integrator is ghill; after the start
 * operator the pre-step list holds only the guard's start (which moves nothing)
 * and no REBOUNDx operator awaits ghill's adoption (which would step it between
 * the record and the drift); for the test also: before the end operator the
 * post-step list holds only guard ends, and no ODEs are integrated after the
 * step.  A start left to ghill that ghill did not record (it refused the step
 * before moving any particle) sums the step with no crossings, which is what
 * the operators would find.  Streaming.fold (Python) turns the folding off.
 *
 * Sums (struct rp_streaming_sums of streaming.h, read and reset by Python):
 *   steps (uint64)   steps summed
 *   n_cross_z, n_cross_x (uint64)   crossings counted
 *   time (double, s)   sum of the summed steps' lengths
 *   q_z, q_x (double, kg m/s)   sum of m |v_z| over z = 0 crossings, m |v_x| over x = 0
 * p_z,str = q_z/(A_z time), p_x,str = q_x/(A_x time) (ringplug/streaming.py).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"
#include "threads.h"

#define RP_STREAMING_BLOCK 8192   /* particles per block of the crossing sums */
#include "streaming.h"
#include "prof.h"

/* The state shared by the two operators, freed when both are (each holds a
 * reference, so removing one leaves the other harmless).  The first member is
 * what Python maps (ringplug/streaming.py). */
struct rp_streaming {
    struct rp_streaming_public pub;
    int references;         /* operators holding the state */
    int armed;              /* the start of the step steps_done == armed_step is recorded */
    uint64_t armed_step;
    size_t N_start;         /* particles at the start */
    size_t N_allocated;
    double* start;          /* 4 per particle: x, z, vx, vz at the start of the step */
    double half_Lx, half_Lz;   /* half the periodic box at the start (INFINITY: none) */
    uint8_t* mark;          /* 1 per particle: bit 0 crossed z = 0, bit 1 crossed x = 0 */
    int fold;               /* 1: ghill may fold the passes into its loops (default) */
    int start_left;         /* the armed step's start is left to ghill and not yet recorded */
    int tested;             /* ghill marked the armed step's crossings: counts below */
    uint64_t tested_z, tested_x;
    uint64_t folded_starts, folded_tests;   /* steps folded so far (tests, benchmarks) */
    double* bsum;           /* 2 per block: the crossing sums of each block (threads) */
    size_t cap_bsum;
};

static void rp_streaming_free(void* p){
    struct rp_streaming* s = p;
    free(s->start);
    free(s->mark);
    free(s->bsum);
    free(s);
}

static struct rp_streaming* rp_streaming_of(struct reb_simulation* r, struct rebx_operator* op){
    if (r->extras == NULL) return NULL;
    return rebx_get_param(r->extras, op->ap, RP_PARAM_STATE);
}

/* 1 if ghill may record the start of this step in its first drift loop:
 * nothing that can move a particle runs between this operator and that loop
 * (see the top of the file). */
static int rp_streaming_start_foldable(struct reb_simulation* r, const struct rebx_operator* op){
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL || !rp_integrator_is_ghill(r)) return 0;
    const struct rebx_node* n = rp_step_node(rebx->pre_timestep_modifications, op);
    if (n == NULL) return 0;
    for (n = n->next; n != NULL; n = n->next){
        const struct rebx_step* st = n->object;
        if (st == NULL || !rp_guard_is_start(st->operator)) return 0;
    }
    return !rp_operators_pending(r);
}

static void rp_streaming_start(struct reb_simulation* r, struct rebx_operator* op, const double dt){
    RP_PROF(15, 0);
    struct rp_streaming* s = rp_streaming_of(r, op);
    if (s == NULL) return;
    s->armed = 0;
    const size_t N = (size_t)r->N;
    if (s->N_allocated < N){
        double* a = realloc(s->start, 4*N*sizeof(double));
        if (a) s->start = a;
        uint8_t* m = realloc(s->mark, N);
        if (m) s->mark = m;
        if (a == NULL || m == NULL){
            rp_fail(r, "ringplug: out of memory in the streaming flux.");
            return;
        }
        s->N_allocated = N;
    }
    s->start_left = s->fold && rp_streaming_start_foldable(r, op);
    s->tested = 0;
    if (!s->start_left){
        const struct reb_particle* ps = r->particles;
        double* q = s->start;
        const int nt = rp_threads_for(rp_sim_threads(r), N);
        RP_PROF(1, 0);
        #pragma omp parallel num_threads(nt) if(nt > 1)
        {
        RP_PROF(1, 1);
        #pragma omp for schedule(static) nowait
        for (size_t i = 0; i < N; i++) rp_streaming_record(q + 4*i, &ps[i]);
        RP_PROF(1, 2);
        }
        RP_PROF(1, 3);
    }
    /* Read here, not after the step: ghill may hand REBOUND's boundary wrap over
     * to its own loop and set the boundary to none until the step ends (hill.c). */
    const int periodic = r->boundary == REB_BOUNDARY_PERIODIC || r->boundary == REB_BOUNDARY_SHEAR;
    s->half_Lx = periodic ? 0.5*r->root_size*(double)r->N_root_x : INFINITY;
    s->half_Lz = periodic ? 0.5*r->root_size*(double)r->N_root_z : INFINITY;
    s->N_start = N;
    s->armed_step = r->steps_done;
    s->armed = 1;
}

/* The crossing sums of block b: sum of m |v| at mid-step over its crossings, in
 * particle order. */
static inline void rp_block_sums(const uint8_t* mark, const double* q,
                                 const struct reb_particle* ps, size_t N, size_t b,
                                 double* sz, double* sx){
    double bz = 0., bx = 0.;
    const size_t end = (b + 1)*RP_STREAMING_BLOCK < N ? (b + 1)*RP_STREAMING_BLOCK : N;
    for (size_t i = b*RP_STREAMING_BLOCK; i < end; i++){
        if (i + 8 <= end && (i & 7u) == 0){
            uint64_t w;
            memcpy(&w, mark + i, sizeof w);
            if (w == 0){   /* eight particles without a crossing */
                i += 7;
                continue;
            }
        }
        if (mark[i] == 0) continue;
        const double* a = q + 4*i;
        const struct reb_particle* p = &ps[i];
        if (mark[i] & 1u) bz += p->m*fabs(0.5*(a[3] + p->vz));
        if (mark[i] & 2u) bx += p->m*fabs(0.5*(a[2] + p->vx));
    }
    *sz = bz;
    *sx = bx;
}

static void rp_streaming_end(struct reb_simulation* r, struct rebx_operator* op, const double dt){
    struct rp_streaming* s = rp_streaming_of(r, op);
    if (s == NULL) return;
    const int armed = s->armed && s->armed_step == r->steps_done && s->N_start == (size_t)r->N;
    const int unrecorded = s->start_left, tested = s->tested;
    s->armed = s->start_left = s->tested = 0;
    if (!armed) return;
    const double half_Lx = s->half_Lx, half_Lz = s->half_Lz;
    const struct reb_particle* ps = r->particles;
    const double* q = s->start;
    const size_t N = s->N_start;
    /* Sums per block of RP_STREAMING_BLOCK particles, then over the blocks in
     * order: the same bits for any thread count (and, up to one block, the
     * plain sum in particle order).  The crossing tests, which read every
     * particle, run on the threads with the static split of every other loop of
     * the step (each thread reads the particles it wrote: a split by blocks
     * would move part of the other thread's particles between the cores); the
     * sums then add the few crossing particles' terms, block by block in
     * particle order, serially: the additions of summing while testing. */
    const size_t nb = N ? (N + RP_STREAMING_BLOCK - 1)/RP_STREAMING_BLOCK : 0;
    uint8_t* const mark = s->mark;
    uint64_t nz = 0, nx = 0;
    if (tested){
        nz = s->tested_z;
        nx = s->tested_x;
    }else if (!unrecorded){
        const int nt = N < RP_OMP_MIN ? 1 : rp_threads_for(rp_sim_threads(r), N);
        RP_PROF(6, 0);
        #pragma omp parallel num_threads(nt) if(nt > 1) reduction(+:nz, nx)
        {
        RP_PROF(6, 1);
        #pragma omp for schedule(static) nowait
        for (size_t i = 0; i < N; i++){
            rp_streaming_mark(q + 4*i, &ps[i], half_Lx, half_Lz, mark + i, &nz, &nx);
        }
        RP_PROF(6, 2);
        }
        RP_PROF(6, 3);
    }
    double qz = 0., qx = 0.;
    /* unrecorded: ghill refused the step before moving a particle, so the
     * particles are the start state and nothing crossed (the sums add +0.0, as
     * blocks without crossings do).  Blocks on the threads, each summed in
     * order by one of them, then added in block order: the serial sums. */
    /* No crossing (most steps at small N): no particle is marked (rp_streaming_mark
     * counts every mark), and every block's sums would be +0.0. */
    const size_t nbs = unrecorded || (nz == 0 && nx == 0) ? 0 : nb;
    const int bt = nbs < 2 || N < RP_OMP_MIN ? 1 : rp_threads_for(rp_sim_threads(r), N);
    if (bt > 1 && nbs > 1 && s->cap_bsum < 2*nbs){
        double* a = realloc(s->bsum, 2*nbs*sizeof(*a));
        if (a){
            s->bsum = a;
            s->cap_bsum = 2*nbs;
        }
    }
    if (bt > 1 && nbs > 1 && s->cap_bsum >= 2*nbs){
        double* const bs = s->bsum;
        #pragma omp parallel for schedule(static) num_threads(bt)
        for (size_t b = 0; b < nbs; b++) rp_block_sums(mark, q, ps, N, b, &bs[2*b], &bs[2*b + 1]);
        for (size_t b = 0; b < nbs; b++){
            qz += bs[2*b];
            qx += bs[2*b + 1];
        }
    }else{
        for (size_t b = 0; b < nbs; b++){
            double bz, bx;
            rp_block_sums(mark, q, ps, N, b, &bz, &bx);
            qz += bz;
            qx += bx;
        }
    }
    s->pub.sums.q_z += qz;
    s->pub.sums.q_x += qx;
    s->pub.sums.n_cross_z += nz;
    s->pub.sums.n_cross_x += nx;
    s->pub.sums.steps++;
    s->pub.sums.time += r->dt_last_done;
    RP_PROF(14, 0);
}

int rp_streaming_is_end(const struct rebx_operator* op){
    return op != NULL && op->step_function == rp_streaming_end;
}

struct rp_streaming_fold rp_streaming_fold_begin(struct reb_simulation* r){
    struct rp_streaming_fold f = {0};
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return f;
    struct rp_streaming* s = NULL;
    for (const struct rebx_node* n = rebx->pre_timestep_modifications; n; n = n->next){
        const struct rebx_step* st = n->object;
        if (st == NULL || st->operator == NULL || st->operator->step_function != rp_streaming_start){
            continue;
        }
        struct rp_streaming* c = rebx_get_param(r->extras, st->operator->ap, RP_PARAM_STATE);
        if (c != NULL && c->start_left && c->armed && c->armed_step == r->steps_done
            && c->N_start == (size_t)r->N){
            s = c;
            break;
        }
    }
    if (s == NULL) return f;
    f.state = s;
    f.start = s->start;
    f.mark = s->mark;
    f.half_Lx = s->half_Lx;
    f.half_Lz = s->half_Lz;
    /* The test too if the end operator reads the particles as ghill leaves them. */
    if (r->N_odes != 0) return f;
    for (const struct rebx_node* n = rebx->post_timestep_modifications; n; n = n->next){
        const struct rebx_step* st = n->object;
        if (st == NULL) return f;
        if (rp_streaming_is_end(st->operator)){
            f.test = rebx_get_param(r->extras, st->operator->ap, RP_PARAM_STATE) == s;
            return f;
        }
        if (!rp_guard_is_end(st->operator)) return f;
    }
    return f;
}

void rp_streaming_fold_started(const struct rp_streaming_fold* f){
    struct rp_streaming* s = f->state;
    if (s == NULL) return;
    s->start_left = 0;
    s->folded_starts++;
}

void rp_streaming_fold_tested(const struct rp_streaming_fold* f, uint64_t n_cross_z,
                              uint64_t n_cross_x){
    struct rp_streaming* s = f->state;
    if (s == NULL || !f->test) return;
    s->tested = 1;
    s->tested_z = n_cross_z;
    s->tested_x = n_cross_x;
    s->folded_tests++;
}

/* Python's switch (Streaming.fold): 0 makes the operators do all their work;
 * returns the previous setting, or -1 without a state. */
int rp_streaming_set_fold(void* state, int on){
    struct rp_streaming* s = state;
    if (s == NULL) return -1;
    const int was = s->fold;
    if (on >= 0) s->fold = on != 0;
    return was;
}

/* Steps whose start record (which = 0) or crossing test (1) ghill's loops did. */
uint64_t rp_streaming_folded(const void* state, int which){
    const struct rp_streaming* s = state;
    if (s == NULL) return 0;
    return which ? s->folded_tests : s->folded_starts;
}

static void rp_streaming_free_operator(struct rebx_extras* rebx, struct rebx_operator* const op){
    struct rp_streaming* s = rebx_get_param(rebx, op->ap, RP_PARAM_STATE);
    if (s != NULL && --s->references == 0) s->pub.head.free_state(s);
}

/* Set up the two operators created by rebx_create_operator and add them before
 * and after every step.  Returns the state (its sums first after the head), or
 * NULL on failure (the operators then still own the state and free it). */
struct rp_streaming* rp_streaming_setup(struct rebx_extras* rebx, struct rebx_operator* start,
                                        struct rebx_operator* end){
    if (rebx == NULL || start == NULL || end == NULL) return NULL;
    struct rp_streaming* s = calloc(1, sizeof(*s));
    if (s == NULL) return NULL;
    s->pub.head.free_state = rp_streaming_free;
    s->references = 2;
    s->fold = 1;
    if (rp_operator_pair_setup(rebx, start, end, s, rp_streaming_start, rp_streaming_end,
                               rp_streaming_free_operator) != 0) return NULL;
    return s;
}
