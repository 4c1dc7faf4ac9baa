/**
 * contact.c: linear spring-dashpot contacts between ring particles (REBOUNDx
 * force "ringplug_contacts").
 *
 * Law (normal, smooth, non-spinning spheres; Cundall & Strack).  For particles
 * i, j with radii Ri, Rj, masses mi, mj, j' the nearest image of j (shifted in
 * y by the slip and in vy by Psi Lx across an x face of a sheared box),
 * n = (ri - rj')/|ri - rj'|, overlap delta = Ri + Rj - |ri - rj'| > 0 and
 * normal relative velocity vn = (vi - vj')·n:
 *
 *     F on i = max(0, k delta - c vn) n,     F on j = -F on i,
 *
 * computed once per pair.  The clip at zero removes the attraction a linear
 * dashpot would exert at the end of a contact; the contact ends when the
 * force reaches zero.  With the calibrated law (omega0 > 0), k = m* omega0^2
 * and c = 2 zeta m* omega0 for the pair's reduced mass m*, so that every pair
 * has the same restitution and duration: zeta and omega0 come from
 * ringplug/contact.py, which solves the clipped law once for the damping
 * ratio that gives the requested restitution.  With the fixed law
 * (omega0 == 0) k and c are the same for every pair.
 *
 * Parameters (struct rp_contact_params, contact.h): omega0 (rad/s), zeta, k
 * (N/m), c (kg/s), t_contact (s), min_impact_speed (m/s), skin (m), check_dt.
 *
 * Neighbours: a Verlet list of the pairs closer than Ri + Rj + skin, found by
 * the cell grid of grid.c, rebuilt when the particles may have moved far
 * enough for a pair outside it to touch.  The test bounds the change of any
 * pair separation by 2 u_max + |Psi| (range + 2 u_max) |t - t_build|, with
 * u_max the largest displacement relative to the shear flow Psi x (so the
 * mean shear, large near the x faces, does not force rebuilds) and range the
 * cell size; skin = 0 rebuilds at every evaluation.  The list is kept sorted
 * by (i, j) and non-overlapping pairs add nothing, so the accelerations do
 * not depend on when the list was built (a resumed run is bit-identical).
 *
 * Schemes (params.scheme).  FORCE: the law above as an acceleration, for any
 * integrator.  EXACT: under ghill the force adds nothing; ghill calls
 * rp_contacts_operator between two half kicks of the other forces, which
 * advances every touching pair's normal motion in closed form (see "exact pair
 * operator" below); under any other integrator EXACT falls back to FORCE.
 * Steps shorter than t_contact/min_steps are refused (REBOUND error) in both.
 *
 * Sampling.  Counters and sums are taken once per step, at the first force
 * evaluation of each step (r->steps_done differs from the last sample): the
 * only evaluation of ghill, leapfrog, sei, ...; the first, unperturbed stage
 * of rk4 and ias15.  Overlap checks run at every evaluation.
 *
 * Impact rule: a pair is a new impact at a sample if it overlaps then and did
 * not at the previous sample, and it approaches at -vn >= min_impact_speed at
 * that sample.  Pairs already overlapping at the first sample, or when the
 * particle count has changed (REBOUND removed or added particles), are taken
 * as ongoing contacts, not impacts.  A pair that starts too slowly to count is
 * still remembered as overlapping, so it is not counted later in the same
 * contact.
 *
 * With the EXACT scheme the operator samples every step: a pair is an impact
 * when it comes into contact within the step and was not in contact at the end
 * of the previous one, approaching at >= min_impact_speed before the touch (the
 * free-flight speed, not one already slowed by the dashpot); "overlapping"
 * counts pairs in contact at the end of the step; the sums use each pair's
 * step-averaged force (its impulse over dt); contact_time adds the exact time
 * each pair spent in contact (FORCE: dt per sampled evaluation with a force).
 *
 * Sums (struct rp_contact_sums), over samples since the last read:
 *   Fz_cross  sum over overlapping pairs whose centres (i and j') lie on
 *             opposite sides of z = 0 of the z-force on the upper one (N);
 *             the collisional pressure on z = 0 is its mean over samples
 *             divided by the plane's area (paper eq. C.6);
 *   Fx_cross  the same for x = 0, the x-force on the particle at x > 0 (N);
 *             pairs straddling an x face of the box are not across x = 0;
 *   virial    sum over pairs of (ri - rj')_a (F on i)_b (N m): the box volume
 *             times the collisional pressure tensor (positive for repulsion).
 *
 * Errors (reb_simulation_error and REB_STATUS_GENERIC_ERROR, never an abort):
 * a non-finite position or velocity, a particle with radius or mass <= 0, an
 * overlap larger than the smaller radius (the particles are passing through
 * each other), a periodic box too small for the grid, no memory.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "contact.h"
#include "contact_copy.h"
#include "grid.h"
#include "threads.h"
#include "prof.h"

struct rp_contacts {
    struct rp_contacts_public pub;   /* first: mapped from Python */
    struct rp_grid grid;
    /* Wrapped copies of the particles. */
    size_t cap_N;
    struct rp_body* body;
    /* Verlet list, CSR by i with j ascending, and the contact flag of each
     * pair at the previous sample; *_b is the buffer the next build fills. */
    size_t N_list;                   /* particles the list was built for, 0: none */
    uint32_t* row;                   /* N_list + 1 */
    uint32_t* col;
    uint8_t* flag;
    size_t cap_row, cap_list;
    uint32_t* row_b;
    uint32_t* col_b;
    uint8_t* flag_b;
    size_t cap_row_b, cap_list_b;
    /* With Bridges restitution or friction (has_pst), the per-pair states of the
     * history, parallel to col/flag: a history entry is flag[p] and pst[p], and
     * every move of one (rp_contacts_build, rp_contacts_set_memory) moves both.
     * Kept apart from flag so that runs without these features touch one byte
     * per pair, as before. */
    int has_pst;
    struct rp_pair_state* pst;
    struct rp_pair_state* pst_b;
    /* Friction: spins (rad/s, rotating frame), the torques of one evaluation
     * (N m), 3 per particle, for spin_N particles. */
    double* spin;
    double* torque;
    size_t spin_N;
    uint32_t* cursor;                /* N: fill position per row while building */
    struct rp_pair* pairs;           /* grid output */
    size_t cap_pairs;
    /* The build the skin test compares with. */
    double* ref;                     /* 4 per particle: wrapped x, y, z and radius */
    double t_build;
    double range_build;
    double skin_build;               /* the skin the list was built with */
    double skin_param_build;         /* params.skin at that build */
    struct rp_box box_build;
    int need_build;
    int threads;                     /* thread setting (threads.h) */
    /* Scratch of one evaluation: per list entry, overlapping (force scheme) or
     * rejected by the free-flight test (exact operator); per particle, a row
     * with an overlapping pair, or a body the operator has moved. */
    uint8_t* mark;
    size_t cap_mark;
    uint8_t* pmark;
    size_t cap_pmark;
    /* Exact operator: per entry, the free-flight rejection's margin (m); per body,
     * a bound on what the pairs have moved it since (m; valid where pmark is set):
     * rp_reject_entries. */
    float* slack;
    size_t cap_slack;
    double* pbound;
    size_t cap_pbound;
    /* Exact operator: a state byte per row (RP_ROW_*), and the list's transpose
     * (for each particle j, the rows i < j that hold j), made for the list of
     * generation t_gen; list_gen counts the lists (builds and loads). */
    uint8_t* rstate;
    size_t cap_rstate;
    uint32_t* trow;
    uint32_t* tcol;
    size_t cap_trow, cap_tcol;
    uint32_t* erow;                  /* per entry: its row i (the rejection's flat loop) */
    size_t cap_erow;
    /* Exact operator: the sweeps' blocks for the list of generation t_gen
     * (rp_sweep_plan): sw_nb blocks of sw_B rows (1: one block, the list order),
     * per row the end of its local entries (lend), n_far entries not local; from
     * block_from particles on (Contacts.sweep_blocks_from). */
    size_t sw_B, sw_nb;
    uint32_t* lend;
    size_t cap_lend;
    size_t n_far;
    /* ... the far entries' transpose (for each particle j, the rows i that hold j
     * as a far entry), and per row a mark: a far partner has moved (rp_mark_moved) */
    uint32_t* ftrow;
    uint32_t* ftcol;
    size_t cap_ftrow, cap_ftcol;
    uint8_t* fdirty;
    size_t cap_fdirty;
    /* ... the rows with far entries: their list, and per row 0xff (has) or 0 */
    uint32_t* frows;
    size_t cap_frows, n_frows;
    uint8_t* hasfar;
    size_t cap_hasfar;
    uint64_t block_from;
    uint64_t blocked_sweeps;         /* operator calls whose sweeps ran in blocks */
    uint64_t swept_entries;          /* entries the last call's sweeps went through */
    uint64_t threaded_sweeps;        /* ... whose blocks ran on more than one thread */
    uint64_t list_gen, t_gen;
    /* The copy loop of this step done by ghill's first loop (contact_copy.h). */
    int no_fold;                     /* 1: never (Python's Contacts.fold = False) */
    uint64_t folded_copies;          /* evaluations whose copy ghill did (tests, benchmarks) */
    int copied;
    uint64_t copied_step;
    size_t copied_N;
    struct rp_contacts_copy_sums copied_sums;
    /* ... with the free-flight rejection pass, for the list of generation
     * rejected_gen, from reject_from particles on (Contacts.fold_rejection_from) */
    uint64_t reject_from;
    int rejected;
    uint64_t rejected_gen;
    uint64_t folded_rejections;
};

static void rp_contacts_free(void* p){
    struct rp_contacts* s = p;
    if (s == NULL) return;
    rp_grid_free(&s->grid);
    free(s->body);
    free(s->row);
    free(s->col);
    free(s->flag);
    free(s->row_b);
    free(s->col_b);
    free(s->flag_b);
    free(s->cursor);
    free(s->pst);
    free(s->pst_b);
    free(s->spin);
    free(s->torque);
    free(s->pairs);
    free(s->ref);
    free(s->mark);
    free(s->pmark);
    free(s->slack);
    free(s->pbound);
    free(s->rstate);
    free(s->trow);
    free(s->tcol);
    free(s->erow);
    free(s->lend);
    free(s->ftrow);
    free(s->ftcol);
    free(s->fdirty);
    free(s->frows);
    free(s->hasfar);
    free(s);
}

/* Bits of a pair's flag: in contact at the previous sample; (exact scheme) touched
 * in the first half of this step; the contact's law (Bridges) and tangential
 * spring have been chosen at its onset and hold until it ends. */
#define RP_FLAG_CONTACT 1u
#define RP_FLAG_HALF 2u
#define RP_FLAG_LAW 4u


/* a[k] += a[k - 1] for k = 1..n-1 (running sums, in place), on nt threads: each
 * sums a contiguous block, then adds the blocks before it (integers: the same
 * sums in any grouping). */
static void rp_prefix_sum(uint32_t* a, size_t n, int nt){
#ifdef RP_OPENMP
    if (nt > 64) nt = 64;
    if (nt > 1 && n >= 2){
        uint32_t block_sum[64];
        #pragma omp parallel num_threads(nt)
        {
            size_t lo, hi;
            rp_static_range(n, &lo, &hi);
            const int t = omp_get_thread_num();
            for (size_t k = lo + 1; k < hi; k++) a[k] += a[k - 1];
            block_sum[t] = hi > lo ? a[hi - 1] : 0;
            #pragma omp barrier
            uint32_t off = 0;
            for (int u = 0; u < t; u++) off += block_sum[u];
            if (off) for (size_t k = lo; k < hi; k++) a[k] += off;
        }
        return;
    }
#else
    (void)nt;
#endif
    for (size_t k = 1; k < n; k++) a[k] += a[k - 1];
}

/* Grow *p to hold n elements of `size` bytes; 0 on success. */
static int rp_grow(void** p, size_t* cap, size_t n, size_t size){
    if (*cap >= n) return 0;
    size_t c = *cap ? *cap : 64;
    while (c < n) c *= 2;
    void* q = realloc(*p, c*size);
    if (q == NULL) return -1;
    *p = q;
    *cap = c;
    return 0;
}

static int rp_reserve_particles(struct rp_contacts* s, size_t N){
    if (s->cap_N >= N) return 0;
    /* whole cache lines: a body is one line (a neighbour's read is one line, not two);
     * the bodies are rewritten before every use, so nothing is copied over */
    void* mem = NULL;
    struct rp_body* b = posix_memalign(&mem, 64, N*sizeof(*b)) == 0 ? mem : NULL;
    if (b){
        free(s->body);
        s->body = b;
    }
    double* ref = realloc(s->ref, 4*N*sizeof(*ref));
    if (ref) s->ref = ref;
    uint32_t* cur = realloc(s->cursor, N*sizeof(*cur));
    if (cur) s->cursor = cur;
    if (!b || !ref || !cur) return -1;
    s->cap_N = N;
    return 0;
}

/* The per-entry and per-particle scratch bytes for n_list entries and N particles. */
static int rp_reserve_marks(struct rp_contacts* s, size_t n_list, size_t N){
    return rp_grow((void**)&s->mark, &s->cap_mark, n_list ? n_list : 1, 1)
        || rp_grow((void**)&s->pmark, &s->cap_pmark, N ? N : 1, 1)
        || rp_grow((void**)&s->slack, &s->cap_slack, n_list ? n_list : 1, sizeof(float))
        || rp_grow((void**)&s->pbound, &s->cap_pbound, N ? N : 1, sizeof(double));
}

static int rp_box_same(const struct rp_box* a, const struct rp_box* b){
    return a->boundary == b->boundary && a->Lx == b->Lx && a->Ly == b->Ly && a->Lz == b->Lz
        && a->Psi == b->Psi;
}

/* Rebuild the Verlet list from the wrapped bodies; carry the contact flags
 * over from the old list if it was built for the same particles.  Returns 0,
 * or -1 after reporting an error. */
