/**
 * hill.c: the generalised Hill equations of a local ring patch.
 *
 * In the frame of the guiding centre (x radial outward, y along the orbit,
 * z normal to the ring plane), with the central body entering only through its
 * circular, epicyclic and vertical frequencies Omega, kappa, nu at the ring:
 *
 *     x'' - 2 Omega y' + (kappa^2 - 4 Omega^2) x = Fx/m
 *     y'' + 2 Omega x'                          = Fy/m
 *     z'' + nu^2 z                              = Fz/m
 *
 * kappa = nu = Omega are the classical Hill equations.  Three ways to evolve them:
 *
 *   "ghill"      a REBOUND integrator: drift-kick-drift, the drift being the
 *                exact flow of the unforced equations (docs/physics.md), one force
 *                evaluation per step (gravity from REBOUND plus every
 *                additional force, REBOUNDx effects and ringplug contacts).
 *                A free particle is followed exactly at any step size.
 *   "ghill_rk4"  a REBOUND integrator: classical fourth-order Runge-Kutta on the
 *                full equations, four force evaluations per step (the scheme of
 *                the paper; the accuracy baseline).
 *   rp_hill_force  the Hill terms as a velocity-dependent REBOUNDx force, for
 *                REBOUND's ias15 and bs, which take a force at the velocity of
 *                each stage (ringplug.attach refuses the integrators that do not).
 *
 * REBOUNDx operators: both integrators give every updater operator that
 * REBOUNDx left without a step half a step before and half after each step
 * (rp_operators_adopt, compose.c, called at the start of the step).
 *
 * Integrator state fields (settable from Python as sim.integrator.<name>):
 *   Omega (double, rad/s, required, > 0)
 *   kappa (double, rad/s, required, > 0)
 *   nu2   (double, rad^2/s^2, required, any sign: nu^2 < 0 is a vertically
 *          unstable plane, evolved with cosh/sinh)
 *   ringplug_record (bytes, a NUL-terminated JSON text written by ringplug:
 *          the effects attached and their parameters, for ringplug.restore)
 * Errors: both integrators refuse to step (REBOUND error and status) without
 * valid frequencies or after an error reported earlier in the step, and stop the integration after a step that leaves a
 * particle with a non-finite position or velocity or |x| + |y| + |z| >= 1e15 m,
 * naming the particle; such particles' positions are set to NaN so that
 * REBOUND's boundary wrap (which runs after every step) cannot spin on them.
 * The shear-periodic boundary is REBOUND's: ringplug.attach sets
 * sim.OMEGA = -2 Psi/3 so that REBOUND's Keplerian rate 1.5*OMEGA equals the
 * generalised shear rate -Psi.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"
#include "contact.h"   /* the exact pair-contact operator hook of ghill */
#include "streaming.h" /* the streaming sums folded into ghill's loops */
#include "contact_copy.h"  /* the exact operator's copy loop folded into ghill's first loop */
#include "threads.h"
#include "prof.h"

/* Particles per block of ghill's first loop (the rejection pass follows it). */
#define RP_COPY_BLOCK 256

int rp_hill_invalid(const struct rp_hill* h){
    if (!(isfinite(h->Omega) && isfinite(h->kappa) && isfinite(h->nu2))) return 1;
    if (!(h->Omega > 0.) || !(h->kappa > 0.)) return 1;
    return 0;
}

/* Coefficients of the exact unforced flow over a time h. */
struct rp_flow {
    double two_Omega;   /* 2 Omega */
    double x0_per_C;    /* x0 = (2 Omega / kappa^2) C, C = y' + 2 Omega x */
    double c, s_k;      /* cos(kappa h), sin(kappa h)/kappa */
    double k_s;         /* kappa sin(kappa h) */
    double omc_k2;      /* (1 - cos(kappa h))/kappa^2, written as 2 sin^2(kappa h/2)/kappa^2 */
    double Psi_h;       /* Psi h: drift of the guiding centre per unit x0 */
    double za, zb, zd;  /* z(h) = za z + zb z',  z'(h) = zd z + za z' */
};

static struct rp_flow rp_flow_make(const struct rp_hill* hl, double h){
    struct rp_flow f;
    const double O = hl->Omega, k = hl->kappa, k2 = k*k;
    const double sh = sin(0.5*k*h);
    f.two_Omega = 2.*O;
    f.x0_per_C = 2.*O/k2;
    f.c = cos(k*h);
    f.s_k = sin(k*h)/k;
    f.k_s = k*sin(k*h);
    f.omc_k2 = 2.*sh*sh/k2;
    f.Psi_h = rp_hill_Psi(hl)*h;
    if (hl->nu2 > 0.){
        const double nu = sqrt(hl->nu2);
        f.za = cos(nu*h);
        f.zb = sin(nu*h)/nu;
        f.zd = -nu*sin(nu*h);
    }else if (hl->nu2 < 0.){
        const double mu = sqrt(-hl->nu2);
        f.za = cosh(mu*h);
        f.zb = sinh(mu*h)/mu;
        f.zd = mu*sinh(mu*h);
    }else{
        f.za = 1.;
        f.zb = h;
        f.zd = 0.;
    }
    return f;
}

static inline void rp_flow_apply(const struct rp_flow* f, struct reb_particle* p){
    const double C = p->vy + f->two_Omega*p->x;     /* conserved */
    const double x0 = f->x0_per_C*C;                /* epicycle centre */
    const double X = p->x - x0;
    const double vx = p->vx;
    const double x = x0 + X*f->c + vx*f->s_k;
    p->y += f->Psi_h*x0 - f->two_Omega*(X*f->s_k + vx*f->omc_k2);
    p->x = x;
    p->vx = vx*f->c - X*f->k_s;
    p->vy = C - f->two_Omega*x;
    const double z = p->z, vz = p->vz;
    p->z = f->za*z + f->zb*vz;
    p->vz = f->zd*z + f->za*vz;
}

/* Refuse to step (REBOUND error + status) instead of producing NaNs. */
static int rp_hill_step_refused(struct reb_simulation* r, const struct rp_hill* h){
    /* An error reported before the step (ringplug's guard, a REBOUNDx operator)
     * stops the integration: neither step nor report a second error. */
    if (r->status == REB_STATUS_GENERIC_ERROR) return 1;
    if (rp_hill_invalid(h)){
        rp_fail(r, "ringplug: the Hill integrator needs finite Omega > 0, kappa > 0 "
                   "and nu2 (set them with ringplug.attach).");
        return 1;
    }
    if (r->N_var){
        rp_fail(r, "ringplug: variational particles are not supported by the Hill integrators.");
        return 1;
    }
    return 0;
}