static int rp_contacts_build(struct reb_simulation* r, struct rp_contacts* s,
                             const struct rp_box* box, size_t N, double rmax, double skin){
    const double range = 2.*rmax + skin;
    size_t np = 0;
    const int err = rp_grid_pairs(&s->grid, box, s->body, N, range, skin,
                                  &s->pairs, &s->cap_pairs, &np, s->threads);
    if (err){
        if (err == RP_GRID_BOX_TOO_SMALL){
            rp_fail(r, "ringplug contacts: the periodic box (%g x %g x %g m) is too small for "
                    "contacts of range %g m (2 x largest radius + skin): each side must be "
                    "at least %g m (%g m along y in a shear box).",
                    box->Lx, box->Ly, box->Lz, range, rp_grid_min_side(range, 0),
                    rp_grid_min_side(range, 1));
        }else if (err == RP_GRID_TOO_FAR){
            rp_fail(r, "ringplug contacts: a particle is more than 1e18 contact cells (%g m) "
                    "from the origin.", range);
        }else{
            rp_fail(r, "ringplug contacts: out of memory building the neighbour grid.");
        }
        return -1;
    }
    if (rp_grow((void**)&s->row_b, &s->cap_row_b, N + 1, sizeof(uint32_t))
        || rp_grow((void**)&s->col_b, &s->cap_list_b, np ? np : 1, sizeof(uint32_t))){
        rp_fail(r, "ringplug contacts: out of memory building the neighbour list.");
        return -1;
    }
    if (s->cap_list_b > 0){
        uint8_t* f = realloc(s->flag_b, s->cap_list_b);
        if (f == NULL){
            rp_fail(r, "ringplug contacts: out of memory building the neighbour list.");
            return -1;
        }
        s->flag_b = f;
        if (s->has_pst){
            struct rp_pair_state* q = realloc(s->pst_b, s->cap_list_b*sizeof(*q));
            if (q == NULL){
                rp_fail(r, "ringplug contacts: out of memory building the neighbour list.");
                return -1;
            }
            s->pst_b = q;
        }
    }
    /* CSR by i (counting sort), then j ascending within each row: the list does
     * not depend on the grid's pair order.  The passes over the particles are
     * threaded (each row its own; the prefix sum is exact in any grouping), the
     * two over the pairs are not (a few per particle, one store each). */
    const int nt = rp_threads_for(s->threads, N);
    uint32_t* row = s->row_b;
    uint32_t* col = s->col_b;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i <= N; i++) row[i] = 0;
    for (size_t p = 0; p < np; p++) row[s->pairs[p].i + 1]++;
    rp_prefix_sum(row + 1, N, nt);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++) s->cursor[i] = row[i];
    for (size_t p = 0; p < np; p++) col[s->cursor[s->pairs[p].i]++] = s->pairs[p].j;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++){
        for (uint32_t a = row[i] + 1; a < row[i + 1]; a++){
            const uint32_t v = col[a];
            uint32_t b = a;
            while (b > row[i] && col[b - 1] > v){
                col[b] = col[b - 1];
                b--;
            }
            col[b] = v;
        }
    }
    /* Carry the flags over: both rows are sorted by j. */
    uint8_t* flag = s->flag_b;
    memset(flag, 0, np);
    if (s->N_list == N && s->N_list > 0){
        #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
        for (size_t i = 0; i < N; i++){
            uint32_t a = s->row[i];
            const uint32_t a_end = s->row[i + 1];
            for (uint32_t b = row[i]; b < row[i + 1] && a < a_end; b++){
                while (a < a_end && s->col[a] < col[b]) a++;
                if (a < a_end && s->col[a] == col[b]){
                    flag[b] = s->flag[a];
                    if (s->has_pst) s->pst_b[b] = s->pst[a];
                }
            }
        }
    }else{
        s->pub.counters.memory_valid = 0;
    }
    /* Swap buffers. */
    uint32_t* t32; uint8_t* t8; size_t tc;
    t32 = s->row; s->row = s->row_b; s->row_b = t32;
    tc = s->cap_row; s->cap_row = s->cap_row_b; s->cap_row_b = tc;
    t32 = s->col; s->col = s->col_b; s->col_b = t32;
    t8 = s->flag; s->flag = s->flag_b; s->flag_b = t8;
    struct rp_pair_state* tp = s->pst; s->pst = s->pst_b; s->pst_b = tp;
    tc = s->cap_list; s->cap_list = s->cap_list_b; s->cap_list_b = tc;
    s->N_list = N;
    s->list_gen++;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++){
        double* q = s->ref + 4*i;
        q[0] = s->body[i].x; q[1] = s->body[i].y; q[2] = s->body[i].z; q[3] = s->body[i].r;
    }
    s->t_build = r->t;
    s->range_build = range;
    s->skin_build = skin;
    s->skin_param_build = s->pub.params.skin;
    s->box_build = *box;
    s->need_build = 0;
    s->pub.counters.builds++;
    return 0;
}

/* 1 if some pair outside the list may now touch (see the head comment), from
 * the largest squared displacement u2max relative to the shear flow since the
 * build (taken in rp_contacts_prepare's copy loop). */
static int rp_contacts_list_stale(const struct reb_simulation* r, const struct rp_contacts* s,
                                  const struct rp_box* box, double u2max, double margin){
    const double Psi_dt = box->Psi*(r->t - s->t_build);
    const double umax = sqrt(u2max);
    return 2.*umax + fabs(Psi_dt)*(s->range_build + 2.*umax) + margin >= s->skin_build;
}

/* Report the first invalid particle. */
static void rp_report_particle(struct reb_simulation* r, const struct reb_particle* ps, size_t N){
    for (size_t i = 0; i < N; i++){
        const struct reb_particle* p = &ps[i];
        if (!(isfinite(p->x) && isfinite(p->y) && isfinite(p->z)
              && isfinite(p->vx) && isfinite(p->vy) && isfinite(p->vz))){
            rp_fail(r, "ringplug contacts: particle %zu has a non-finite position or velocity "
                    "(x = %g, y = %g, z = %g m; v = %g, %g, %g m/s) at t = %.9g s.",
                    i, p->x, p->y, p->z, p->vx, p->vy, p->vz, r->t);
            return;
        }
        if (!(p->r > 0. && isfinite(p->r) && p->m > 0. && isfinite(p->m))){
            rp_fail(r, "ringplug contacts: particle %zu has radius %g m and mass %g kg; "
                    "contacts need both finite and > 0.", i, p->r, p->m);
            return;
        }
        if (!(fabs(p->x) < RP_POS_MAX && fabs(p->y) < RP_POS_MAX && fabs(p->z) < RP_POS_MAX)){
            rp_fail(r, "ringplug contacts: particle %zu is more than %g m from the origin "
                    "(x = %g, y = %g, z = %g m) at t = %.9g s.", i, RP_POS_MAX, p->x, p->y,
                    p->z, r->t);
            return;
        }
    }
    rp_fail(r, "ringplug contacts: a particle has a radius or mass of 1e300 or more.");
}

/* 1 if the simulation's integrator is ringplug's ghill (the only one that
 * calls the exact pair operator). */
static int rp_is_ghill(const struct reb_simulation* r){
    const char* name = r->integrator.name;
    return name != NULL && strcmp(name, "ghill") == 0;
}

/* IAS15's epsilon if the simulation runs IAS15 adaptive (epsilon > 0), else 0.
 * add_contacts sets epsilon = 0 (every step sim.dt); set back, the step grows
 * past a contact, and the step check below must name epsilon, not sim.dt. */
static double rp_ias15_epsilon(const struct reb_simulation* r){
    const char* name = r->integrator.name;
    if (name == NULL || strcmp(name, "ias15") != 0 || r->integrator.state == NULL) return 0.;
    const struct reb_integrator_ias15_state* s = r->integrator.state;
    return s->epsilon > 0. ? s->epsilon : 0.;
}

/* 1 if the step check below refuses a step dt. */
static int rp_dt_refused(const struct rp_contact_params* prm, double dt){
    return prm->check_dt && prm->t_contact > 0. && prm->min_steps > 0.
        && prm->min_steps*fabs(dt) > prm->t_contact;
}

/* The step check at a sampled evaluation: refuse a step shorter than
 * min_steps per contact (a contact spanning ~1 step gains energy with the
 * explicit force), warn once below 10 (FORCE scheme only; the effective law
 * of ringplug/contact.py measures what the step does).  Returns -1 if refused. */
static int rp_contacts_check_dt(struct reb_simulation* r, struct rp_contact_params* prm, int exact){
    if (!prm->check_dt || !(prm->t_contact > 0.)) return 0;
    const double dt = fabs(r->dt);
    const double eps = rp_ias15_epsilon(r);
    if (rp_dt_refused(prm, dt) && eps > 0.){
        rp_fail(r, "ringplug contacts: the step dt = %g s resolves a contact of t_contact = %g s "
                "in %.3g steps; at least %g are needed: IAS15 is adaptive again "
                "(sim.integrator.epsilon = %g) and its step grew: set sim.integrator.epsilon "
                "= 0 and sim.dt <= %g s.", dt, prm->t_contact, prm->t_contact/dt, prm->min_steps, eps,
                prm->t_contact/prm->min_steps);
        return -1;
    }
    if (rp_dt_refused(prm, dt)){
        rp_fail(r, "ringplug contacts: the step dt = %g s resolves a contact of t_contact = %g s "
                "in %.3g steps; at least %g are needed: shorten sim.dt (at most %g s) or "
                "lengthen t_contact.", dt, prm->t_contact, prm->t_contact/dt, prm->min_steps,
                prm->t_contact/prm->min_steps);
        return -1;
    }
    if (!exact && !prm->dt_warned && 10.*dt > prm->t_contact){
        char msg[512];
        snprintf(msg, sizeof msg,
                 "ringplug contacts: the step dt = %g s resolves a contact of t_contact = %g s "
                 "in only %.3g steps (fewer than 10): restitution and overlaps will be off%s.",
                 dt, prm->t_contact, prm->t_contact/dt,
                 eps > 0. ? " (IAS15 is adaptive again, sim.integrator.epsilon > 0: set it "
                            "to 0 for the fixed step sim.dt)" : "");
        reb_simulation_warning(r, msg);
        prm->dt_warned = 1;
    }
    return 0;
}

/* What the copy loop of an evaluation at r->t needs (contact_copy.h). */
static struct rp_contacts_copy rp_copy_make(const struct reb_simulation* r, struct rp_contacts* s,
                                            const struct rp_box* box, size_t N, double window,
                                            double kick){
    const int have_list = !s->need_build && N == s->N_list && N > 0;
    double in[3], quiet[3];
    rp_box_inner(box, in);
    rp_box_quiet(box, quiet);
    return (struct rp_contacts_copy){
        .in_x = in[0], .in_y = in[1], .in_z = in[2],
        .sep_x = quiet[0], .sep_y = quiet[1], .sep_z = quiet[2],
        .state = s, .box = *box, .psi = box->Psi,
        .psi_dt = have_list ? box->Psi*(r->t - s->t_build) : 0.,
        .kick = kick, .ref = s->ref, .body = s->body,
        .with_window = window > 0., .with_list = have_list,
    };
}

/* Wrapped, checked copies of the particles and an up-to-date Verlet list.
 * `window` > 0 (s): the list must also hold every pair that may touch within
 * +-window/2 of now in free flight (the exact operator's window).  `kick` != 0
 * (s): first give every particle the kick v += a kick (ghill's half kick before
 * the exact operator), in the same loop: one pass over REBOUND's particles and
 * one threaded region fewer per step, the same operations per particle.
 * *kicked (may be NULL) is set to 1 once the kick is given.  Returns 0, or -1
 * after reporting an error (before the kick for the errors found before the
 * copy loop). */
/* The checks before the copy loop, in this order: 0 if they pass (then *box is
 * the box at r->t and the copies have room), else the first that fails. */
enum { RP_COPY_READY, RP_COPY_TOO_MANY, RP_COPY_BAD_BOX, RP_COPY_BAD_SKIN, RP_COPY_NO_MEMORY };
static int rp_copy_checks(const struct reb_simulation* r, struct rp_contacts* s, size_t N,
                          struct rp_box* box){
    const double skin = s->pub.params.skin;
    if (N >= UINT32_MAX) return RP_COPY_TOO_MANY;
    if (rp_box_of_simulation(r, box)) return RP_COPY_BAD_BOX;
    if (!(isfinite(skin) && skin >= 0.)) return RP_COPY_BAD_SKIN;
    if (rp_reserve_particles(s, N ? N : 1)) return RP_COPY_NO_MEMORY;
    return RP_COPY_READY;
}

static int rp_contacts_prepare(struct reb_simulation* r, struct rp_contacts* s,
                               struct reb_particle* ps, size_t N, struct rp_box* box,
                               double window, double kick, int* kicked){
    struct rp_contact_params* const prm = &s->pub.params;
    switch (rp_copy_checks(r, s, N, box)){
    case RP_COPY_READY:
        break;
    case RP_COPY_TOO_MANY:
        rp_fail(r, "ringplug contacts: more than 2^32 - 2 particles.");
        return -1;
    case RP_COPY_BAD_BOX:
        rp_fail(r, "ringplug contacts: unsupported boundary or a box with a non-finite or "
                   "non-positive size (root_size, N_root_x/y/z) or shear rate (OMEGA).");
        return -1;
    case RP_COPY_BAD_SKIN:
        rp_fail(r, "ringplug contacts: the skin must be finite and >= 0 m.");
        return -1;
    default:
        rp_fail(r, "ringplug contacts: out of memory.");
        return -1;
    }
    /* Wrapped copies; all checks folded into one flag so the loop stays lean.
     * The same loop takes each particle's displacement since the list was built
     * (the staleness test), when a list for these particles exists.  Threads:
     * each iteration writes its own body; max and & reductions are exact in
     * any order.  Done already when ghill ran it in its first loop. */
    double rmax = 0., v2max = 0., u2max = 0.;
    int ok = 1, radius_changed = 0;
    if (kicked) *kicked = 1;
    if (s->copied && s->copied_step == r->steps_done && s->copied_N == N){
        const struct rp_contacts_copy_sums* c = &s->copied_sums;
        s->folded_copies++;
        rmax = c->rmax;
        v2max = c->v2max;
        u2max = c->u2max;
        ok = c->ok;
        radius_changed = c->radius_changed;
    }else{
        const struct rp_contacts_copy shared = rp_copy_make(r, s, box, N, window, kick);
        const int nt = rp_threads_for(s->threads, N);
        RP_PROF(3, 0);
        if (nt > 1){
            #pragma omp parallel num_threads(nt) \
                reduction(max:rmax, v2max, u2max) reduction(&:ok) reduction(|:radius_changed)
            {
            RP_PROF(3, 1);
            /* A private copy: the loop must not reload shared state through pointers. */
            const struct rp_contacts_copy cp = shared;
            struct reb_particle* const pp = ps;
            #pragma omp for schedule(static) nowait
            for (size_t i = 0; i < N; i++){
                rp_contacts_copy_one(&cp, &pp[i], i, &rmax, &v2max, &u2max, &ok,
                                     &radius_changed);
            }
            RP_PROF(3, 2);
            }
        }else{   /* no region: libgomp would allocate and free a team of one for it */
            RP_PROF(3, 1);
            for (size_t i = 0; i < N; i++){
                rp_contacts_copy_one(&shared, &ps[i], i, &rmax, &v2max, &u2max, &ok,
                                     &radius_changed);
            }
            RP_PROF(3, 2);
        }
        RP_PROF(3, 3);
    }
    s->copied = 0;
    if (!ok){
        rp_report_particle(r, ps, N);
        return -1;
    }
    /* Reach the window needs beyond touching: the relative speed of a pair within
     * range is below 2 v_max + |Psi| range; twice that, because the contacts of
     * the step itself change velocities. */
    double margin = 0.;
    if (window > 0.){
        const double range = 2.*rmax + prm->skin;
        margin = (2.*sqrt(v2max) + fabs(box->Psi)*range)*window;
        if (!isfinite(margin)) margin = 0.;
    }
    const double skin = prm->skin > 2.*margin ? prm->skin : 2.*margin;
    int build = s->need_build || N != s->N_list || prm->skin == 0. || prm->skin != s->skin_param_build
                || !rp_box_same(box, &s->box_build);
    if (!build) build = radius_changed || rp_contacts_list_stale(r, s, box, u2max, margin);
    RP_PROF(12, 0);
    if (build && rp_contacts_build(r, s, box, N, rmax, skin)) return -1;
    RP_PROF(12, 3);
    return 0;
}