/* 1 if the particle's position is finite and |x| + |y| + |z| < RP_POS_MAX
 * (NaN compares false, so it fails too).  Checked after the last drift of a
 * step, which carries every velocity component into the position, so a
 * non-finite velocity fails here in the same step.  One sum and one compare:
 * checking each component separately cost 6 % of a whole contact step. */
static inline int rp_particle_sane(const struct reb_particle* p){
    return fabs(p->x) + fabs(p->y) + fabs(p->z) < RP_POS_MAX;
}

/* After a step that produced a non-finite or runaway particle: report the first
 * one (index, state, time) as a REBOUND error, which stops the integration, and
 * set the position of every such particle to NaN so that REBOUND's boundary wrap,
 * which runs after the step whatever the status, does not spin on it.  The last
 * good state is the caller's to keep (ringplug.Patch keeps its checkpoint). */
static void rp_hill_report_blowup(struct reb_simulation* r, const char* integrator){
    struct reb_particle* const ps = r->particles;
    int reported = 0;
    for (size_t i = 0; i < (size_t)r->N; i++){
        struct reb_particle* p = &ps[i];
        if (rp_particle_sane(p)) continue;
        if (!reported){
            rp_fail(r, "ringplug %s: particle %zu has a non-finite or runaway state after the "
                    "step to t = %.9g s (x = %g, y = %g, z = %g m; v = %g, %g, %g m/s; "
                    "|x| + |y| + |z| must stay below %g m): the integration is stopped.",
                    integrator, i, r->t, p->x, p->y, p->z, p->vx, p->vy, p->vz, RP_POS_MAX);
            reported = 1;
        }
        p->x = p->y = p->z = NAN;
    }
    r->status = REB_STATUS_GENERIC_ERROR;
}

/* Cache ownership and REBOUND's acceleration update.  With gravity "none",
 * REBOUND 5.2.2's reb_simulation_update_acceleration sets every acceleration
 * to 0 in a serial loop, then calls the additional forces (REBOUNDx).  That
 * loop writes a cache line of every particle from the calling thread, so with
 * two threads each step the other thread's half of REBOUND's particle array
 * went to the calling core and back (in the next threaded loop): measured at
 * N = 14324, the reset took 25 us on one thread and 134 us with two, and the
 * other thread's halves of the following loops ran at half speed.  The
 * integrators therefore zero the accelerations in their own threaded loop
 * before the update (each particle by the thread that owns it in every
 * static-scheduled loop of the step) and then call only the additional
 * forces: the same values in the same order, so the same bits.  Any other
 * gravity goes through REBOUND's update unchanged. */
static inline int rp_own_reset(const struct reb_simulation* r){
    return r->gravity == REB_GRAVITY_NONE && r->N_var == 0;
}

/* ghill's reset: a = +0.0, plus the cached self-gravity g when its add is folded
 * into this loop (contact_copy.h; the update's a += g on a = +0.0), stored only
 * where it changes a: a cache line left unwritten is not written back to
 * memory, and the accelerations are the same from step to step between
 * gravity refreshes (all +0.0 without gravity). */
static inline void rp_reset_acceleration(struct reb_particle* p, const double* g, double a[3]){
    a[0] = a[1] = a[2] = 0.;
    if (g){
        a[0] += g[0];
        a[1] += g[1];
        a[2] += g[2];
    }
    /* bit for bit (-0.0 and NaN are changes), compared in integer registers:
     * a memcmp of the two triples went through the stack (~20 instructions) */
    uint64_t ua[3], up[3];
    memcpy(ua, a, sizeof ua);
    memcpy(&up[0], &p->ax, sizeof up[0]);
    memcpy(&up[1], &p->ay, sizeof up[1]);
    memcpy(&up[2], &p->az, sizeof up[2]);
    if ((ua[0] ^ up[0]) | (ua[1] ^ up[1]) | (ua[2] ^ up[2])){
        p->ax = a[0];
        p->ay = a[1];
        p->az = a[2];
    }
}

static void rp_update_acceleration(struct reb_simulation* r, int reset_done){
    if (!reset_done){
        reb_simulation_update_acceleration(r);
        return;
    }
    if (r->additional_forces) r->additional_forces(r);
}

/* The boundary hand-over.  After every step REBOUND runs its shear-periodic
 * wrap (reb_boundary_check) serially over the whole particle array: it reads a
 * cache line of every particle on the calling thread, so with two threads the
 * other thread's half of the array went to the calling core every step and
 * back in the next step's first loops -- measured at N = 14324 the wrap took
 * 32 us on one thread and 56 us with two, and the other thread's first two
 * loops of the next step took 2-2.5x the calling thread's time (the step 296
 * us with two threads; 224 us without REBOUND's pass).  When nothing between
 * ghill's step and REBOUND's wrap can tell, ghill therefore wraps each particle
 * in its own final threaded loop, with REBOUND 5.2.2's operations in REBOUND's
 * order at the time REBOUND would use (the same bits: REBOUND would then find
 * nothing left to wrap), and sets r->boundary to none until the step is over,
 * so REBOUND's pass does nothing.  The boundary is set back to shear by ghill's
 * synchronize callback, which REBOUND calls before the next step's pre-step
 * operators and at the end of every steps()/integrate() call (but also before
 * the post-step operators of this very step: hence the step count), and at the
 * start of ghill's next step.  "Nothing can tell": the boundary is shear; no
 * REBOUND collision search (it reads the boundary for its ghost boxes), no
 * heartbeat, Simulationarchive, display or server (they run between steps);
 * no ODEs; no post-step function but REBOUNDx's, and no REBOUNDx post-step
 * operator but ringplug's guard and streaming sums (which read the box at the
 * start of the step; an x wrap, a jump of one box length, is no crossing for
 * them wrapped or not). */
struct rp_rebound_wrap {
    double Lx, Ly, Lz;       /* box size (m) */
    double hx, hy, hz;       /* REBOUND's boxsize/2. (m) */
    double offp1, offm1;     /* y shifts of a crossing through +x / -x (m) */
    double dvy;              /* REBOUND's 3./2.*OMEGA*boxsize.x (m/s) */
};

static struct rp_rebound_wrap rp_rebound_wrap_make(const struct reb_simulation* r, double t){
    struct rp_rebound_wrap w;
    w.Lx = r->root_size*(double)r->N_root_x;
    w.Ly = r->root_size*(double)r->N_root_y;
    w.Lz = r->root_size*(double)r->N_root_z;
    w.hx = w.Lx/2.;
    w.hy = w.Ly/2.;
    w.hz = w.Lz/2.;
    const double OMEGA = r->OMEGA;
    w.offp1 = -fmod(-1.5*OMEGA*w.Lx*t+w.Ly/2.,w.Ly)-w.Ly/2.;
    w.offm1 = -fmod( 1.5*OMEGA*w.Lx*t-w.Ly/2.,w.Ly)+w.Ly/2.;
    w.dvy = 3./2.*OMEGA*w.Lx;
    return w;
}