/* Report a pair overlapping by more than the smaller radius. */
static void rp_report_pass_through(struct reb_simulation* r, struct rp_contacts* s, size_t i,
                                   uint32_t j, double delta, double rmin, double max_rel){
    s->pub.counters.max_overlap = max_rel;
    /* REBOUND keeps 254 characters of a message: this one, advice included, takes
     * at most 241 (particle indices of 8 digits). */
    rp_fail(r, "ringplug contacts: particles %zu and %u overlap by %.4g m (smaller radius "
            "%.4g m) at t = %.9g s: passing through each other; contacts too soft for these "
            "impacts (shorten t_contact, raise k) or sim.dt too long.", i, j, delta, rmin, r->t);
}

#define RP_PI 3.14159265358979323846

struct rp_osc {
    double w2, a, wd;   /* omega^2, damping rate, |omega^2 - a^2|^(1/2) */
    double slow;        /* overdamped: the slow decay rate a - wd (no cancellation) */
    int regime;         /* -1 underdamped, 0 critical, +1 overdamped */
};

static struct rp_osc rp_osc_make(double w, double a){
    struct rp_osc o = {.w2 = w*w, .a = a, .wd = 0., .slow = 0., .regime = 0};
    if (a < w){
        o.regime = -1;
        o.wd = sqrt((w - a)*(w + a));
    }else if (a > w){
        o.regime = 1;
        o.wd = sqrt((a - w)*(a + w));
        o.slow = o.w2/(a + o.wd);
    }
    return o;
}

/* e^{-a t} times (cos, sin/wd) of the oscillator (cosh, sinh/wd overdamped; 1, t critical). */
static void rp_osc_ec_es(const struct rp_osc* o, double t, double* EC, double* ES){
    if (o->regime < 0){
        const double E = exp(-o->a*t);
        *EC = E*cos(o->wd*t);
        *ES = E*sin(o->wd*t)/o->wd;
    }else if (o->regime > 0){
        const double Ep = exp(-o->slow*t), x = 2.*o->wd*t;
        *EC = 0.5*Ep*(1. + exp(-x));
        *ES = -0.5*Ep*expm1(-x)/o->wd;
    }else{
        const double E = exp(-o->a*t);
        *EC = E;
        *ES = E*t;
    }
}

static void rp_osc_evolve_with(const struct rp_osc* o, double EC, double ES, double* d,
                               double* u){
    const double d0 = *d, u0 = *u;
    *d = d0*(EC + o->a*ES) + u0*ES;
    *u = u0*(EC - o->a*ES) - d0*o->w2*ES;
}

static void rp_osc_evolve(const struct rp_osc* o, double t, double* d, double* u){
    double EC, ES;
    rp_osc_ec_es(o, t, &EC, &ES);
    rp_osc_evolve_with(o, EC, ES, d, u);
}

/* What the exact operator's pairs of one oscillator share in a step: a contact
 * that lasts a whole half step evolves over t (EC, ES at t, the same bits as
 * rp_osc_ec_es's), and an overdamped contact's end lies at or after t when the
 * atanh argument of rp_osc_end_after is at least q_after (tanh(wd t) raised by
 * 1e-12 twice, far above the rounding of tanh, atanh and the division by wd;
 * infinity where not used). */
struct rp_osc_step {
    double t, EC, ES, q_after;
};

static struct rp_osc_step rp_osc_step_make(const struct rp_osc* o, double t){
    struct rp_osc_step c = {.t = t, .q_after = INFINITY};
    rp_osc_ec_es(o, t, &c.EC, &c.ES);
    if (o->regime > 0 && t > 0.) c.q_after = tanh(o->wd*t*(1. + 1e-12))*(1. + 1e-12);
    return c;
}

/* Time from (d, u) in contact to the first zero of f = omega^2 d + 2a u (inf if
 * none); overdamped, also inf where the atanh argument is >= q_after (the zero
 * lies at or after the step's t then: rp_osc_step). */
static double rp_osc_end_after(const struct rp_osc* o, double d, double u, double q_after){
    const double f0 = o->w2*d + 2.*o->a*u;
    const double g0 = o->w2*u - 2.*o->a*(o->w2*d + 2.*o->a*u);   /* f'(0) */
    const double B = f0*o->a + g0;   /* f(t) e^{at} = f0 C + B S */
    if (o->regime < 0){
        return (atan2(B/o->wd, f0) + 0.5*RP_PI)/o->wd;
    }else if (o->regime > 0){
        const double Bw = B/o->wd;
        if (!(Bw < -f0)) return INFINITY;
        const double x = -f0/Bw;
        if (x >= q_after) return INFINITY;
        return atanh(x)/o->wd;
    }
    return B < 0. ? -f0/B : INFINITY;
}

static double rp_osc_end(const struct rp_osc* o, double d, double u){
    return rp_osc_end_after(o, d, u, INFINITY);
}

/* The clipped law's head-on impact at damping ratio zeta, in closed form. */
void rp_clipped_impact(double zeta, double* eps, double* tau){
    const struct rp_osc o = rp_osc_make(1., zeta);
    double d = 0., u = 1.;
    const double te = rp_osc_end(&o, d, u);
    rp_osc_evolve(&o, te, &d, &u);
    *eps = -u;
    *tau = te;
}

double rp_zeta_for_eps(double eps){
    if (!(eps < 1.)) return 0.;
    if (!(eps > 0.)) return INFINITY;
    double e, t;
    double lo = 0., hi = 1.;
    rp_clipped_impact(hi, &e, &t);
    while (e > eps && hi < 1e12){
        lo = hi;
        hi *= 2.;
        rp_clipped_impact(hi, &e, &t);
    }
    if (e > eps) return hi;
    /* Illinois false position on ln eps(zeta) - ln eps, monotone in zeta. */
    const double target = log(eps);
    double glo, ghi = log(e) - target;
    rp_clipped_impact(lo, &e, &t);
    glo = log(e) - target;
    int side = 0;
    for (int it = 0; it < 200 && hi - lo > 1e-15*hi; it++){
        const double z = (lo*ghi - hi*glo)/(ghi - glo);
        rp_clipped_impact(z, &e, &t);
        const double g = log(e) - target;
        if (g == 0.) return z;
        if (g > 0.){
            lo = z; glo = g;
            if (side == 1) ghi *= 0.5;
            side = 1;
        }else{
            hi = z; ghi = g;
            if (side == -1) glo *= 0.5;
            side = -1;
        }
    }
    return 0.5*(lo + hi);
}

/* The restitution of a contact starting at normal approach speed v (m/s). */
static double rp_contact_eps(const struct rp_contact_params* prm, double v){
    if (prm->eps_law != RP_EPS_BRIDGES) return -1.;   /* the calibration's */
    if (!(v > prm->eps_v_c) || prm->eps_p == 0.) return 1.;
    return pow(v/prm->eps_v_c, -prm->eps_p);
}

/* Choose a starting contact's law (normal approach speed v, m/s) and reset its
 * tangential spring.  Constant eps: the calibration (omega0, zeta).  Bridges: the
 * damping ratio of eps(v) and omega = tau(zeta)/t_contact, so every contact lasts
 * t_contact, whatever its restitution. */
static void rp_contact_onset(const struct rp_contact_params* prm, double v,
                             struct rp_pair_state* st){
    const double eps = rp_contact_eps(prm, v);
    if (eps < 0.){
        st->w = prm->omega0;
        st->a = prm->zeta*prm->omega0;
    }else{
        double e, tau;
        const double zeta = rp_zeta_for_eps(eps);
        rp_clipped_impact(zeta, &e, &tau);
        st->w = tau/prm->t_contact;
        st->a = zeta*st->w;
    }
    st->xi[0] = st->xi[1] = st->xi[2] = 0.;
}

/* ------------------------------------------------------------- friction --- */
/*
 * Tangential spring-dashpot with a Coulomb limit (Cundall & Strack 1979), for
 * homogeneous spheres (moment of inertia I = 2/5 m R^2).  With n from j' to i,
 * the contact point's relative velocity is
 *     vc = vi - vj' - (Ri wi + Rj wj) x n,     vt = vc - (vc.n) n,
 * the spring xi (kept in the tangent plane) integrates vt, and the tangential
 * force on i is Ft = -kt xi - ct vt, limited to mu |Fn| (sliding: the spring is
 * reset to xi = -(Ft + ct vt)/kt, Luding's rule).  Torques -Ri n x Ft on i and
 * -Rj n x Ft on j.  A sticking contact's tangential motion is then the oscillator
 * mt xi'' + ct xi' + kt xi = 0 with 1/mt = 1/m* + Ri^2/Ii + Rj^2/Ij; kt = mt (wd^2
 * + at^2), ct = 2 mt at with wd = pi/t_contact, at = -ln(eps_t)/t_contact, so a
 * sticking contact of duration t_contact leaves vt' = -eps_t vt.  Integrated in
 * ghill's kick: xi += vt dt and w += torque/I dt at its one (mid-step) evaluation.
 * Spins are in the rotating frame of the patch (0: synchronous rotation); the
 * frame's rotation drops out of vc, the two contact points coinciding.
 */
struct rp_tangential {
    double mu, wt2, at2, dt;   /* mu; wd^2 + at^2 (1/s^2); 2 at (1/s); the step (s) */
};

static void rp_tangential_make(const struct rp_contact_params* prm, double dt,
                               struct rp_tangential* t){
    const double wd = RP_PI/prm->t_contact, at = -log(prm->eps_t)/prm->t_contact;
    t->mu = prm->mu;
    t->wt2 = wd*wd + at*at;
    t->at2 = 2.*at;
    t->dt = dt;
}

/* The tangential force on i (ft) of an overlapping pair with normal force Fn >= 0;
 * adds the torques.  since > 0: the contact started this evaluation, `since`
 * seconds ago (the spring starts from vt times that); < 0: an ongoing contact. */
static void rp_tangential_force(const struct rp_tangential* t, struct rp_pair_state* st,
                                const double* spin, double* torque, size_t i, size_t j,
                                double Ri, double Rj, double mi, double mj, double mstar,
                                const double n[3], const double v[3], double Fn, double since,
                                double ft[3]){
    const double* wi = spin + 3*i;
    const double* wj = spin + 3*j;
    const double q[3] = {Ri*wi[0] + Rj*wj[0], Ri*wi[1] + Rj*wj[1], Ri*wi[2] + Rj*wj[2]};
    double vc[3] = {v[0] - (q[1]*n[2] - q[2]*n[1]), v[1] - (q[2]*n[0] - q[0]*n[2]),
                    v[2] - (q[0]*n[1] - q[1]*n[0])};
    const double vcn = vc[0]*n[0] + vc[1]*n[1] + vc[2]*n[2];
    const double vt[3] = {vc[0] - vcn*n[0], vc[1] - vcn*n[1], vc[2] - vcn*n[2]};
    double* xi = st->xi;
    if (since >= 0.){
        const double h = since < t->dt ? since : t->dt;
        for (int a = 0; a < 3; a++) xi[a] = vt[a]*h;
    }else{
        /* Rotate the spring into the current tangent plane, keeping its length. */
        const double xn = xi[0]*n[0] + xi[1]*n[1] + xi[2]*n[2];
        const double l2 = xi[0]*xi[0] + xi[1]*xi[1] + xi[2]*xi[2];
        for (int a = 0; a < 3; a++) xi[a] -= xn*n[a];
        const double p2 = xi[0]*xi[0] + xi[1]*xi[1] + xi[2]*xi[2];
        if (p2 > 0.){
            const double f = sqrt(l2/p2);
            for (int a = 0; a < 3; a++) xi[a] *= f;
        }
        for (int a = 0; a < 3; a++) xi[a] += vt[a]*t->dt;
    }
    const double mt = 1./(1./mstar + 2.5/mi + 2.5/mj);
    const double kt = mt*t->wt2, ct = mt*t->at2;
    for (int a = 0; a < 3; a++) ft[a] = -kt*xi[a] - ct*vt[a];
    const double f2 = ft[0]*ft[0] + ft[1]*ft[1] + ft[2]*ft[2];
    const double lim = t->mu*Fn;
    if (f2 > lim*lim){
        const double sc = f2 > 0. ? lim/sqrt(f2) : 0.;
        for (int a = 0; a < 3; a++){
            ft[a] *= sc;
            xi[a] = -(ft[a] + ct*vt[a])/kt;
        }
    }
    const double nf[3] = {n[1]*ft[2] - n[2]*ft[1], n[2]*ft[0] - n[0]*ft[2],
                          n[0]*ft[1] - n[1]*ft[0]};
    for (int a = 0; a < 3; a++){
        torque[3*i + a] -= Ri*nf[a];
        torque[3*j + a] -= Rj*nf[a];
    }
}