/* The particles outside the box: REBOUND's loops (rare, so kept out of line). */
static void rp_rebound_wrap_slow(const struct rp_rebound_wrap* w, struct reb_particle* p){
    while (p->x > w->hx){
        p->x -= w->Lx;
        p->y += w->offp1;
        p->vy += w->dvy;
    }
    while (p->x < -w->hx){
        p->x += w->Lx;
        p->y += w->offm1;
        p->vy -= w->dvy;
    }
    while (p->y > w->hy) p->y -= w->Ly;
    while (p->y < -w->hy) p->y += w->Ly;
    while (p->z > w->hz) p->z -= w->Lz;
    while (p->z < -w->hz) p->z += w->Lz;
}

/* 1 if REBOUND's wrap has something to do for a particle at x, y, z: one of its
 * loop conditions (x > h or x < -h, ...; h = boxsize/2.) holds, i.e. |x| > h
 * (negation is exact; a NaN coordinate holds neither). */
static inline int rp_rebound_wrap_needed(double x, double y, double z,
                                         double hx, double hy, double hz){
    return (fabs(x) > hx) | (fabs(y) > hy) | (fabs(z) > hz);
}

/* Bounds q with: |x| <= q[0], |y| <= q[1], |z| <= q[2] makes a particle sane
 * (each below RP_POS_MAX/4, so the rounded sum of the three is below RP_POS_MAX)
 * and, under the hand-over, leaves REBOUND's wrap nothing to do (|x| <= hx ...). */
static void rp_quiet_bounds(const struct rp_rebound_wrap* w, int handover, double q[3]){
    const double cap = 0.25*RP_POS_MAX;
    q[0] = q[1] = q[2] = cap;
    if (handover){
        q[0] = w->hx < cap ? w->hx : cap;
        q[1] = w->hy < cap ? w->hy : cap;
        q[2] = w->hz < cap ? w->hz : cap;
    }
}