/* Spins and torques for N particles (zero spins at the first use).  Returns 0, or
 * -1 after reporting an error. */
static int rp_contacts_spin_ready(struct reb_simulation* r, struct rp_contacts* s, size_t N){
    if (s->spin == NULL){
        s->spin = calloc(3*(N ? N : 1), sizeof(double));
        s->spin_N = N;
        if (s->spin == NULL){
            rp_fail(r, "ringplug contacts: out of memory for the spins.");
            return -1;
        }
    }
    if (N != s->spin_N){
        rp_fail(r, "ringplug contacts: the simulation has %zu particles, its spins are for "
                "%zu: particles cannot be added or removed with friction.", N, s->spin_N);
        return -1;
    }
    if (s->torque == NULL) s->torque = malloc(3*(N ? N : 1)*sizeof(double));
    if (s->torque == NULL){
        rp_fail(r, "ringplug contacts: out of memory for the torques.");
        return -1;
    }
    memset(s->torque, 0, 3*N*sizeof(double));
    return 0;
}

static void rp_spin_kick(struct rp_contacts* s, const struct reb_particle* ps, size_t N, double dt){
    for (size_t i = 0; i < N; i++){
        const double f = dt/(0.4*ps[i].m*ps[i].r*ps[i].r);
        s->spin[3*i] += f*s->torque[3*i];
        s->spin[3*i + 1] += f*s->torque[3*i + 1];
        s->spin[3*i + 2] += f*s->torque[3*i + 2];
    }
}

/* What a sampled evaluation (force scheme) or step (exact scheme) adds to the
 * counters and the pressure sums; both schemes record through here. */
static void rp_record_sample(const struct reb_simulation* r, struct rp_contacts* s,
                             uint64_t impacts, uint64_t overlapping, double Fz, double Fx,
                             const double W[9]){
    struct rp_contact_counters* const cnt = &s->pub.counters;
    cnt->impacts += impacts;
    cnt->overlapping = overlapping;
    cnt->samples++;
    cnt->last_step = r->steps_done;
    cnt->have_sampled = 1;
    cnt->memory_valid = 1;
    struct rp_contact_sums* const sums = &s->pub.sums;
    sums->samples++;
    sums->Fz_cross += Fz;
    sums->Fx_cross += Fx;
    for (int a = 0; a < 9; a++) sums->virial[a] += W[a];
}

/* The force scheme's first pass for row i: which of its list entries overlap (ov,
 * row_ov[i]), and the flags of the others (writes row i's entries only). */
static inline void rp_overlap_row(const struct rp_box* box, const struct rp_body* body,
                                  const uint32_t* row, const uint32_t* col, uint8_t* ov,
                                  uint8_t* flag, uint8_t* row_ov, size_t i, int sample,
                                  int ext){
    const struct rp_body bi = body[i];
    uint8_t any = 0;
    for (uint32_t p = row[i]; p < row[i + 1]; p++){
        const struct rp_body* bj = &body[col[p]];
        double dx, dy, dz, dvy;
        rp_box_separation(box, &bi, bj, &dx, &dy, &dz, &dvy);
        const double R = bi.r + bj->r;
        const uint8_t o = dx*dx + dy*dy + dz*dz < R*R;
        ov[p] = o;
        any |= o;
        if (!o){
            if (sample) flag[p] = 0;
            else if (ext) flag[p] &= (uint8_t)~RP_FLAG_LAW;
        }
    }
    row_ov[i] = any;
}

static void rp_contacts_update(struct reb_simulation* const r, struct rebx_force* const force,
                               struct reb_particle* const ps, const int N_in){
    struct rp_contacts* s = rp_force_state(r, force);
    if (s == NULL){
        rp_fail(r, "ringplug contacts: the force has lost its state.");
        return;
    }
    struct rp_contact_params* const prm = &s->pub.params;
    struct rp_contact_counters* const cnt = &s->pub.counters;
    cnt->evaluations++;
    /* Under ghill the EXACT scheme acts through rp_contacts_operator instead. */
    if (prm->scheme == RP_CONTACT_SCHEME_EXACT && rp_is_ghill(r)) return;
    const size_t N = N_in > 0 ? (size_t)N_in : 0;
    struct rp_box box;
    if (rp_contacts_prepare(r, s, ps, N, &box, 0., 0., NULL)) return;
    const int sample = !cnt->have_sampled || r->steps_done != cnt->last_step;
    if (sample && rp_contacts_check_dt(r, prm, 0)) return;
    const int friction = prm->mu > 0.;
    if (friction && !rp_is_ghill(r)){
        /* add_contacts refuses this; the integrator was changed afterwards */
        rp_fail(r, "ringplug contacts: friction needs the ghill integrator (spins are "
                "kicked with its one force evaluation per step), not '%s'.",
                r->integrator.name ? r->integrator.name : "?");
        return;
    }
    if (friction && rp_contacts_spin_ready(r, s, N)) return;

    /* The pair loop, in two passes.  First (threaded, one row per iteration,
     * writing only that row's entries): which list entries overlap; the flags
     * of the others.  Then, serially and in list order, the overlapping pairs
     * only (most entries are not: skin), accumulating straight into REBOUND's
     * accelerations: the sums run in the same order whatever the threads. */
    const struct rp_body* const body = s->body;
    const uint32_t* const row = s->row;
    const uint32_t* const col = s->col;
    uint8_t* const flag = s->flag;
    const size_t n_list = N ? row[N] : 0;
    if (rp_reserve_marks(s, n_list, N)){
        rp_fail(r, "ringplug contacts: out of memory.");
        return;
    }
    uint8_t* const ov = s->mark;
    uint8_t* const row_ov = s->pmark;
    const int ext = s->has_pst;
    const int nt = rp_threads_for(s->threads, n_list > N ? n_list : N);
    if (nt > 1){
        #pragma omp parallel for schedule(static) num_threads(nt)
        for (size_t i = 0; i < N; i++){
            rp_overlap_row(&box, body, row, col, ov, flag, row_ov, i, sample, ext);
        }
    }else{   /* no region: libgomp would allocate and free a team of one for it */
        for (size_t i = 0; i < N; i++){
            rp_overlap_row(&box, body, row, col, ov, flag, row_ov, i, sample, ext);
        }
    }
    const int calibrated = prm->omega0 > 0.;
    const double w2 = prm->omega0*prm->omega0, zw2 = 2.*prm->zeta*prm->omega0;
    const double kf = prm->k, cf = prm->c;
    const double vmin = prm->min_impact_speed;
    const int count_impacts = cnt->memory_valid;
    uint64_t overlapping = 0, impacts = 0;
    double max_rel = cnt->max_overlap;
    double Fz = 0., Fx = 0., W[9] = {0.};
    /* Bridges restitution or friction: each contact's own law and spring. */
    struct rp_pair_state* const pst = s->pst;
    struct rp_tangential tl = {0};
    if (friction) rp_tangential_make(prm, fabs(r->dt), &tl);
    for (size_t i = 0; i < N; i++){
        if (!row_ov[i]) continue;
        const struct rp_body bi = body[i];
        double aix = 0., aiy = 0., aiz = 0.;
        for (uint32_t p = row[i]; p < row[i + 1]; p++){
            if (!ov[p]) continue;
            const uint32_t j = col[p];
            const struct rp_body* bj = &body[j];
            double dx, dy, dz, dvy;
            rp_box_separation(&box, &bi, bj, &dx, &dy, &dz, &dvy);
            const double d2 = dx*dx + dy*dy + dz*dz;
            const double R = bi.r + bj->r;
            const double d = sqrt(d2);
            const double delta = R - d;
            const double rmin = bi.r < bj->r ? bi.r : bj->r;
            const double rel = delta/rmin;
            max_rel = rel > max_rel ? rel : max_rel;
            if (!(delta <= rmin)){
                rp_report_pass_through(r, s, i, j, delta, rmin, max_rel);
                return;
            }
            /* n points from j' to i. */
            const double inv_d = 1./d;
            const double nx = -dx*inv_d, ny = -dy*inv_d, nz = -dz*inv_d;
            const double vn = (bi.vx - bj->vx)*nx + (bi.vy - bj->vy - dvy)*ny + (bi.vz - bj->vz)*nz;
            const double mstar = bi.m*bj->m/(bi.m + bj->m);
            double F;
            int onset = 0;
            if (ext){
                struct rp_pair_state* const st = &pst[p];
                if (!(flag[p] & RP_FLAG_LAW)){
                    rp_contact_onset(prm, -vn, st);
                    flag[p] |= RP_FLAG_LAW;
                    onset = 1;
                }
                F = mstar*(st->w*st->w*delta - 2.*st->a*vn);
            }else{
                F = calibrated ? mstar*(w2*delta - zw2*vn) : kf*delta - cf*vn;
            }
            F = F > 0. ? F : 0.;
            double fx = F*nx, fy = F*ny, fz = F*nz;
            if (friction){
                const double n[3] = {nx, ny, nz};
                const double v[3] = {bi.vx - bj->vx, bi.vy - bj->vy - dvy, bi.vz - bj->vz};
                double ft[3];
                rp_tangential_force(&tl, &pst[p], s->spin, s->torque, i, j, bi.r, bj->r,
                                    bi.m, bj->m, mstar, n, v, F,
                                    onset ? (vn < 0. ? delta/(-vn) : 0.5*tl.dt) : -1., ft);
                fx += ft[0]; fy += ft[1]; fz += ft[2];
            }
            const double ri = 1./bi.m, rj = 1./bj->m;
            aix += fx*ri; aiy += fy*ri; aiz += fz*ri;
            ps[j].ax -= fx*rj; ps[j].ay -= fy*rj; ps[j].az -= fz*rj;
            if (sample){
                overlapping++;
                if (!(flag[p] & RP_FLAG_CONTACT) && count_impacts && -vn >= vmin) impacts++;
                flag[p] |= RP_FLAG_CONTACT;
                if (F > 0.) cnt->contact_time += fabs(r->dt);
                const double zj = bi.z + dz, xj = bi.x + dx;
                if (bi.z*zj < 0.) Fz += bi.z > 0. ? fz : -fz;
                if (bi.x*xj < 0.) Fx += bi.x > 0. ? fx : -fx;
                /* ri - rj' = d n */
                const double dn[3] = {d*nx, d*ny, d*nz};
                const double f[3] = {fx, fy, fz};
                for (int a = 0; a < 3; a++){
                    for (int c = 0; c < 3; c++) W[3*a + c] += dn[a]*f[c];
                }
            }
        }
        ps[i].ax += aix; ps[i].ay += aiy; ps[i].az += aiz;
    }
    cnt->max_overlap = max_rel;
    if (friction) rp_spin_kick(s, ps, N, fabs(r->dt));
    if (sample) rp_record_sample(r, s, impacts, overlapping, Fz, Fx, W);
}

int* rp_contacts_threads_slot(struct reb_simulation* r, struct rebx_force* f){
    if (f->update_accelerations != rp_contacts_update) return NULL;
    struct rp_contacts* s = rp_force_state(r, f);
    return s ? &s->threads : NULL;
}

/* ------------------------------------------------- exact pair operator --- */
/*
 * The normal relative motion of an isolated pair under the clipped law is
 * piecewise linear and solvable in closed form.  With the overlap d, its rate
 * u = d' = -vn, omega = sqrt(k/m*) and a = c/(2 m*) (= zeta omega):
 *   free flight     d(t) = d + u t, until d = 0 with u > 0 (touch);
 *   in contact      d'' + 2a d' + omega^2 d = 0 while f = omega^2 d + 2a u > 0
 *                   (f = F/m*, the clipped force), a damped oscillator
 *                   (under-, critically or overdamped; eps = 0.1 is overdamped);
 *   contact ends    at the first zero of f, which obeys the same linear ODE, so
 *                   the zero has a closed form (atan2 or atanh, no iteration);
 *   free flight     again, separating (a clipped contact cannot re-engage).
 * P(h) is this flow over a time h.  ghill applies
 *   C = F(-h/2) o P(h) o F(-h/2)
 * (F: free relative flight) between its two half drifts, which for an isolated
 * pair compose to F(h/2) C F(h/2) = P(h): the impact is exact at any step,
 * whatever the touch phase.  C is split at the mid-step as
 *   C = [F(-h/2) P(h/2)] o [P(h/2) F(-h/2)]
 * and the pairs are swept in list order for the first factor and in reverse
 * order for the second, a symmetric composition for particles with several
 * contacts (exact again for an isolated pair).  The normal n is the pair's
 * direction at mid-step, kept for the step (its rotation over a step is
 * second order in the tangential displacement); positions and velocities
 * change along n only, by m_j/M and -m_i/M of the pair's change, so momentum
 * and the centre of mass are kept.
 */
/* The flow P(h) of (d, u); returns the time spent in contact, sets *in_contact
 * to whether the pair is in contact at the end.  st: NULL, or what the pairs of
 * oscillator o share in this step (used where the contact time left is st->t). */
static double rp_pair_flow(const struct rp_osc* o, const struct rp_osc_step* st, double h,
                           double* d, double* u, int* in_contact){
    double t = 0., tc = 0.;
    *in_contact = 0;
    const double f = o->w2*(*d) + 2.*o->a*(*u);
    int contact = *d >= 0. && (f > 0. || (f == 0. && *u > 0.));
    if (!contact){
        if (*d < 0. && *u > 0. && -(*d) < (*u)*h){
            t = -(*d)/(*u);            /* touch */
            *d = 0.;
            contact = 1;
        }else{
            *d += (*u)*h;
            return 0.;
        }
    }
    const double rest = h - t;
    /* a contact time left of st->t: te is only compared with it where te >= rest */
    const int shared = st != NULL && rest == st->t;
    const double te = rp_osc_end_after(o, *d, *u, shared ? st->q_after : INFINITY);
    if (te >= rest){
        if (shared) rp_osc_evolve_with(o, st->EC, st->ES, d, u);
        else rp_osc_evolve(o, rest, d, u);
        *in_contact = 1;
        return rest;
    }
    rp_osc_evolve(o, te, d, u);
    tc = te;
    *d += (*u)*(rest - te);
    return tc;
}

struct rp_op_sums {
    uint64_t impacts, in_contact;
    double contact_time, max_rel;
    double Fz, Fx, W[9];
};

/* An error of rp_op_pair, reported by the sweeps' caller (rp_op_err_report): on
 * threads the pairs of several blocks run at once, and the report writes the
 * simulation's status. */
enum { RP_OP_SAME_POSITION = 1, RP_OP_PASS_THROUGH = 2 };
struct rp_op_err {
    int code;                        /* 0: none */
    size_t i;
    uint32_t j;
    double delta, rmin;
};

/* One half of the operator on list pair p = (i, j): half 0 is P(h/2) F(-h/2),
 * half 1 is F(-h/2) P(h/2).  Returns 1 if it moved the pair, 0 if not, -1 on an
 * error (two bodies at the same position, or passing through each other: *err
 * says which, for the caller to report).  When it moved them, inc[0] and inc[1]
 * bound what it moved bodies i and j by: |dx| + h/2 |dv| (m; rp_reject_entries). */
static int rp_op_pair(struct rp_contacts* s, const struct rp_box* box,
                      struct reb_particle* ps, size_t i, uint32_t p, int half, double h,
                      const struct rp_osc* osc_cal, const struct rp_osc_step* st_cal,
                      int count_impacts, struct rp_op_sums* acc, double inc[2],
                      struct rp_op_err* err){
    struct rp_contact_params* const prm = &s->pub.params;
    struct rp_body* const bi = &s->body[i];
    const uint32_t j = s->col[p];
    struct rp_body* const bj = &s->body[j];
    double dx, dy, dz, dvy;
    rp_box_separation(box, bi, bj, &dx, &dy, &dz, &dvy);
    const double R = bi->r + bj->r;
    const double d2 = dx*dx + dy*dy + dz*dz;
    const double hh = 0.5*h;
    /* Cheap rejection: no touch within this half in free flight (the gap is at
     * least |u| h/2 away, bounded by the speeds, tested exactly below). */
    const double gap = sqrt(d2) - R;
    if (gap > 0.){
        const double vx = bi->vx - bj->vx, vy = bi->vy - bj->vy - dvy, vz = bi->vz - bj->vz;
        if (gap*gap > (vx*vx + vy*vy + vz*vz)*hh*hh){
            if (half == 1) s->flag[p] = 0;
            return 0;
        }
    }
    const double dist = gap + R;
    if (!(dist > 0.)){
        *err = (struct rp_op_err){RP_OP_SAME_POSITION, i, j, 0., 0.};
        return -1;
    }
    const double inv_d = 1./dist;
    const double nx = -dx*inv_d, ny = -dy*inv_d, nz = -dz*inv_d;   /* from j' to i */
    const double vn = (bi->vx - bj->vx)*nx + (bi->vy - bj->vy - dvy)*ny + (bi->vz - bj->vz)*nz;
    const double dm = -gap, um = -vn;
    const double M = bi->m + bj->m, mstar = bi->m*bj->m/M;
    struct rp_osc osc_fix;
    const struct rp_osc* osc = osc_cal;
    uint8_t* const flag = &s->flag[p];
    struct rp_pair_state law = {0};
    int onset = 0;
    if (s->has_pst){
        /* Bridges: the law of an ongoing contact, or of one that starts in this
         * half, from its free-flight approach speed um.  A pair keeps its law while
         * it overlaps, also after its clipped force has ended the contact: with
         * that law it cannot re-engage (with another it could). */
        const double d0 = half == 0 ? dm - um*hh : dm;
        if (*flag & RP_FLAG_LAW){
            law = s->pst[p];
            osc_fix = rp_osc_make(law.w, law.a);
            osc = &osc_fix;
        }else if (d0 >= 0. || (um > 0. && -d0 < um*hh)){
            rp_contact_onset(prm, um, &law);
            onset = 1;
            osc_fix = rp_osc_make(law.w, law.a);
            osc = &osc_fix;
        }
    }else if (osc == NULL){
        osc_fix = rp_osc_make(sqrt(prm->k/mstar), 0.5*prm->c/mstar);
        osc = &osc_fix;
    }
    const struct rp_osc_step* const st = osc == osc_cal ? st_cal : NULL;
    double d, u;
    int in_contact;
    double tc;
    if (half == 0){
        d = dm - um*hh;
        u = um;
        tc = rp_pair_flow(osc, st, hh, &d, &u, &in_contact);
    }else{
        d = dm;
        u = um;
        tc = rp_pair_flow(osc, st, hh, &d, &u, &in_contact);
    }
    const int keep_law = in_contact || d >= 0.;   /* overlapping at the half's end */
    if (half == 1) d -= u*hh;
    if (half == 1){
        if (in_contact) acc->in_contact++;
    }
    if (!(tc > 0.)){
        const uint8_t law_bit = (*flag & RP_FLAG_LAW) && keep_law ? RP_FLAG_LAW : 0u;
        if (half == 1) *flag = law_bit;
        else *flag = (uint8_t)((*flag & ~RP_FLAG_LAW) | law_bit);
        return 0;
    }
    /* A contact that starts in this step is an impact (approach speed um). */
    if (!(*flag & (RP_FLAG_CONTACT | RP_FLAG_HALF)) && count_impacts
        && um >= prm->min_impact_speed) acc->impacts++;
    if (half == 0) *flag |= RP_FLAG_HALF;
    else *flag = (uint8_t)in_contact;
    if (s->has_pst){
        if (keep_law){
            if (onset) s->pst[p] = law;
            *flag |= RP_FLAG_LAW;
        }else{
            *flag &= (uint8_t)~RP_FLAG_LAW;
        }
    }
    acc->contact_time += tc;
    const double dd = d - dm, du = u - um;
    const double wi = bj->m/M, wj = bi->m/M;
    const double pxi = -wi*dd, pxj = wj*dd, vvi = -wi*du, vvj = wj*du;
    /* 1 + 2^-30 covers |n| = 1 up to its rounding */
    inc[0] = (fabs(pxi) + hh*fabs(vvi))*(1. + 0x1p-30);
    inc[1] = (fabs(pxj) + hh*fabs(vvj))*(1. + 0x1p-30);
    bi->x += pxi*nx; bi->y += pxi*ny; bi->z += pxi*nz;
    bj->x += pxj*nx; bj->y += pxj*ny; bj->z += pxj*nz;
    bi->vx += vvi*nx; bi->vy += vvi*ny; bi->vz += vvi*nz;
    bj->vx += vvj*nx; bj->vy += vvj*ny; bj->vz += vvj*nz;
    struct reb_particle* const pi = &ps[i];
    struct reb_particle* const pj = &ps[j];
    pi->x += pxi*nx; pi->y += pxi*ny; pi->z += pxi*nz;
    pj->x += pxj*nx; pj->y += pxj*ny; pj->z += pxj*nz;
    pi->vx += vvi*nx; pi->vy += vvi*ny; pi->vz += vvi*nz;
    pj->vx += vvj*nx; pj->vy += vvj*ny; pj->vz += vvj*nz;
    /* Overlap check at the mid-step and the window's end. */
    const double rmin = bi->r < bj->r ? bi->r : bj->r;
    const double dmax = half == 0 ? (d > dm ? d : dm) : d + u*hh;
    const double rel = (dmax > d ? dmax : d)/rmin;
    acc->max_rel = rel > acc->max_rel ? rel : acc->max_rel;
    if (!(dmax <= rmin && d <= rmin)){
        *err = (struct rp_op_err){RP_OP_PASS_THROUGH, i, j, dmax > d ? dmax : d, rmin};
        return -1;
    }
    /* The step-averaged force on i of this half, for the pressure sums. */
    const double F = -mstar*du/h;
    const double fx = F*nx, fy = F*ny, fz = F*nz;
    const double zj = bi->z + dz, xj = bi->x + dx;
    if (bi->z*zj < 0.) acc->Fz += bi->z > 0. ? fz : -fz;
    if (bi->x*xj < 0.) acc->Fx += bi->x > 0. ? fx : -fx;
    const double dn[3] = {dist*nx, dist*ny, dist*nz};
    const double f[3] = {fx, fy, fz};
    for (int a = 0; a < 3; a++){
        for (int c = 0; c < 3; c++) acc->W[3*a + c] += dn[a]*f[c];
    }
    return 1;
}

/* The first EXACT-scheme contact state of the simulation, or NULL. */
static struct rp_contacts* rp_contacts_exact_state(struct reb_simulation* r){
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return NULL;
    for (const struct rebx_node* nd = rebx->additional_forces; nd; nd = nd->next){
        struct rebx_force* f = nd->object;
        if (f == NULL || f->update_accelerations != rp_contacts_update) continue;
        struct rp_contacts* s = rp_force_state(r, f);
        if (s && s->pub.params.scheme == RP_CONTACT_SCHEME_EXACT) return s;
    }
    return NULL;
}

/* The exact operator's sweeps in blocks (rp_sweeps).  Each sweep applies its
 * half of every pair's flow, one pair after the other; a pair's flow moves its two
 * bodies only, so two pairs without a common body commute bit for bit, but the
 * order of pairs sharing a body is the result.  From RP_SWEEP_BLOCKS_FROM
 * particles on the rows are cut into RP_SWEEP_BLOCKS blocks of B rows (a multiple
 * of 64, the sweeps' skips), and an entry (i, j) of a row of block k is local if
 * j < (k + 2) B: a block's local pairs then move bodies in [k B, (k + 2) B) only,
 * and the blocks k, k + 2, k + 4, ... touch disjoint bodies, entries and row
 * states.  The forward sweep runs the local pairs of the even blocks, then of the
 * odd ones (each block in list order, blocks of one parity at once on threads),
 * then the far entries in list order, on one thread; the backward sweep runs this
 * sequence in reverse.  The order is fixed by N and the pairs alone, never by the
 * threads nor by the list's other entries (which move nothing), so any thread
 * count, and a list built at another time (a resumed run), give the same bits.
 * In the cache order (order.c) a particle's partners lie within about two grid
 * columns of it, a few hundred places on, and nearly every entry is local (far:
 * the pairs across the box's x faces); in an array out of that order most are
 * far, and the sweeps are as serial as the list order's. */
#define RP_SWEEP_BLOCKS 32
#define RP_SWEEP_BLOCKS_FROM 8192

/* The blocks run on the threads when the last step's sweeps went through this
 * many entries or more, else on the calling thread (the same pairs in the same
 * order either way): a sparse ring sweeps a dozen entries per step, and the
 * threads' four barriers and hand-offs cost more than they share out (N = 14324,
 * tau0 = 0.05, 2 threads: 4.8 -> 10.8 us per step). */
#define RP_SWEEP_PARALLEL_MIN 256

/* The blocks and lend of the current list (see above). */
static void rp_sweep_plan(struct rp_contacts* s, size_t N){
    const uint32_t* const row = s->row;
    const uint32_t* const col = s->col;
    size_t B = N, nb = 1, n_far = 0;
    if (N >= s->block_from && N >= 2*64){
        const size_t per = 64*RP_SWEEP_BLOCKS;
        B = 64*((N + per - 1)/per);
        nb = (N + B - 1)/B;
    }
    if (nb > 1){
        for (size_t i = 0; i < N; i++){
            const size_t end = (i/B + 2)*B;
            uint32_t p = row[i];
            while (p < row[i + 1] && (size_t)col[p] < end) p++;
            s->lend[i] = p;
            n_far += row[i + 1] - p;
        }
    }else{
        B = N;
        if (N > 0) memcpy(s->lend, row + 1, N*sizeof(uint32_t));
    }
    s->sw_B = B;
    s->sw_nb = nb;
    s->n_far = n_far;
}

/* The transpose of entries [row[i], end[i]) of every row i into (tr, tc), by
 * partner (cursor: N scratch).  tr has N + 1 places, tc one per entry. */
static void rp_transpose_part(const uint32_t* row, const uint32_t* col, const uint32_t* start,
                              const uint32_t* end, size_t N, uint32_t* tr, uint32_t* tc,
                              uint32_t* cursor, int nt){
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t j = 0; j <= N; j++) tr[j] = 0;
    for (size_t i = 0; i < N; i++){
        const uint32_t p0 = start ? start[i] : row[i];
        for (uint32_t p = p0; p < end[i]; p++) tr[col[p] + 1]++;
    }
    rp_prefix_sum(tr + 1, N, nt);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t j = 0; j < N; j++) cursor[j] = tr[j];
    for (size_t i = 0; i < N; i++){
        const uint32_t p0 = start ? start[i] : row[i];
        for (uint32_t p = p0; p < end[i]; p++) tc[cursor[col[p]]++] = (uint32_t)i;
    }
}

/* The sweeps' plan (rp_sweep_plan), each entry's row (erow), and the list's
 * transposes (see struct rp_contacts) over the local and over the far entries,
 * if not made for this list yet.  Returns 0, or -1 (no memory). */
static int rp_list_transpose(struct rp_contacts* s, size_t N){
    if (s->t_gen == s->list_gen && s->t_gen != 0) return 0;
    const size_t n_list = N ? s->row[N] : 0;
    if (rp_grow((void**)&s->trow, &s->cap_trow, N + 1, sizeof(uint32_t))
        || rp_grow((void**)&s->tcol, &s->cap_tcol, n_list ? n_list : 1, sizeof(uint32_t))
        || rp_grow((void**)&s->erow, &s->cap_erow, n_list ? n_list : 1, sizeof(uint32_t))
        || rp_grow((void**)&s->lend, &s->cap_lend, N ? N : 1, sizeof(uint32_t))){
        return -1;
    }
    rp_sweep_plan(s, N);
    if (s->n_far > 0 && (rp_grow((void**)&s->ftrow, &s->cap_ftrow, N + 1, sizeof(uint32_t))
                         || rp_grow((void**)&s->ftcol, &s->cap_ftcol, s->n_far, sizeof(uint32_t))
                         || rp_grow((void**)&s->fdirty, &s->cap_fdirty, N, 1)
                         || rp_grow((void**)&s->frows, &s->cap_frows, N, sizeof(uint32_t))
                         || rp_grow((void**)&s->hasfar, &s->cap_hasfar, N, 1))){
        return -1;
    }
    s->n_frows = 0;
    if (s->n_far > 0){
        for (size_t i = 0; i < N; i++){
            const int has = s->lend[i] < s->row[i + 1];
            s->hasfar[i] = has ? 0xffu : 0u;
            if (has) s->frows[s->n_frows++] = (uint32_t)i;
        }
    }
    const int nt = rp_threads_for(s->threads, N);
    rp_transpose_part(s->row, s->col, NULL, s->lend, N, s->trow, s->tcol, s->cursor, nt);
    if (s->n_far > 0){
        rp_transpose_part(s->row, s->col, s->lend, s->row + 1, N, s->ftrow, s->ftcol, s->cursor,
                          nt);
    }
    for (size_t i = 0; i < N; i++){
        for (uint32_t p = s->row[i]; p < s->row[i + 1]; p++) s->erow[p] = (uint32_t)i;
    }
    s->t_gen = s->list_gen;
    return 0;
}