/* 1 if ghill may take REBOUND's wrap over for the step ending now (above). */
static int rp_handover_allowed(const struct reb_simulation* r){
    if (r->boundary != REB_BOUNDARY_SHEAR || r->collision != REB_COLLISION_NONE
        || r->heartbeat != NULL || r->simulationarchive_filename != NULL
        || r->display_data != NULL || r->server_data != NULL || r->N_odes != 0
        || r->status == REB_STATUS_GENERIC_ERROR){
        return 0;
    }
    if (r->post_timestep_modifications == NULL) return 1;
    const struct rebx_extras* rebx = r->extras;
    if (r->post_timestep_modifications != rebx_post_timestep_modifications || rebx == NULL){
        return 0;
    }
    for (const struct rebx_node* n = rebx->post_timestep_modifications; n; n = n->next){
        const struct rebx_step* st = n->object;
        if (st == NULL || !(rp_guard_is_end(st->operator) || rp_streaming_is_end(st->operator))){
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------- integrator states --- */

/* First member of the state of both integrators.  The record is saved and
 * reloaded with the simulation by REBOUND (a string field of the integrator),
 * so ringplug.restore can re-attach every effect with its parameters.  The
 * token is set by ringplug.attach and checked by its guard (compose.c): a state
 * that REBOUND created anew (sim.integrator selected again) has token 0. */
struct rp_own_head {
    struct rp_hill hill;
    uint64_t token;
    const void* extras;   /* the REBOUNDx extras of that attach */
    char* record;         /* record_size bytes, the last one NUL; or NULL */
    size_t record_size;   /* a byte array rather than REBOUND's string type, which
                             reloads a NULL string as a zero-byte allocation */
    int threads;          /* thread setting (threads.h); 0 after a reload: the default */
    int handed_over;      /* r->boundary set to none by the boundary hand-over */
    uint64_t handover_step;   /* r->steps_done of that step */
    uint64_t handovers;       /* steps handed over since the state was made */
};

static void rp_ghill_step(struct reb_simulation* r, void* state);
static void rp_rk4_step(struct reb_simulation* r, void* state);

/* What REBOUND saves and reloads of both integrators' states: the fields of
 * their first member, struct rp_own_head (at offset 0 of either state, so these
 * offsets are theirs). */
static const struct reb_binarydata_field_descriptor rp_own_fields[] = {
    {"Circular frequency Omega at the guiding centre (rad/s, > 0).", REB_DOUBLE, "Omega",
        offsetof(struct rp_own_head, hill.Omega), 0, 0, 0},
    {"Epicyclic frequency kappa (rad/s, > 0).", REB_DOUBLE, "kappa",
        offsetof(struct rp_own_head, hill.kappa), 0, 0, 0},
    {"Vertical frequency squared nu^2 (rad^2/s^2, any sign).", REB_DOUBLE, "nu2",
        offsetof(struct rp_own_head, hill.nu2), 0, 0, 0},
    {"ringplug's effects and their parameters (JSON, written by ringplug; read by "
     "ringplug.restore).", REB_POINTER, "ringplug_record",
        offsetof(struct rp_own_head, record), offsetof(struct rp_own_head, record_size), 1, 0},
    {0},
};

static struct rp_own_head* rp_own_state(struct reb_simulation* r){
    if (r == NULL || r->integrator.state == NULL) return NULL;
    if (r->integrator.callbacks.step != rp_ghill_step
        && r->integrator.callbacks.step != rp_rk4_step) return NULL;
    return r->integrator.state;
}

struct rp_hill* rp_integrator_hill(struct reb_simulation* r){
    struct rp_own_head* h = rp_own_state(r);
    return h ? &h->hill : NULL;
}

uint64_t rp_integrator_token(struct reb_simulation* r){
    struct rp_own_head* h = rp_own_state(r);
    return h ? h->token : 0;
}

int rp_integrator_set_token(struct reb_simulation* r, uint64_t token, const void* extras){
    struct rp_own_head* h = rp_own_state(r);
    if (h == NULL) return -1;
    h->token = token;
    h->extras = extras;
    return 0;
}

/* REBOUND's shear boundary and ghost boxes move a body that crosses x = +-Lx/2
 * at its Keplerian rate 1.5*OMEGA; attach and HillTerms.frequencies set OMEGA =
 * -2 Psi/3 with the frequencies.  A frequency set on sim.integrator alone, or
 * sim.OMEGA set by hand (sei's habit), leaves the two apart and the boundary
 * shifts by the wrong velocity: 1 and a message then. */
static int rp_shear_mismatch(const struct reb_simulation* r, const struct rp_hill* h,
                             char* msg, size_t n){
    if (r->boundary != REB_BOUNDARY_SHEAR) return 0;
    const double want = -2.*rp_hill_Psi(h)/3.;
    if (fabs(r->OMEGA - want) <= 1e-12*fabs(want)) return 0;
    snprintf(msg, n, "ringplug: sim.OMEGA = %.6g is not -2 Psi/3 = %.6g of the Hill "
             "frequencies, so the shear boundary would shift wrongly: stopped. Set them "
             "with hill.frequencies = ringplug.Frequencies(...), which sets both.",
             r->OMEGA, want);
    return 1;
}

/* A second reboundx.Extras(sim) replaces sim->extras, a function of the user's
 * set as sim.pre_/post_timestep_modifications replaces REBOUNDx's step walks:
 * the forces and operators of the first (contacts, gravity, the guard, the
 * streaming sums) would silently stop acting. */
static int rp_extras_replaced(struct reb_simulation* r, const struct rp_own_head* h){
    /* Before the step: nothing of it is taken, and REBOUND's count, which it
     * raises after every step, is lowered here (as the guard does). */
    char msg[256];
    if (rp_walks_replaced(r, msg, sizeof msg) || rp_shear_mismatch(r, &h->hill, msg, sizeof msg)){
        rp_fail(r, "%s", msg);
        r->steps_done--;
        return 1;
    }
    if (h->extras == NULL || r->extras == h->extras) return 0;
    r->steps_done--;
    rp_fail(r, "ringplug: the simulation's REBOUNDx extras were replaced after "
               "ringplug.attach (a second reboundx.Extras(sim)?), which drops "
               "ringplug's contacts, gravity and guard: the step is refused. Use "
               "ringplug.extras_for(sim) to reach the extras ringplug attached.");
    return 1;
}

int rp_integrator_is_ghill(const struct reb_simulation* r){
    return r != NULL && r->integrator.state != NULL
        && r->integrator.callbacks.step == rp_ghill_step;
}

/* Steps whose boundary wrap ghill took over (for tests and benchmarks). */
uint64_t rp_integrator_handovers(struct reb_simulation* r){
    struct rp_own_head* h = rp_own_state(r);
    return h ? h->handovers : 0;
}

int* rp_integrator_threads_slot(struct reb_simulation* r){
    struct rp_own_head* h = rp_own_state(r);
    return h ? &h->threads : NULL;
}

const char* rp_integrator_record(struct reb_simulation* r){
    struct rp_own_head* h = rp_own_state(r);
    /* A reloaded record is whatever the file held: use it only if terminated. */
    if (h == NULL || h->record == NULL || h->record_size == 0
        || h->record[h->record_size - 1] != '\0') return NULL;
    return h->record;
}

int rp_integrator_set_record(struct reb_simulation* r, const char* record){
    struct rp_own_head* h = rp_own_state(r);
    if (h == NULL || record == NULL) return -1;
    char* copy = strdup(record);
    if (copy == NULL) return -1;
    free(h->record);
    h->record = copy;
    h->record_size = strlen(copy) + 1;
    return 0;
}

/* Set the boundary back after a hand-over, unless REBOUND is still inside the
 * step that made it (its post-step synchronize; steps_done counts the step
 * after the post-step operators); force: at the start of the next step. */
static void rp_handover_restore(struct reb_simulation* r, struct rp_own_head* h, int force){
    if (!h->handed_over || (!force && r->steps_done == h->handover_step)) return;
    if (r->boundary == REB_BOUNDARY_NONE) r->boundary = REB_BOUNDARY_SHEAR;
    h->handed_over = 0;
}

/* ---------------------------------------------------------------- ghill --- */

struct rp_ghill_state {
    struct rp_own_head own;   /* first: rp_own_fields */
    struct rp_split split;    /* the two loops' chunks per thread (threads.h) */
};
typedef char rp_ghill_own_first[offsetof(struct rp_ghill_state, own) == 0 ? 1 : -1];

static void* rp_ghill_create(void){
    return calloc(1, sizeof(struct rp_ghill_state));
}

static void rp_ghill_free(void* p){
    struct rp_ghill_state* g = p;
    if (g) free(g->own.record);
    free(g);
}

/* ghill's particle chunks per thread (rp_split, threads.h): the team size they are
 * for, up to cap + 1 bounds in bounds[] (0 .. N); 0 when the loops do not use one
 * (one thread, or not stepped with more yet); -1 if r's integrator is not ghill. */
static struct rp_split* rp_ghill_split(struct reb_simulation* r){
    if (r == NULL || r->integrator.state == NULL
        || r->integrator.callbacks.step != rp_ghill_step) return NULL;
    return &((struct rp_ghill_state*)r->integrator.state)->split;
}

int rp_ghill_chunks(struct reb_simulation* r, size_t* bounds, int cap){
    const struct rp_split* s = rp_ghill_split(r);
    if (s == NULL) return -1;
    if (s->n == 0 || s->team < 2 || s->n != (size_t)r->N) return 0;
    for (int t = 0; t <= s->team && t <= cap; t++) bounds[t] = s->bound[t];
    return s->team;
}

/* For tests: hold ghill's chunks at bounds[0 .. team] (0 = bounds[0] <= ... <=
 * bounds[team] = N) while the team size and N stay; team 0 lets them follow the
 * threads' speeds again.  Returns 0, or -1 (not ghill, or bounds not valid). */
int rp_ghill_hold_chunks(struct reb_simulation* r, const size_t* bounds, int team){
    struct rp_split* s = rp_ghill_split(r);
    if (s == NULL) return -1;
    if (team == 0){
        s->held = 0;
        return 0;
    }
    const size_t N = (size_t)r->N;
    if (team < 2 || team > RP_SPLIT_MAX || bounds[0] != 0 || bounds[team] != N) return -1;
    for (int t = 0; t < team; t++) if (bounds[t] > bounds[t + 1]) return -1;
    s->n = N;
    s->team = team;
    for (int t = 0; t <= team; t++) s->bound[t] = bounds[t];
    for (int t = 0; t < team; t++) s->rate[t] = 0.;
    s->held = 1;
    return 0;
}

static void rp_ghill_synchronize(struct reb_simulation* r, void* state){
    struct rp_ghill_state* g = state;
    rp_handover_restore(r, &g->own, 0);
}

/* Software prefetch in ghill's two loops, RP_PREFETCH_AHEAD particles ahead, from
 * RP_PREFETCH_FROM particles on: there each loop streams REBOUND's particles and
 * ringplug's arrays from beyond L2, and the hardware's stream prefetch, which
 * stops at every 4 kB page (32 of REBOUND's particles), left each loop waiting
 * for memory.  Measured (CPU ns per particle-step, one thread, tau0 = 0.05
 * square boxes, alternating processes, loaded machine): 23.1 -> 21.4 at
 * N = 3e4, 22.8 -> 21.1 at 1e5, 50.1 -> 38.3 at 1e6; at 1e4 and 14324 (a T1 box
 * at tau0 = 0.5) no gain (18.7 vs 19.2, 31.9 vs 32.8), at 1432 the prefetches
 * would only add instructions. */
#define RP_PREFETCH_AHEAD 16
#define RP_PREFETCH_FROM 32768

/* ghill's first loop over particles [b0, b1), downwards (the prefetches stop
 * at `end`, the chunk's first particle): the start record, the drift, the
 * acceleration reset (plus the cached gravity) and the operator's copy, each
 * where its flag says (constants in the calls for the common cases; the
 * generic call passes what the step has). */
RP_ALWAYS_INLINE void rp_ghill_first_run(struct reb_particle* ps, size_t b0, size_t b1,
                                         size_t end,
                                         const struct rp_flow* f, double* record,
                                         const struct rp_contacts_copy* cp, double* rmax,
                                         double* v2max, double* u2max, int* ok,
                                         int* radius_changed, int rec, int reset, int add,
                                         int copy, int kick_on, int window, int list, int pf){
    for (size_t i = b1; i-- > b0;){
        if (pf){
            const size_t j = i >= end + RP_PREFETCH_AHEAD ? i - RP_PREFETCH_AHEAD : end;
            __builtin_prefetch((const char*)&ps[j], 1);
            __builtin_prefetch((const char*)&ps[j] + 64, 1);
            if (rec) __builtin_prefetch(record + 4*j, 1);
            if (add) __builtin_prefetch(cp->add + 3*j, 0);
            if (copy){
                __builtin_prefetch(cp->body + j, 1);
                if (list) __builtin_prefetch(cp->ref + 4*j, 0);
            }
        }
        if (rec) rp_streaming_record(record + 4*i, &ps[i]);
        rp_flow_apply(f, &ps[i]);
        /* the reset's accelerations, for the copy's kick (no reload) */
        double a[3];
        if (reset) rp_reset_acceleration(&ps[i], add ? cp->add + 3*i : NULL, a);
        if (copy) rp_contacts_copy_as(cp, &ps[i], i, rmax, v2max, u2max, ok, radius_changed,
                                      kick_on, window, list, reset ? a : NULL);
    }
}

/* What ghill's last loop needs besides the particles. */
struct rp_last_loop {
    const struct rp_flow* f;
    double kick;
    const double* add;                 /* the cached gravity the first loop added, or NULL */
    const struct rp_rebound_wrap* wrap;
    int handover;
    double quiet[3];                   /* rp_quiet_bounds */
    const double* record;              /* the streaming start record, or NULL */
    uint8_t* mark;
    double half_Lx, half_Lz;
};


/* ghill's last loop over particles [lo, hi): the second half kick, the drift,
 * the sanity test and REBOUND's wrap (the hand-over), the crossing marks.
 * known: the accelerations are the first loop's reset, +0.0 (+ L->add if add),
 * not read from the particles; rec: L->record is set (constants in the calls
 * for the common cases). */
RP_ALWAYS_INLINE void rp_ghill_last_run(struct reb_particle* ps, size_t lo, size_t hi,
                                        const struct rp_last_loop* L, int* sane,
                                        uint64_t* cross_z, uint64_t* cross_x, int known,
                                        int add, int rec, int pf){
    /* in registers: the stores to the particles cannot alias them */
    const double kick = L->kick;
    const double hx = L->wrap->hx, hy = L->wrap->hy, hz = L->wrap->hz;
    const double qx = L->quiet[0], qy = L->quiet[1], qz = L->quiet[2];
    const double half_Lx = L->half_Lx, half_Lz = L->half_Lz;
    const double* const g = L->add;
    for (size_t i = lo; i < hi; i++){
        if (pf){
            const size_t j = i + RP_PREFETCH_AHEAD < hi ? i + RP_PREFETCH_AHEAD : hi - 1;
            __builtin_prefetch((const char*)&ps[j], 1);
            __builtin_prefetch((const char*)&ps[j] + 64, 1);
            if (rec) __builtin_prefetch(L->record + 4*j, 0);
            if (known && add) __builtin_prefetch(g + 3*j, 0);
        }
        double ax, ay, az;
        if (known){
            ax = 0.;
            ay = 0.;
            az = 0.;
            if (add){   /* the reset's a = +0.0 + g */
                ax += g[3*i];
                ay += g[3*i + 1];
                az += g[3*i + 2];
            }
        }else{
            ax = ps[i].ax;
            ay = ps[i].ay;
            az = ps[i].az;
        }
        ps[i].vx += ax*kick;
        ps[i].vy += ay*kick;
        ps[i].vz += az*kick;
        rp_flow_apply(L->f, &ps[i]);
        /* One test for nearly every particle: inside the bounds it is sane and
         * REBOUND's wrap has nothing to do (rp_quiet_bounds). */
        if (!(fabs(ps[i].x) <= qx && fabs(ps[i].y) <= qy && fabs(ps[i].z) <= qz)){
            *sane &= rp_particle_sane(&ps[i]);
            if (L->handover && rp_rebound_wrap_needed(ps[i].x, ps[i].y, ps[i].z, hx, hy, hz)){
                rp_rebound_wrap_slow(L->wrap, &ps[i]);
            }
        }
        /* after the wrap: the particle as the end operator would read it */
        if (rec){
            rp_streaming_mark(L->record + 4*i, &ps[i], half_Lx, half_Lz, L->mark + i, cross_z,
                              cross_x);
        }
    }
}

/* ghill's last loop and what it needs, on the calling thread's chunk (rp_split; all
 * particles outside a parallel region); its reductions go into *sane (&), *cross_z
 * and *cross_x (+). */
struct rp_last_region {
    struct reb_particle* ps;
    size_t N;
    struct rp_last_loop L;
    int known, pf;
    struct rp_split* split;   /* the threads' chunks (threads.h) */
};

static void rp_ghill_last_region(const struct rp_last_region* in, int* sane_out,
                                 uint64_t* cross_z_out, uint64_t* cross_x_out){
    RP_PROF(5, 1);
    const double t0 = rp_split_clock(in->split);
    struct reb_particle* const ps = in->ps;
    /* private copies: the stores to the particles cannot alias them */
    const struct rp_flow f = *in->L.f;
    struct rp_last_loop L = in->L;
    L.f = &f;
    const int known = in->known, pf = in->pf;
    const double* const record = L.record;
    int sane = 1;
    uint64_t cross_z = 0, cross_x = 0;
    /* the first loop's split (rp_split): every thread keeps its particles */
    size_t lo, hi;
    rp_split_range(in->split, in->N, &lo, &hi);
    if (known && record && !L.add && pf){
        rp_ghill_last_run(ps, lo, hi, &L, &sane, &cross_z, &cross_x, 1, 0, 1, 1);
    }else if (known && record && !L.add){
        rp_ghill_last_run(ps, lo, hi, &L, &sane, &cross_z, &cross_x, 1, 0, 1, 0);
    }else if (known && record && pf){
        rp_ghill_last_run(ps, lo, hi, &L, &sane, &cross_z, &cross_x, 1, 1, 1, 1);
    }else if (known && record){
        rp_ghill_last_run(ps, lo, hi, &L, &sane, &cross_z, &cross_x, 1, 1, 1, 0);
    }else{
        rp_ghill_last_run(ps, lo, hi, &L, &sane, &cross_z, &cross_x, known, L.add != NULL,
                          record != NULL, pf);
    }
    RP_PROF(5, 2);
    rp_split_work(in->split, t0);
    *sane_out &= sane;
    *cross_z_out += cross_z;
    *cross_x_out += cross_x;
}

/* What ghill's first loop needs besides the particles' own state. */
struct rp_first_region {
    struct reb_particle* ps;
    size_t N;
    const struct rp_flow* f;
    double* record;                    /* the streaming start record, or NULL */
    const struct rp_contacts_copy* copy;
    int common, common_g, pf;          /* the usual steps' loops (rp_ghill_step) */
    int reset;                         /* the loop zeroes the accelerations (rp_own_reset) */
    struct rp_split* split;            /* the threads' chunks (threads.h) */
};

/* ghill's first loop on the calling thread's chunk (rp_split; all particles outside
 * a parallel region); its reductions in *out. */
static void rp_ghill_first_region(const struct rp_first_region* in,
                                  struct rp_contacts_copy_sums* out){
    RP_PROF(2, 1);
    const double t0 = rp_split_clock(in->split);
    struct reb_particle* const ps = in->ps;
    const size_t N = in->N;
    const struct rp_flow* const fp = in->f;
    double* const record = in->record;
    const struct rp_contacts_copy cp = *in->copy;
    const int common = in->common, common_g = in->common_g, pf = in->pf, reset = in->reset;
    double rmax = 0., v2max = 0., u2max = 0.;
    int ok = 1, radius_changed = 0;
    uint64_t rows_pending = 0;
    /* By hand, in blocks from the top down, this thread's chunk [lo, hi) of the split
     * (rp_split, threads.h): after each block its rows get the operator's free-flight
     * rejection (contact_copy.h), in a loop of their own (the drift loop stays
     * lean), rows with a partner in a later chunk left pending.  Downwards: the
     * partners j > i of a row are copied by then, and the last loop, which runs
     * upwards, starts with the particles this loop touched last, and ends with
     * those the next step's first loop starts with (each pass finds part of
     * its data still in L2; any order gives the same bits: each iteration
     * touches its own particle, the reductions are max, &, | and integer +). */
    size_t lo, hi;
    rp_split_range(in->split, N, &lo, &hi);
    for (size_t b1 = hi; b1 > lo; b1 = b1 - lo > RP_COPY_BLOCK ? b1 - RP_COPY_BLOCK : lo){
        const size_t b0 = b1 - lo > RP_COPY_BLOCK ? b1 - RP_COPY_BLOCK : lo;
        if (common && pf){
            rp_ghill_first_run(ps, b0, b1, lo, fp, record, &cp, &rmax, &v2max, &u2max, &ok,
                               &radius_changed, 1, 1, 0, 1, 1, 1, 1, 1);
        }else if (common){
            rp_ghill_first_run(ps, b0, b1, lo, fp, record, &cp, &rmax, &v2max, &u2max, &ok,
                               &radius_changed, 1, 1, 0, 1, 1, 1, 1, 0);
        }else if (common_g && pf){
            rp_ghill_first_run(ps, b0, b1, lo, fp, record, &cp, &rmax, &v2max, &u2max, &ok,
                               &radius_changed, 1, 1, 1, 1, 1, 1, 1, 1);
        }else if (common_g){
            rp_ghill_first_run(ps, b0, b1, lo, fp, record, &cp, &rmax, &v2max, &u2max, &ok,
                               &radius_changed, 1, 1, 1, 1, 1, 1, 1, 0);
        }else{
            rp_ghill_first_run(ps, b0, b1, lo, fp, record, &cp, &rmax, &v2max, &u2max, &ok,
                               &radius_changed, record != NULL, reset, cp.add != NULL,
                               cp.state != NULL, cp.kick != 0., cp.with_window, cp.with_list,
                               pf);
        }
        if (cp.reject){
            rows_pending += rp_reject_block(&cp, b0, b1, hi);
        }
    }
    RP_PROF(2, 2);
    rp_split_work(in->split, t0);
    *out = (struct rp_contacts_copy_sums){rmax, v2max, u2max, ok, radius_changed, rows_pending};
}

static void rp_ghill_step(struct reb_simulation* r, void* state){
    struct rp_ghill_state* g = state;
    rp_handover_restore(r, &g->own, 1);
    if (rp_hill_step_refused(r, &g->own.hill) || rp_extras_replaced(r, &g->own)) return;
    if (rp_operators_adopt(r) != 0) return;
    r->gravity_ignore_terms = REB_GRAVITY_IGNORE_TERMS_NONE;
    const size_t N = r->N;
    struct reb_particle* const ps = r->particles;
    const double dt = r->dt;
    const struct rp_flow f = rp_flow_make(&g->own.hill, 0.5*dt);
    /* Each iteration touches its own particle only: any thread count gives
     * the same bits. */
    const int nt = rp_threads_for(g->own.threads, N);
    const int reset = rp_own_reset(r);
    /* Forces see the mid-step time: ghost-box slips are computed from r->t
     * (nothing in the first loop reads it). */
    r->t += 0.5*dt;
    /* Contacts with the exact pair operator (contact.c) act between two half
     * kicks of the other forces; without them the kick is the usual one. */
    const int pending = rp_contacts_operator_pending(r);
    const double kick = pending ? 0.5*dt : dt;
    /* The streaming sums' passes over the particles, when left to ghill
     * (streaming.h): the start record here, the crossing test in the last loop;
     * and the operator's copy loop with its half kick, when the acceleration
     * update between does nothing (contact_copy.h). */
    const struct rp_streaming_fold fold = rp_streaming_fold_begin(r);
    const struct rp_contacts_copy copy = pending && reset ? rp_contacts_copy_begin(r, dt, kick)
                                                          : (struct rp_contacts_copy){0};
    /* The usual steps, whose first loop is compiled without the tests of what
     * they all do (rp_ghill_first_run): the start record, the reset, the
     * folded copy with its kick, window and list; with or without gravity. */
    const int usual = fold.start && reset && copy.state && copy.kick != 0.
                      && copy.with_window && copy.with_list;
    const int common = usual && !copy.add, common_g = usual && copy.add;
    const int pf = N >= RP_PREFETCH_FROM;
    RP_PROF(8, 0);
    RP_PROF(2, 0);
    rp_split_begin(&g->split, N, nt);
    const struct rp_first_region first = {ps, N, &f, fold.start, &copy, common, common_g, pf,
                                          reset, &g->split};
    /* With one thread the region's body is called directly: libgomp allocates and
     * frees a team for every parallel region, its if clause false or not. */
    struct rp_contacts_copy_sums copied;
    if (nt > 1){
        double rmax = 0., v2max = 0., u2max = 0.;
        int ok = 1, radius_changed = 0;
        uint64_t rows_pending = 0;
        #pragma omp parallel num_threads(nt) \
            reduction(max:rmax, v2max, u2max) reduction(&:ok) reduction(|:radius_changed) \
            reduction(+:rows_pending)
        {
        struct rp_contacts_copy_sums t;
        rp_ghill_first_region(&first, &t);
        rmax = t.rmax;
        v2max = t.v2max;
        u2max = t.u2max;
        ok = t.ok;
        radius_changed = t.radius_changed;
        rows_pending = t.pending;
        }
        copied = (struct rp_contacts_copy_sums){rmax, v2max, u2max, ok, radius_changed,
                                                rows_pending};
    }else{
        rp_ghill_first_region(&first, &copied);
    }
    RP_PROF(2, 3);
    rp_streaming_fold_started(&fold);
    rp_contacts_copy_done(r, &copy, &copied);
    RP_PROF(13, 0);
    rp_update_acceleration(r, reset);
    RP_PROF(13, 3);
    if (pending){
        /* The operator gives the first half kick in its own particle loop. */
        if (!rp_contacts_operator(r, dt, kick)){
            #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
            for (size_t i = 0; i < N; i++){
                ps[i].vx += ps[i].ax*kick;
                ps[i].vy += ps[i].ay*kick;
                ps[i].vz += ps[i].az*kick;
            }
        }
    }
    int sane = 1;
    const int handover = rp_handover_allowed(r);
    /* REBOUND wraps at the time after the step: r->t as the two half steps make it. */
    const struct rp_rebound_wrap wrap = rp_rebound_wrap_make(r, r->t + 0.5*dt);
    uint64_t cross_z = 0, cross_x = 0;
    double quiet[3];
    rp_quiet_bounds(&wrap, handover, quiet);
    /* With the copy folded into the first loop nothing since its reset has changed
     * an acceleration (rp_contacts_copy_begin: no force but these; the operator
     * moves positions and velocities only): each is that reset's +0.0 (+ the
     * cached gravity), and the last loop need not read them. */
    const int known = copy.state != NULL;
    RP_PROF(5, 0);
    const double* const record = fold.test ? fold.start : NULL;
    const struct rp_last_region last = {ps, N, {&f, kick, copy.add, &wrap, handover,
                                                {quiet[0], quiet[1], quiet[2]}, record,
                                                fold.mark, fold.half_Lx, fold.half_Lz},
                                        known, pf, &g->split};
    if (nt > 1){
        #pragma omp parallel num_threads(nt) reduction(&:sane) reduction(+:cross_z, cross_x)
        rp_ghill_last_region(&last, &sane, &cross_z, &cross_x);
    }else{
        rp_ghill_last_region(&last, &sane, &cross_z, &cross_x);
    }
    RP_PROF(5, 3);
    rp_split_update(&g->split);
    rp_streaming_fold_tested(&fold, cross_z, cross_x);
    RP_PROF(8, 3);
    r->t += 0.5*dt;
    r->dt_last_done = dt;
    if (!sane) rp_hill_report_blowup(r, "ghill");
    else if (handover){
        r->boundary = REB_BOUNDARY_NONE;
        g->own.handed_over = 1;
        g->own.handover_step = r->steps_done;
        g->own.handovers++;
    }
}


static const struct reb_integrator rp_integrator_ghill = {
    .documentation =
        "Generalised Hill integrator of ringplug: drift-kick-drift with the exact "
        "flow of the Hill equations with independent Omega, kappa, nu as the drift, "
        "one force evaluation per step.",
    .step = rp_ghill_step,
    .synchronize = rp_ghill_synchronize,
    .create = rp_ghill_create,
    .free = rp_ghill_free,
    .field_descriptor_list = rp_own_fields,
};

/* ------------------------------------------------------------ ghill_rk4 --- */

struct rp_rk4_state {
    struct rp_own_head own;   /* first: rp_own_fields */
    size_t N_allocated;
    double* y0;     /* 6 per particle: state at the start of the step */
    double* ksum;   /* 6 per particle: k1 + 2 k2 + 2 k3 + k4 */
};
typedef char rp_rk4_own_first[offsetof(struct rp_rk4_state, own) == 0 ? 1 : -1];

static void* rp_rk4_create(void){
    return calloc(1, sizeof(struct rp_rk4_state));
}

static void rp_rk4_free(void* p){
    struct rp_rk4_state* s = p;
    if (s){
        free(s->own.record);
        free(s->y0);
        free(s->ksum);
    }
    free(s);
}

static void rp_rk4_step(struct reb_simulation* r, void* state){
    struct rp_rk4_state* s = state;
    if (rp_hill_step_refused(r, &s->own.hill) || rp_extras_replaced(r, &s->own)) return;
    if (rp_operators_adopt(r) != 0) return;
    r->gravity_ignore_terms = REB_GRAVITY_IGNORE_TERMS_NONE;
    const size_t N = r->N;
    struct reb_particle* const ps = r->particles;
    const double dt = r->dt;
    if (s->N_allocated < N){
        double* y0 = realloc(s->y0, 6*N*sizeof(double));
        double* ks = realloc(s->ksum, 6*N*sizeof(double));
        if (y0) s->y0 = y0;
        if (ks) s->ksum = ks;
        if (!y0 || !ks){
            rp_fail(r, "ringplug: out of memory in ghill_rk4.");
            return;
        }
        s->N_allocated = N;
    }
    double* const y0 = s->y0;
    double* const ks = s->ksum;
    const int nt = rp_threads_for(s->own.threads, N);
    const int reset = rp_own_reset(r);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++){
        double* y = y0 + 6*i;
        y[0] = ps[i].x;  y[1] = ps[i].y;  y[2] = ps[i].z;
        y[3] = ps[i].vx; y[4] = ps[i].vy; y[5] = ps[i].vz;
        memset(ks + 6*i, 0, 6*sizeof(double));
        if (reset) ps[i].ax = ps[i].ay = ps[i].az = 0.;
    }
    const double t0 = r->t;
    /* Stage k is evaluated at t0 + c[k] dt from y0 + c[k] dt k_{k-1}. */
    static const double weight[4] = {1., 2., 2., 1.};
    static const double c_next[4] = {0.5, 0.5, 1., 0.};
    for (int stage = 0; stage < 4; stage++){
        r->t = stage == 0 ? t0 : (stage < 3 ? t0 + 0.5*dt : (t0 + 0.5*dt) + 0.5*dt);
        rp_update_acceleration(r, reset);
        const double w = weight[stage];
        const double h = c_next[stage]*dt;
        #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
        for (size_t i = 0; i < N; i++){
            struct reb_particle* p = &ps[i];
            double hx, hy, hz;
            rp_hill_accel(&s->own.hill, p, &hx, &hy, &hz);
            const double k[6] = {p->vx, p->vy, p->vz, p->ax + hx, p->ay + hy, p->az + hz};
            double* y = y0 + 6*i;
            double* kk = ks + 6*i;
            for (int j = 0; j < 6; j++) kk[j] += w*k[j];
            if (stage < 3){
                p->x  = y[0] + h*k[0]; p->y  = y[1] + h*k[1]; p->z  = y[2] + h*k[2];
                p->vx = y[3] + h*k[3]; p->vy = y[4] + h*k[4]; p->vz = y[5] + h*k[5];
                if (reset) p->ax = p->ay = p->az = 0.;   /* for the next stage's update */
            }else{
                const double d6 = dt/6.;
                p->x  = y[0] + d6*kk[0]; p->y  = y[1] + d6*kk[1]; p->z  = y[2] + d6*kk[2];
                p->vx = y[3] + d6*kk[3]; p->vy = y[4] + d6*kk[4]; p->vz = y[5] + d6*kk[5];
            }
        }
    }
    r->t = (t0 + 0.5*dt) + 0.5*dt;   /* the same rounding as REBOUND's two half steps */
    r->dt_last_done = dt;
    int sane = 1;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1) reduction(&:sane)
    for (size_t i = 0; i < N; i++) sane &= rp_particle_sane(&ps[i]);
    if (!sane) rp_hill_report_blowup(r, "ghill_rk4");
}


static const struct reb_integrator rp_integrator_ghill_rk4 = {
    .documentation =
        "Classical RK4 on the generalised Hill equations (ringplug), four force "
        "evaluations per step: the scheme of the reference study, kept as the "
        "accuracy baseline.",
    .step = rp_rk4_step,
    .create = rp_rk4_create,
    .free = rp_rk4_free,
    .field_descriptor_list = rp_own_fields,
};

/* ---------------------------------------------------- Hill force (rebx) --- */

struct rp_hill_force {
    struct rp_force_head head;
    struct rp_hill hill;
};

static void rp_hill_force_update(struct reb_simulation* const r, struct rebx_force* const force,
                                 struct reb_particle* const ps, const int N){
    struct rp_hill_force* s = rp_force_state(r, force);
    if (s == NULL || rp_hill_invalid(&s->hill)){
        rp_fail(r, "ringplug: Hill force without valid frequencies.");
        return;
    }
    /* ias15 and bs: REBOUND takes the step; the integration stops after it. */
    char msg[256];
    if (r->status != REB_STATUS_GENERIC_ERROR && (rp_walks_replaced(r, msg, sizeof msg)
                                                  || rp_shear_mismatch(r, &s->hill, msg, sizeof msg))){
        rp_fail(r, "%s", msg);
    }
    for (int i = 0; i < N; i++){
        double ax, ay, az;
        rp_hill_accel(&s->hill, &ps[i], &ax, &ay, &az);
        ps[i].ax += ax;
        ps[i].ay += ay;
        ps[i].az += az;
    }
}

/* Turn a REBOUNDx force into the Hill force.  Returns its state (its
 * frequencies through rp_hill_force_hill), or NULL on failure. */
struct rp_hill_force* rp_hill_force_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                          double Omega, double kappa, double nu2){
    struct rp_hill_force* s = calloc(1, sizeof(*s));
    if (s == NULL) return NULL;
    s->hill = (struct rp_hill){.Omega = Omega, .kappa = kappa, .nu2 = nu2};
    if (rp_force_setup(rebx, force, &s->head, rp_hill_force_update, 1) != 0){
        free(s);
        return NULL;
    }
    return s;
}