/* Body b has been moved by a pair, by at most inc (rp_op_pair): every row holding
 * it must be swept entry by entry from now on: its own and, through the
 * transpose, the rows i < b that hold it as a local entry (DIRTY), and those that
 * hold it as a far entry (fdirty, for the far entries' sweep).  A block's pairs
 * mark DIRTY rows of its own block [lo, hi) and of its two neighbours, which the
 * blocks on their other sides may mark at the same time: those with an atomic OR
 * (the neighbours do not run then: only the bit DIRTY is set in their states). */
static inline void rp_mark_dirty(uint8_t* rstate, size_t x, size_t lo, size_t hi){
    if (x - lo < hi - lo){
        rstate[x] |= RP_ROW_DIRTY;
    }else{
        #pragma omp atomic update
        rstate[x] |= RP_ROW_DIRTY;
    }
}

static inline void rp_mark_moved(struct rp_contacts* s, uint8_t* moved, double* bound,
                                 uint32_t b, double inc, size_t lo, size_t hi){
    if (moved[b]){
        bound[b] += inc;
        return;
    }
    moved[b] = 1;
    bound[b] = inc;
    rp_mark_dirty(s->rstate, b, lo, hi);
    for (uint32_t q = s->trow[b]; q < s->trow[b + 1]; q++){
        rp_mark_dirty(s->rstate, s->tcol[q], lo, hi);
    }
    if (s->n_far == 0) return;
    /* rows of any block may hold b as a far entry: their marks are one byte each,
     * written (never read) by the blocks, read by the far entries' sweep */
    for (uint32_t q = s->ftrow[b]; q < s->ftrow[b + 1]; q++){
        #pragma omp atomic write
        s->fdirty[s->ftcol[q]] = 1;
    }
}

#if defined(__GNUC__) && defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
#define RP_ROW_WORDS 1
/* Of the eight bytes of w, the first non-zero one from the k-th on (k < 8), or 8;
 * rp_byte_prev: the last one below the k-th (0 < k <= 8), or 8. */
static inline size_t rp_byte_next(uint64_t w, size_t k){
    w &= ~0ull << (8*k);
    return w ? (size_t)__builtin_ctzll(w) >> 3 : 8;
}

static inline size_t rp_byte_prev(uint64_t w, size_t k){
    w &= ~0ull >> (8*(8 - k));
    return w ? (size_t)(63 - __builtin_clzll(w)) >> 3 : 8;
}
#endif

/* Of the n <= 8 row states st[0..n), the first from the k-th on with a bit of
 * `mask` (its offset), or n: with n = 8 all eight bytes as one word on
 * little-endian GCC-like compilers (the lowest set byte by its trailing
 * zeros), else byte by byte. */
static inline size_t rp_rows_next(const uint8_t* st, size_t n, size_t k, uint8_t mask){
#ifdef RP_ROW_WORDS
    if (n == 8){
        if (k >= 8) return 8;
        uint64_t w;
        memcpy(&w, st, sizeof w);
        return rp_byte_next(w & 0x0101010101010101ull*mask, k);
    }
#endif
    for (; k < n; k++) if (st[k] & mask) return k;
    return n;
}

/* The same downwards: the last below the k-th (k <= n), or n. */
static inline size_t rp_rows_prev(const uint8_t* st, size_t n, size_t k, uint8_t mask){
#ifdef RP_ROW_WORDS
    if (n == 8){
        if (k == 0) return 8;
        uint64_t w;
        memcpy(&w, st, sizeof w);
        return rp_byte_prev(w & 0x0101010101010101ull*mask, k);
    }
#endif
    while (k-- > 0) if (st[k] & mask) return k;
    return n;
}

/* Whether one of the 64 row states st[0..64) has a bit of `mask`: the eight words
 * OR'd, one test.  In a ring nearly every row needs nothing in a step (tau0 =
 * 0.05: ~1 row in 1000 at N = 14324), and the sweeps and the pending pass skip such
 * blocks whole instead of testing their eight words one after the other. */
static inline int rp_rows_any64(const uint8_t* st, uint8_t mask){
    uint64_t w = 0;
    for (int q = 0; q < 8; q++){
        uint64_t x;
        memcpy(&x, st + 8*q, sizeof x);
        w |= x;
    }
    return (w & 0x0101010101010101ull*mask) != 0;
}

/* Entry p = (i, j) rejected by rp_reject_entries, and rejected again by rp_op_pair's
 * test at the bodies' present state: neither body moved since (the same state),
 * or their moves' bounds add up to less than the test's margin. */
static inline int rp_still_rejected(const uint8_t* rej, const float* slack,
                                    const uint8_t* moved, const double* bound, size_t i,
                                    uint32_t j, uint32_t p){
    if (!rej[p]) return 0;
    if (!moved[i] && !moved[j]) return 1;
    return (double)slack[p] > (moved[i] ? bound[i] : 0.) + (moved[j] ? bound[j] : 0.);
}

/* What every block of one operator call's sweeps shares (rp_sweeps). */
struct rp_sweep {
    struct rp_contacts* s;
    const struct rp_box* box;
    struct reb_particle* ps;
    double h;
    const struct rp_osc* osc;
    const struct rp_osc_step* ost;
    int count_impacts;
    size_t N, B, nb;
};

/* A block's (or the far entries') sums and first error. */
struct rp_sweep_out {
    struct rp_op_sums acc;
    struct rp_op_err err;
    size_t lo, hi;                   /* rows marked without an atomic (rp_mark_dirty) */
    uint64_t entries;                /* entries swept (not skipped with their row) */
};

/* Entry p = (i, j) in a sweep of the given half: skipped while still rejected
 * (in the second half with its flag zeroed, as rp_op_pair's rejection does),
 * else the pair's flow, and the moved bodies marked.  Returns 0, or -1 on
 * rp_op_pair's error (in o->err). */
static inline int rp_sweep_entry(const struct rp_sweep* w, size_t i, uint32_t p, int half,
                                 struct rp_sweep_out* o){
    struct rp_contacts* const s = w->s;
    const uint32_t j = s->col[p];
    o->entries++;
    if (rp_still_rejected(s->mark, s->slack, s->pmark, s->pbound, i, j, p)){
        if (half == 1) s->flag[p] = 0;
        return 0;
    }
    double inc[2];
    const int m = rp_op_pair(s, w->box, w->ps, i, p, half, w->h, w->osc, w->ost,
                             w->count_impacts, &o->acc, inc, &o->err);
    if (m < 0) return -1;
    if (m){
        rp_mark_moved(s, s->pmark, s->pbound, (uint32_t)i, inc[0], o->lo, o->hi);
        rp_mark_moved(s, s->pmark, s->pbound, j, inc[1], o->lo, o->hi);
    }
    return 0;
}

/* Entries [p0, p1) of row i in the forward sweep; rp_sweep_row_bwd: in the
 * backward one, from p1 - 1 down, unless none of the row's pairs can act (`act`
 * 0: every entry rejected at the start, no body moved since): each entry would
 * then be skipped, its flag zeroed, done at once where the row has a flag. */
static inline int rp_sweep_row_fwd(const struct rp_sweep* w, size_t i, uint32_t p0, uint32_t p1,
                                   struct rp_sweep_out* o){
    for (uint32_t p = p0; p < p1; p++){
        if (rp_sweep_entry(w, i, p, 0, o)) return -1;
    }
    return 0;
}

static inline int rp_sweep_row_bwd(const struct rp_sweep* w, size_t i, uint32_t p0, uint32_t p1,
                                   int act, struct rp_sweep_out* o){
    if (!act){
        if (w->s->rstate[i] & RP_ROW_FLAGGED) memset(w->s->flag + p0, 0, p1 - p0);
        return 0;
    }
    for (uint32_t p = p1; p-- > p0;){
        if (rp_sweep_entry(w, i, p, 1, o)) return -1;
    }
    return 0;
}

/* The forward sweep over the local entries of rows [lo, hi) (lo a multiple of 64,
 * or 0).  Most rows need nothing: it goes from one row whose state has a bit of
 * the mask to the next, eight row states at a time (rp_rows_next), and skips a
 * whole block of 64 (aligned) with none (rp_rows_any64); marks only appear while
 * a row is processed, a block's and a group's states are read when the sweep
 * reaches them, and the group's again after each row.  Returns 0, or -1 on an
 * error (in o->err). */
static int rp_sweep_rows_fwd(const struct rp_sweep* w, size_t lo, size_t hi,
                             struct rp_sweep_out* o){
    const uint8_t* const rstate = w->s->rstate;
    const uint32_t* const row = w->s->row;
    const uint32_t* const lend = w->s->lend;
    const uint8_t any0 = RP_ROW_LIVE | RP_ROW_DIRTY;
    for (size_t g = lo; g < hi; g += 8){
        if ((g & 63) == 0 && hi - g >= 64 && !rp_rows_any64(rstate + g, any0)){
            g += 56;   /* the block's last group, done */
            continue;
        }
        const size_t n = hi - g < 8 ? hi - g : 8;
        for (size_t k = rp_rows_next(rstate + g, n, 0, any0); k < n;
             k = rp_rows_next(rstate + g, n, k + 1, any0)){
            const size_t i = g + k;
            if (rp_sweep_row_fwd(w, i, row[i], lend[i], o)) return -1;
        }
    }
    return 0;
}

/* The backward sweep over the same entries: rows from hi - 1 down to lo, each
 * row's entries in reverse; a row with every entry rejected (not LIVE) none of
 * whose local bodies has moved (not DIRTY) cannot act (rp_sweep_row_bwd). */
static int rp_sweep_rows_bwd(const struct rp_sweep* w, size_t lo, size_t hi,
                             struct rp_sweep_out* o){
    if (hi <= lo) return 0;
    const uint8_t* const rstate = w->s->rstate;
    const uint32_t* const row = w->s->row;
    const uint32_t* const lend = w->s->lend;
    const uint8_t any1 = RP_ROW_LIVE | RP_ROW_DIRTY | RP_ROW_FLAGGED;
    for (size_t g = lo + ((hi - 1 - lo) & ~(size_t)7);; g -= 8){
        if ((g & 63) == 56 && g + 8 <= hi && !rp_rows_any64(rstate + g - 56, any1)){
            g -= 56;   /* the block's first group, done */
            if (g == lo) break;
            continue;
        }
        const size_t n = hi - g < 8 ? hi - g : 8;
        for (size_t k = rp_rows_prev(rstate + g, n, n, any1); k < n;
             k = rp_rows_prev(rstate + g, n, k, any1)){
            const size_t i = g + k;
            const int act = (rstate[i] & (RP_ROW_LIVE | RP_ROW_DIRTY)) != 0;
            if (rp_sweep_row_bwd(w, i, row[i], lend[i], act, o)) return -1;
        }
        if (g == lo) break;
    }
    return 0;
}

/* Whether one of the 64 rows from st (and fd) has a bit of `mask` in its state or
 * a far mark; rp_far_next / rp_far_prev: rp_rows_next / rp_rows_prev over the
 * same union (the marks are 0 or 1). */
static inline uint64_t rp_far_word(const uint8_t* st, const uint8_t* hf, const uint8_t* fd,
                                   uint8_t mask){
    uint64_t x, h, y;
    memcpy(&x, st, sizeof x);
    memcpy(&h, hf, sizeof h);
    memcpy(&y, fd, sizeof y);
    return (x & h & 0x0101010101010101ull*mask) | y;
}

static inline int rp_far_any64(const uint8_t* st, const uint8_t* hf, const uint8_t* fd,
                               uint8_t mask){
    uint64_t w = 0;
    for (int q = 0; q < 8; q++) w |= rp_far_word(st + 8*q, hf + 8*q, fd + 8*q, mask);
    return w != 0;
}

static inline int rp_far_row(const uint8_t* st, const uint8_t* hf, const uint8_t* fd,
                             size_t k, uint8_t mask){
    return (st[k] & hf[k] & mask) || fd[k];
}

static inline size_t rp_far_next(const uint8_t* st, const uint8_t* hf, const uint8_t* fd,
                                 size_t n, size_t k, uint8_t mask){
#ifdef RP_ROW_WORDS
    if (n == 8) return k >= 8 ? 8 : rp_byte_next(rp_far_word(st, hf, fd, mask), k);
#endif
    for (; k < n; k++) if (rp_far_row(st, hf, fd, k, mask)) return k;
    return n;
}

static inline size_t rp_far_prev(const uint8_t* st, const uint8_t* hf, const uint8_t* fd,
                                 size_t n, size_t k, uint8_t mask){
#ifdef RP_ROW_WORDS
    if (n == 8) return k == 0 ? 8 : rp_byte_prev(rp_far_word(st, hf, fd, mask), k);
#endif
    while (k-- > 0) if (rp_far_row(st, hf, fd, k, mask)) return k;
    return n;
}

/* One row's far entries [lend[i], row[i + 1]) in a sweep of the given half; in
 * the backward one the row's pairs can act if its state is LIVE or DIRTY or its
 * far mark is set. */
static inline int rp_sweep_far_row(const struct rp_sweep* w, size_t i, int half,
                                   struct rp_sweep_out* o){
    const struct rp_contacts* const s = w->s;
    const uint32_t p0 = s->lend[i], p1 = s->row[i + 1];
    if (half == 0) return rp_sweep_row_fwd(w, i, p0, p1, o);
    const int act = (s->rstate[i] & (RP_ROW_LIVE | RP_ROW_DIRTY)) || s->fdirty[i];
    return rp_sweep_row_bwd(w, i, p0, p1, act, o);
}

/* The far entries, forward in list order, then backward: the rows with far
 * entries whose state (LIVE, DIRTY: its own body moved; FLAGGED backwards) or far
 * mark (a far partner moved) is set, one after the other.  In the cache order
 * they are a few dozen rows, gone through from their list; in an array out of
 * that order most rows, found from the row states 64 at a time (rp_far_any64, the
 * rows without far entries masked out): the same rows in the same order either
 * way.  On one thread. */