/* The frequencies of a Hill force's state, which Python may change. */
struct rp_hill* rp_hill_force_hill(struct rp_hill_force* s){
    return s ? &s->hill : NULL;
}

/* The frequencies of the Hill force `force` of rebx, or NULL if `force` is not
 * a Hill force set up by rp_hill_force_setup. */
struct rp_hill* rp_hill_force_of(struct rebx_extras* rebx, struct rebx_force* force){
    if (rebx == NULL || force == NULL || force->update_accelerations != rp_hill_force_update){
        return NULL;
    }
    return rp_hill_force_hill(rebx_get_param(rebx, force->ap, RP_PARAM_STATE));
}

/* ------------------------------------------------------- registration --- */

/* REBOUND's list of custom integrators (rebound_internal.h). */
extern struct reb_integrator_configuration* reb_integrator_configurations_custom;

static int rp_integrator_is_registered(const char* name){
    const struct reb_integrator_configuration* c = reb_integrator_configurations_custom;
    for (size_t i = 0; c && c[i].name; i++){
        if (strcmp(c[i].name, name) == 0) return 1;
    }
    return 0;
}

static int rp_register_one(const struct reb_integrator integrator, const char* name){
    if (rp_integrator_is_registered(name)) return 0;
    if (reb_integrator_configurations_custom == NULL){
        reb_integrator_register(integrator, name);
        return rp_integrator_is_registered(name) ? 0 : -1;
    }
    /* REBOUND 5.2.2's reb_integrator_register reads one entry past its list
     * once any custom integrator exists (and hangs or crashes), so a second
     * integrator is appended the way that function would append it. */
    size_t n = 0;
    while (reb_integrator_configurations_custom[n].name) n++;
    struct reb_integrator_configuration* c =
        realloc(reb_integrator_configurations_custom, (n + 2)*sizeof(*c));
    if (c == NULL) return -1;
    c[n].callbacks = integrator;
    c[n].name = strdup(name);
    c[n].state = NULL;
    c[n + 1] = (struct reb_integrator_configuration){0};
    reb_integrator_configurations_custom = c;
    return c[n].name ? 0 : -1;
}

/* Register "ghill" and "ghill_rk4" with REBOUND; safe to call any number of
 * times.  Returns 0 on success. */
int rp_register_integrators(void){
    int err = rp_register_one(rp_integrator_ghill, "ghill");
    err |= rp_register_one(rp_integrator_ghill_rk4, "ghill_rk4");
    return err;
}

/* What this library was compiled against, checked by ringplug/_lib.py. */
size_t rp_built_simulation_struct_size(void){
    return sizeof(struct reb_simulation);
}

const char* rp_built_rebound_version(void){
    return RP_REBOUND_VERSION;
}

const char* rp_built_reboundx_version(void){
    return RP_REBOUNDX_VERSION;
}