static int rp_sweep_far(const struct rp_sweep* w, struct rp_sweep_out* o){
    const struct rp_contacts* const s = w->s;
    const uint8_t* const rstate = s->rstate;
    const uint8_t* const hf = s->hasfar;
    const uint8_t* const fd = s->fdirty;
    const size_t N = w->N;
    const uint8_t any0 = RP_ROW_LIVE | RP_ROW_DIRTY;
    const uint8_t any1 = RP_ROW_LIVE | RP_ROW_DIRTY | RP_ROW_FLAGGED;
    if (s->n_frows*16 < N){
        for (size_t q = 0; q < s->n_frows; q++){
            const size_t i = s->frows[q];
            if (rp_far_row(rstate, hf, fd, i, any0) && rp_sweep_far_row(w, i, 0, o)) return -1;
        }
        for (size_t q = s->n_frows; q-- > 0;){
            const size_t i = s->frows[q];
            if (rp_far_row(rstate, hf, fd, i, any1) && rp_sweep_far_row(w, i, 1, o)) return -1;
        }
        return 0;
    }
    for (size_t g = 0; g < N; g += 8){
        if ((g & 63) == 0 && N - g >= 64 && !rp_far_any64(rstate + g, hf + g, fd + g, any0)){
            g += 56;
            continue;
        }
        const size_t n = N - g < 8 ? N - g : 8;
        for (size_t k = rp_far_next(rstate + g, hf + g, fd + g, n, 0, any0); k < n;
             k = rp_far_next(rstate + g, hf + g, fd + g, n, k + 1, any0)){
            if (rp_sweep_far_row(w, g + k, 0, o)) return -1;
        }
    }
    for (size_t g = N ? (N - 1) & ~(size_t)7 : 0; N > 0; g -= 8){
        if ((g & 63) == 56 && g + 8 <= N
            && !rp_far_any64(rstate + g - 56, hf + g - 56, fd + g - 56, any1)){
            g -= 56;
            if (g == 0) break;
            continue;
        }
        const size_t n = N - g < 8 ? N - g : 8;
        for (size_t k = rp_far_prev(rstate + g, hf + g, fd + g, n, n, any1); k < n;
             k = rp_far_prev(rstate + g, hf + g, fd + g, n, k, any1)){
            if (rp_sweep_far_row(w, g + k, 1, o)) return -1;
        }
        if (g == 0) break;
    }
    return 0;
}

static int rp_sweep_failed(const struct rp_sweep_out* out, size_t n){
    for (size_t k = 0; k < n; k++) if (out[k].err.code) return 1;
    return 0;
}

/* Both sweeps (see rp_sweep_plan): out[k] for block k, out[nb] for the far
 * entries.  Called inside a parallel region of the operator (the blocks of one
 * parity handed out to the threads one by one, the far entries on one thread, a barrier
 * after each), or outside any (OpenMP's constructs then run on the calling
 * thread): the same pairs in the same order.  Returns 0, or -1 after the phase
 * in which a block failed (every thread returns). */
static int rp_sweeps(const struct rp_sweep* w, struct rp_sweep_out* out){
    const size_t N = w->N, B = w->B, nb = w->nb;
    /* the blocks of a phase handed out one at a time: their pairs differ in number,
     * and a thread may run slower than the other (threads.h, rp_split); which thread
     * sweeps a block does not change its operations */
    for (size_t ph = 0; ph < 2; ph++){
        #pragma omp for schedule(dynamic, 1)
        for (size_t k = ph; k < nb; k += 2){
            rp_sweep_rows_fwd(w, k*B, (k + 1)*B < N ? (k + 1)*B : N, &out[k]);
        }
        if (rp_sweep_failed(out, nb)) return -1;
    }
    #pragma omp single
    if (w->s->n_far > 0) rp_sweep_far(w, &out[nb]);
    if (out[nb].err.code) return -1;
    for (size_t ph = 2; ph-- > 0;){
        #pragma omp for schedule(dynamic, 1)
        for (size_t k = ph; k < nb; k += 2){
            rp_sweep_rows_bwd(w, k*B, (k + 1)*B < N ? (k + 1)*B : N, &out[k]);
        }
        if (rp_sweep_failed(out, nb)) return -1;
    }
    return 0;
}

/* Report the error of the first failed block (or of the far entries). */
static void rp_sweep_report(struct reb_simulation* r, struct rp_contacts* s,
                            const struct rp_sweep_out* out, size_t n){
    double max_rel = 0.;
    for (size_t k = 0; k < n; k++){
        if (out[k].acc.max_rel > max_rel) max_rel = out[k].acc.max_rel;
    }
    for (size_t k = 0; k < n; k++){
        const struct rp_op_err* e = &out[k].err;
        if (e->code == RP_OP_SAME_POSITION){
            rp_fail(r, "ringplug contacts: two particles at the same position.");
            return;
        }
        if (e->code == RP_OP_PASS_THROUGH){
            rp_report_pass_through(r, s, e->i, e->j, e->delta, e->rmin, max_rel);
            return;
        }
    }
}

int rp_contacts_operator_pending(struct reb_simulation* r){
    return rp_contacts_exact_state(r) != NULL;
}

struct rp_contacts_copy rp_contacts_copy_begin(struct reb_simulation* r, double dt, double kick){
    struct rp_contacts_copy none = {0};
    /* The acceleration update between ghill's first loop and the operator must
     * do nothing ghill cannot do per particle: gravity "none" (ghill zeroes the
     * accelerations itself), one exact contacts state (its update under ghill
     * only counts the evaluation), at most one self-gravity force that only
     * adds its cache in this step, and no other REBOUNDx force. */
    if (r->gravity != REB_GRAVITY_NONE || r->N_var != 0 || !rp_is_ghill(r)
        || r->additional_forces != rebx_additional_forces || r->extras == NULL){
        return none;
    }
    struct rp_contacts* s = NULL;
    const double* add = NULL;
    struct rebx_force* gravity = NULL;
    for (const struct rebx_node* nd = ((struct rebx_extras*)r->extras)->additional_forces; nd;
         nd = nd->next){
        struct rebx_force* f = nd->object;
        if (f == NULL) return none;
        if (f->update_accelerations != rp_contacts_update){
            const double* a = rp_gravity_cache_for_step(r, f);
            if (a == NULL || gravity != NULL) return none;
            add = a;
            gravity = f;
            continue;
        }
        struct rp_contacts* c = rp_force_state(r, f);
        if (c == NULL || c->pub.params.scheme != RP_CONTACT_SCHEME_EXACT || (s && c != s)){
            return none;
        }
        s = c;
    }
    if (s == NULL || s->no_fold) return none;
    /* What the operator checks before its copy loop (and reports): left to it. */
    const size_t N = r->N > 0 ? (size_t)r->N : 0;
    struct rp_box box;
    if (rp_dt_refused(&s->pub.params, r->dt) || rp_copy_checks(r, s, N, &box) != RP_COPY_READY){
        return none;
    }
    s->copied = 0;
    struct rp_contacts_copy c = rp_copy_make(r, s, &box, N, fabs(dt), kick);
    c.add = add;
    c.gravity = gravity;
    /* The rejection pass too, when the list of this step is known (it is if the
     * operator does not rebuild it: checked there by its generation). */
    if (c.with_list && N >= s->reject_from && !rp_reserve_marks(s, s->row[N], N)
        && !rp_grow((void**)&s->rstate, &s->cap_rstate, N, 1) && !rp_list_transpose(s, N)){
        c.reject = 1;
        c.hh = 0.5*fabs(dt);   /* the operator's h = |dt|, hh = 0.5*h */
        c.row = s->row;
        c.col = s->col;
        c.erow = s->erow;
        c.flag = s->flag;
        c.rej = s->mark;
        c.slack = s->slack;
        c.moved = s->pmark;
        c.rstate = s->rstate;
    }
    return c;
}

void rp_contacts_copy_done(struct reb_simulation* r, const struct rp_contacts_copy* c,
                           const struct rp_contacts_copy_sums* sums){
    struct rp_contacts* s = c->state;
    if (s == NULL) return;
    s->copied = 1;
    s->copied_step = r->steps_done;
    s->copied_N = r->N > 0 ? (size_t)r->N : 0;
    s->copied_sums = *sums;
    s->rejected = c->reject;
    s->rejected_gen = s->list_gen;
    if (c->gravity) rp_gravity_cache_added(r, c->gravity);
}

/* Python's switch (Contacts.fold): 0 keeps the copy loop in the operator;
 * returns the previous setting, or -1 without a state. */
int rp_contacts_set_fold(void* state, int on){
    struct rp_contacts* s = state;
    if (s == NULL) return -1;
    const int was = !s->no_fold;
    if (on >= 0) s->no_fold = on == 0;
    return was;
}

uint64_t rp_contacts_folded(const void* state){
    const struct rp_contacts* s = state;
    return s ? s->folded_copies : 0;
}

/* The rejection pass folded from this many particles on (Contacts.fold_rejection_from;
 * from < 0: unchanged); returns the previous value (0 without a state). */
uint64_t rp_contacts_set_reject_from(void* state, int64_t from){
    struct rp_contacts* s = state;
    if (s == NULL) return 0;
    const uint64_t was = s->reject_from;
    if (from >= 0) s->reject_from = (uint64_t)from;
    return was;
}

uint64_t rp_contacts_folded_rejections(const void* state){
    const struct rp_contacts* s = state;
    return s ? s->folded_rejections : 0;
}

/* The sweeps in blocks from this many particles on (Contacts.sweep_blocks_from;
 * from < 0: unchanged); returns the previous value (0 without a state).  A new
 * value plans the blocks again at the next step. */
uint64_t rp_contacts_set_block_from(void* state, int64_t from){
    struct rp_contacts* s = state;
    if (s == NULL) return 0;
    const uint64_t was = s->block_from;
    if (from >= 0 && (uint64_t)from != was){
        s->block_from = (uint64_t)from;
        s->t_gen = 0;
    }
    return was;
}

uint64_t rp_contacts_blocked_sweeps(const void* state){
    const struct rp_contacts* s = state;
    return s ? s->blocked_sweeps : 0;
}

uint64_t rp_contacts_threaded_sweeps(const void* state){
    const struct rp_contacts* s = state;
    return s ? s->threaded_sweeps : 0;
}

int rp_contacts_operator(struct reb_simulation* r, double dt, double kick){
    int kicked = 0;
    struct rp_contacts* s = rp_contacts_exact_state(r);
    if (s == NULL) return kicked;
    struct rp_contact_params* const prm = &s->pub.params;
    struct rp_contact_counters* const cnt = &s->pub.counters;
    const size_t N = r->N > 0 ? (size_t)r->N : 0;
    /* ghill's first loop gave the kick with the copy (contact_copy.h) */
    s->copied = s->copied && s->copied_step == r->steps_done && s->copied_N == N;
    if (s->copied) kicked = 1;
    const int rejected = s->copied && s->rejected;
    s->rejected = 0;
    struct reb_particle* const ps = r->particles;
    const double h = fabs(dt);
    struct rp_box box;
    if (rp_contacts_check_dt(r, prm, 1)) return kicked;
    if (rp_contacts_prepare(r, s, ps, N, &box, h, kick, &kicked)) return kicked;
    if (!(h > 0.)) return kicked;
    struct rp_osc osc_cal;
    const struct rp_osc* osc = NULL;
    struct rp_osc_step st_cal;
    const struct rp_osc_step* ost = NULL;
    if (prm->omega0 > 0.){
        osc_cal = rp_osc_make(prm->omega0, prm->zeta*prm->omega0);
        osc = &osc_cal;
        st_cal = rp_osc_step_make(osc, 0.5*h);   /* rp_op_pair's flows are over h/2 */
        ost = &st_cal;
    }
    const int count_impacts = cnt->memory_valid;
    const uint32_t* const row = s->row;
    const uint32_t* const col = s->col;
    const size_t n_list = N ? row[N] : 0;
    if (rp_reserve_marks(s, n_list, N) || rp_list_transpose(s, N)
        || rp_grow((void**)&s->rstate, &s->cap_rstate, N ? N : 1, 1)){
        rp_fail(r, "ringplug contacts: out of memory.");
        return kicked;
    }
    /* The free-flight rejection of rp_op_pair, for every entry at the state the
     * operator starts from (threaded: each row writes its own entries).  A pair
     * rejected there whose two bodies no pair has moved yet is rejected again
     * when the sweep reaches it (same state, same test), so the serial sweeps
     * below skip it: the same operations in the same order as testing every
     * pair, whatever the threads.  The sweeps skip whole rows the same way: a
     * row with every entry rejected (not LIVE) none of whose bodies has moved
     * (not DIRTY: rp_mark_moved marks every row holding a moved body) would
     * skip each entry; in the second sweep skipping an entry zeroes its flag,
     * which a row without non-zero flags (not FLAGGED) already has. */
    uint8_t* const rej = s->mark;
    uint8_t* const moved = s->pmark;
    float* const slack = s->slack;
    uint8_t* const rstate = s->rstate;
    const uint8_t* const flag = s->flag;
    const struct rp_body* const body = s->body;
    const double hh = 0.5*h;   /* the expressions of rp_op_pair's test, bit for bit */
    /* ghill's first loop tested the rows whose partners it had copied (for this
     * list: not rebuilt since) and zeroed `moved`: only its pending rows are left */
    const int pending_only = rejected && s->list_gen == s->rejected_gen;
    if (pending_only) s->folded_rejections++;
    const int none_left = pending_only && s->copied_sums.pending == 0;
    const int nt = rp_threads_for(s->threads, n_list > N ? n_list : N);
    if (!none_left){   /* else ghill's loop has tested every row */
    RP_PROF(4, 0);
    #pragma omp parallel num_threads(nt) if(nt > 1)
    {
    RP_PROF(4, 1);
    if (pending_only){
        /* the static schedule's rows by hand (each row's test writes its own entries
         * and state only: any split gives the same bits), 64 row states at a time */
        size_t lo, hi;
        rp_static_range(N, &lo, &hi);
        for (size_t i = lo; i < hi; i++){
            if ((i & 63) == 0 && hi - i >= 64 && !rp_rows_any64(rstate + i, RP_ROW_PENDING)){
                i += 63;
                continue;
            }
            if (rstate[i] & RP_ROW_PENDING){
                rstate[i] = 0;
                rp_reject_entries(&box, body, s->erow, col, flag, rej, slack, rstate, row[i],
                                  row[i + 1], hh, N - 1);
            }
        }
    }else if (N > 0){
        /* the static schedule's rows by hand, each thread the entries of its own */
        size_t lo, hi;
        rp_static_range(N, &lo, &hi);
        memset(moved + lo, 0, hi - lo);
        memset(rstate + lo, 0, hi - lo);
        rp_reject_entries(&box, body, s->erow, col, flag, rej, slack, rstate, row[lo], row[hi],
                          hh, N - 1);
    }
    RP_PROF(4, 2);
    }
    RP_PROF(4, 3);
    }
    RP_PROF(10, 0);
    const size_t nb = s->sw_nb;
    struct rp_sweep w = {s, &box, ps, h, osc, ost, count_impacts, N, s->sw_B, nb};
    struct rp_sweep_out out[RP_SWEEP_BLOCKS + 1];
    const int threaded = nb > 1 && nt > 1 && s->swept_entries >= RP_SWEEP_PARALLEL_MIN;
    for (size_t k = 0; k <= nb; k++){
        out[k] = (struct rp_sweep_out){0};
        out[k].acc.max_rel = cnt->max_overlap;
        /* a block's own rows (on one thread: all, no atomic marks) */
        out[k].lo = threaded && k < nb ? k*w.B : 0;
        out[k].hi = threaded && k < nb && (k + 1)*w.B < N ? (k + 1)*w.B : N;
    }
    int failed;
    if (nb > 1){
        s->blocked_sweeps++;
        if (s->n_far > 0) memset(s->fdirty, 0, N);
        failed = 0;
        if (threaded){
            s->threaded_sweeps++;
            #pragma omp parallel num_threads(nt)
            {
            const int f = rp_sweeps(&w, out);
            #pragma omp single nowait
            failed = f;
            }
        }else{
            failed = rp_sweeps(&w, out);
        }
    }else{
        /* one block, no far entries: the list order */
        failed = rp_sweep_rows_fwd(&w, 0, N, &out[0]) || rp_sweep_rows_bwd(&w, 0, N, &out[0]);
    }
    if (failed){
        rp_sweep_report(r, s, out, nb + 1);
        return kicked;
    }
    struct rp_op_sums acc = out[0].acc;
    s->swept_entries = out[0].entries;
    for (size_t k = 1; k <= nb; k++) s->swept_entries += out[k].entries;
    for (size_t k = 1; k <= nb; k++){
        const struct rp_op_sums* a = &out[k].acc;
        if (k == nb && s->n_far == 0) break;
        acc.impacts += a->impacts;
        acc.in_contact += a->in_contact;
        acc.contact_time += a->contact_time;
        acc.max_rel = a->max_rel > acc.max_rel ? a->max_rel : acc.max_rel;
        acc.Fz += a->Fz;
        acc.Fx += a->Fx;
        for (int c = 0; c < 9; c++) acc.W[c] += a->W[c];
    }
    RP_PROF(10, 3);
    cnt->max_overlap = acc.max_rel;
    cnt->contact_time += acc.contact_time;
    rp_record_sample(r, s, acc.impacts, acc.in_contact, acc.Fz, acc.Fx, acc.W);
    return kicked;
}

struct rp_contacts_public* rp_contacts_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                             const struct rp_contact_params* params){
    if (params == NULL) return NULL;
    const struct rp_contact_params* q = params;
    if (!(isfinite(q->omega0) && q->omega0 >= 0. && isfinite(q->zeta) && q->zeta >= 0.
          && isfinite(q->k) && q->k >= 0. && isfinite(q->c) && q->c >= 0.
          && isfinite(q->skin) && q->skin >= 0. && isfinite(q->min_impact_speed)
          && q->min_impact_speed >= 0. && (q->omega0 > 0. || q->k > 0.)
          && isfinite(q->min_steps) && q->min_steps >= 0.
          && (q->scheme == RP_CONTACT_SCHEME_FORCE || q->scheme == RP_CONTACT_SCHEME_EXACT)
          && (q->eps_law == RP_EPS_CONSTANT || q->eps_law == RP_EPS_BRIDGES)
          && isfinite(q->mu) && q->mu >= 0.)){
        return NULL;
    }
    const int ext = q->eps_law == RP_EPS_BRIDGES || q->mu > 0.;
    /* Bridges and friction need the calibrated law (a contact duration); friction
     * the force scheme (the exact operator is exact for the normal motion only). */
    if (ext && !(q->omega0 > 0. && isfinite(q->t_contact) && q->t_contact > 0.)) return NULL;
    if (q->eps_law == RP_EPS_BRIDGES && !(isfinite(q->eps_v_c) && q->eps_v_c > 0.
                                          && isfinite(q->eps_p) && q->eps_p >= 0.)) return NULL;
    if (q->mu > 0. && !(q->eps_t > 0. && q->eps_t <= 1. && q->scheme == RP_CONTACT_SCHEME_FORCE)){
        return NULL;
    }
    struct rp_contacts* s = calloc(1, sizeof(*s));
    if (s == NULL) return NULL;
    s->pub.params = *params;   /* dt_warned as given: Python may have warned already */
    s->pub.head.free_state = rp_contacts_free;
    s->need_build = 1;
    s->has_pst = ext;
    s->reject_from = RP_REJECT_FROM;
    s->block_from = RP_SWEEP_BLOCKS_FROM;
    if (rp_force_setup(rebx, force, &s->pub.head, rp_contacts_update, 1) != 0){
        free(s);
        return NULL;
    }
    return &s->pub;
}

size_t rp_contacts_memory(const struct rp_contacts_public* pub, uint32_t* out, size_t cap){
    const struct rp_contacts* s = (const struct rp_contacts*)pub;
    if (!pub->counters.memory_valid) return 0;
    size_t n = 0;
    for (size_t i = 0; i < s->N_list; i++){
        for (uint32_t p = s->row[i]; p < s->row[i + 1]; p++){
            if (!s->flag[p]) continue;
            if (out && n < cap){
                out[2*n] = (uint32_t)i;
                out[2*n + 1] = s->col[p];
            }
            n++;
        }
    }
    return n;
}

/* Make the list the n pairs (i < j < N, in any order) with their contact
 * records `rec` (NULL: 1, in contact) and per-pair states `rec_pst` (used when
 * the state has them; NULL: zero), sorted by (i, j); the next evaluation
 * rebuilds the list and carries the records over.  Returns 0 or -1 (no memory). */
static int rp_contacts_load(struct rp_contacts* s, const uint32_t* pairs, const uint8_t* rec,
                            const struct rp_pair_state* rec_pst, size_t n, size_t N){
    if (rp_grow((void**)&s->row, &s->cap_row, N + 1, sizeof(uint32_t))
        || rp_grow((void**)&s->col, &s->cap_list, n ? n : 1, sizeof(uint32_t))){
        return -1;
    }
    uint8_t* f = realloc(s->flag, s->cap_list);
    if (f == NULL) return -1;
    s->flag = f;
    if (s->has_pst){
        struct rp_pair_state* q = realloc(s->pst, s->cap_list*sizeof(*q));
        if (q == NULL) return -1;
        s->pst = q;
        memset(s->pst, 0, s->cap_list*sizeof(*q));
    }
    if (rp_reserve_particles(s, N ? N : 1)) return -1;
    uint32_t* row = s->row;
    memset(row, 0, (N + 1)*sizeof(*row));
    for (size_t p = 0; p < n; p++) row[pairs[2*p] + 1]++;
    for (size_t i = 0; i < N; i++) row[i + 1] += row[i];
    for (size_t i = 0; i < N; i++) s->cursor[i] = row[i];
    for (size_t p = 0; p < n; p++){
        const uint32_t at = s->cursor[pairs[2*p]]++;
        s->col[at] = pairs[2*p + 1];
        s->flag[at] = rec ? rec[p] : 1;
        if (s->has_pst && rec_pst) s->pst[at] = rec_pst[p];
    }
    for (size_t i = 0; i < N; i++){
        for (uint32_t a = row[i] + 1; a < row[i + 1]; a++){
            const uint32_t v = s->col[a];
            const uint8_t fv = s->flag[a];
            struct rp_pair_state pv = {0};
            if (s->has_pst) pv = s->pst[a];
            uint32_t b = a;
            while (b > row[i] && s->col[b - 1] > v){
                s->col[b] = s->col[b - 1];
                s->flag[b] = s->flag[b - 1];
                if (s->has_pst) s->pst[b] = s->pst[b - 1];
                b--;
            }
            s->col[b] = v;
            s->flag[b] = fv;
            if (s->has_pst) s->pst[b] = pv;
        }
    }
    s->N_list = N;
    s->list_gen++;
    s->need_build = 1;
    s->pub.counters.memory_valid = 1;
    return 0;
}

size_t rp_contacts_history(const struct rp_contacts_public* pub, uint8_t* flags,
                           struct rp_pair_state* st, size_t cap){
    const struct rp_contacts* s = (const struct rp_contacts*)pub;
    const size_t n = rp_contacts_memory(pub, NULL, 0);
    if (cap < n) return (size_t)-1;
    if (n == 0) return 0;
    size_t k = 0;
    for (size_t i = 0; i < s->N_list; i++){
        for (uint32_t p = s->row[i]; p < s->row[i + 1]; p++){
            if (!s->flag[p]) continue;
            if (flags) flags[k] = s->flag[p];
            if (st && s->has_pst) st[k] = s->pst[p];
            k++;
        }
    }
    return k;
}

int rp_contacts_set_history(struct rp_contacts_public* pub, const uint8_t* flags,
                            const struct rp_pair_state* st, size_t n){
    struct rp_contacts* s = (struct rp_contacts*)pub;
    if (s->N_list == 0 || s->row[s->N_list] != n) return -1;
    if (st && !s->has_pst) return -1;
    for (size_t p = 0; p < n; p++){
        /* rp_contacts_set_memory sorted each row by j; the pairs came sorted. */
        s->flag[p] = flags[p];
        if (st) s->pst[p] = st[p];
    }
    return 0;
}

size_t rp_contacts_spins(const struct rp_contacts_public* pub, double* out, size_t cap_N){
    const struct rp_contacts* s = (const struct rp_contacts*)pub;
    if (s->spin == NULL) return 0;
    if (out && cap_N >= s->spin_N) memcpy(out, s->spin, 3*s->spin_N*sizeof(double));
    return s->spin_N;
}

int rp_contacts_set_spins(struct rp_contacts_public* pub, const double* in, size_t N){
    struct rp_contacts* s = (struct rp_contacts*)pub;
    if (!(pub->params.mu > 0.)) return -1;
    double* q = realloc(s->spin, 3*(N ? N : 1)*sizeof(double));
    if (q == NULL) return -1;
    s->spin = q;
    s->spin_N = N;
    if (N) memcpy(s->spin, in, 3*N*sizeof(double));
    free(s->torque);
    s->torque = NULL;
    return 0;
}

int rp_contacts_set_memory(struct rp_contacts_public* pub, const uint32_t* pairs, size_t n, size_t N){
    struct rp_contacts* s = (struct rp_contacts*)pub;
    if (N >= UINT32_MAX) return -1;
    for (size_t p = 0; p < n; p++){
        if (!(pairs[2*p] < pairs[2*p + 1] && pairs[2*p + 1] < N)) return -1;
    }
    return rp_contacts_load(s, pairs, NULL, NULL, n, N);
}

/* For order.c: with new_of_old NULL, store the contact range of the last list
 * build in *range (0 if none); else move the contact memory to the new
 * particle order (new_of_old[i]: new index of old particle i), as a
 * checkpoint and resume would.  Returns -1 if f is not a contact force or on
 * no memory (the list is then rebuilt from scratch, without memory). */
int rp_contacts_permute_force(struct reb_simulation* r, struct rebx_force* f,
                              const uint32_t* new_of_old, size_t N, double* range){
    if (f->update_accelerations != rp_contacts_update) return -1;
    struct rp_contacts* s = rp_force_state(r, f);
    if (s == NULL) return -1;
    if (new_of_old == NULL){
        if (range) *range = s->N_list > 0 ? s->range_build : 0.;
        return 0;
    }
    const int keep = s->pub.counters.memory_valid && s->N_list == N;
    size_t n = 0;
    if (keep){
        for (size_t p = 0; p < s->row[N]; p++) n += s->flag[p] != 0;
    }
    uint32_t* pairs = malloc((n ? 2*n : 2)*sizeof(*pairs));
    uint8_t* rec = malloc(n ? n : 1);
    struct rp_pair_state* pst = s->has_pst ? malloc((n ? n : 1)*sizeof(*pst)) : NULL;
    int err = pairs == NULL || rec == NULL || (s->has_pst && pst == NULL);
    if (!err && keep){
        size_t q = 0;
        for (size_t i = 0; i < N; i++){
            for (uint32_t p = s->row[i]; p < s->row[i + 1]; p++){
                if (!s->flag[p]) continue;
                uint32_t a = new_of_old[i], b = new_of_old[s->col[p]];
                if (pst) pst[q] = s->pst[p];
                if (a > b){
                    const uint32_t t = a; a = b; b = t;
                    /* the pair seen from its other member: the tangential spring
                     * (i's displacement relative to j) changes sign */
                    if (pst) for (int c = 0; c < 3; c++) pst[q].xi[c] = -pst[q].xi[c];
                }
                pairs[2*q] = a;
                pairs[2*q + 1] = b;
                rec[q] = s->flag[p];
                q++;
            }
        }
        err = rp_contacts_load(s, pairs, rec, pst, n, N);
    }
    free(pairs);
    free(rec);
    free(pst);
    /* Spins (friction) move with their particles; torques are scratch. */
    if (!err && s->spin != NULL && s->spin_N == N){
        double* w = malloc(3*(N ? N : 1)*sizeof(*w));
        if (w == NULL){
            err = 1;
        }else{
            for (size_t i = 0; i < N; i++){
                for (int c = 0; c < 3; c++) w[3*(size_t)new_of_old[i] + c] = s->spin[3*i + c];
            }
            memcpy(s->spin, w, 3*N*sizeof(*w));
            free(w);
        }
    }
    if (!keep || err){
        s->N_list = 0;
        s->need_build = 1;
        s->pub.counters.memory_valid = 0;
    }
    return err ? -1 : 0;
}
