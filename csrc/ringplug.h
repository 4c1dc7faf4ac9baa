/**
 * ringplug.h: the small types shared by ringplug's C files.
 *
 * ringplug keeps its state in its own structs (never in globals), reached from
 * REBOUND through the integrator state (`r->integrator.state`) or through a
 * REBOUNDx force's pointer parameter.  SI units throughout.
 */
#ifndef RINGPLUG_H
#define RINGPLUG_H

#include <stdint.h>
#include "rebound.h"
#include "reboundx.h"

/* Frequencies of the central body at the guiding centre (rad/s).
 * nu2 is the vertical stiffness nu^2 (rad^2/s^2); it may be negative for a
 * vertically unstable equatorial plane, which the exact flow handles. */
struct rp_hill {
    double Omega;   /* circular frequency, > 0 */
    double kappa;   /* epicyclic frequency, > 0 */
    double nu2;     /* vertical frequency squared, any sign */
};

/* Name of the REBOUNDx pointer parameter that carries a struct rp_hill or a
 * struct rp_contacts to its force. */
#define RP_PARAM_STATE "ringplug_state"

/* First member of every state carried by RP_PARAM_STATE (forces and operators). */
struct rp_force_head {
    void (*free_state)(void* state);   /* NULL: the state is one malloc'd block */
    uint64_t token;                    /* set by Python's handle (rp_state_alive); 0 until then */
};

/* Attach `state` to a REBOUNDx force's or operator's parameters `ap` under
 * RP_PARAM_STATE, registering that parameter with REBOUNDx first if needed
 * (common.c). */
void rp_state_param_set(struct rebx_extras* rebx, struct rebx_node** ap, void* state);

/* Make two operators created by rebx_create_operator a pair of recorders that
 * share `state`: `start_step` before every step and `end_step` after it, both
 * freeing through `free_operator` (which must free the state once, when the
 * second of the two goes).  Returns 0, or -1 if REBOUNDx could not add a step
 * (common.c). */
int rp_operator_pair_setup(struct rebx_extras* rebx, struct rebx_operator* start,
                           struct rebx_operator* end, void* state,
                           void (*start_step)(struct reb_simulation*, struct rebx_operator*, double),
                           void (*end_step)(struct reb_simulation*, struct rebx_operator*, double),
                           void (*free_operator)(struct rebx_extras*, struct rebx_operator* const));

/* 1 if `state` (starting with a struct rp_force_head whose token is `token`)
 * is still the state of a force or an operator allocated in `rebx`, else 0: a
 * Python handle checks it before every use, so a removed force or operator
 * (whose state REBOUNDx has freed) is refused instead of read.  Only pointer
 * values are compared until the state is found among the live ones, so a
 * freed state is never read; the token tells a new state that happens to be
 * allocated at the old address from the old one (common.c). */
int rp_state_alive(struct rebx_extras* rebx, const void* state, uint64_t token);
/* Stamp a state with the token of the Python handle that holds it (common.c). */
void rp_state_set_token(void* state, uint64_t token);

/* Report an error (printf-style message) through REBOUND and stop the
 * integration (REB_STATUS_GENERIC_ERROR); common.c. */
void rp_fail(struct reb_simulation* r, const char* fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* Positions (m) at or beyond this in any coordinate are a blown-up run: no ring
 * patch is that large, and REBOUND's shear/periodic wrap (a loop subtracting
 * the box side) would take of order |x|/L iterations on them, for ever on an
 * infinite coordinate.  The one runaway limit of the integrators, the contacts
 * and the cut-off gravity. */
#define RP_POS_MAX 1e15

/* Set up a REBOUNDx force created by rebx_create_force to call `update` with
 * `state` (rebx_force.c).  Returns 0 on success. */
int rp_force_setup(struct rebx_extras* rebx, struct rebx_force* force,
                   struct rp_force_head* state,
                   void (*update)(struct reb_simulation* const, struct rebx_force* const,
                                  struct reb_particle* const, const int),
                   int velocity_dependent);
/* The state of a force set up by rp_force_setup. */
void* rp_force_state(struct reb_simulation* const r, struct rebx_force* const force);

/* Shear rate Psi = (kappa^2 - 4 Omega^2)/(2 Omega): a guiding centre at x moves
 * along y at Psi*x. */
static inline double rp_hill_Psi(const struct rp_hill* h){
    return (h->kappa*h->kappa - 4.*h->Omega*h->Omega)/(2.*h->Omega);
}

/* 0 if the frequencies define a shearing sheet (finite, Omega > 0, kappa > 0). */
int rp_hill_invalid(const struct rp_hill* h);

/* The Hill acceleration (without forces) of a particle at (x, v). */
static inline void rp_hill_accel(const struct rp_hill* h, const struct reb_particle* p,
                                 double* ax, double* ay, double* az){
    const double k2 = h->kappa*h->kappa;
    const double O = h->Omega;
    *ax = 2.*O*p->vy - (k2 - 4.*O*O)*p->x;
    *ay = -2.*O*p->vx;
    *az = -h->nu2*p->z;
}

/* ringplug's own integrators ("ghill", "ghill_rk4"), hill.c.  NULL/0/-1 when
 * the simulation's integrator is another one. */
struct rp_hill* rp_integrator_hill(struct reb_simulation* r);
uint64_t rp_integrator_token(struct reb_simulation* r);
int rp_integrator_set_token(struct reb_simulation* r, uint64_t token, const void* extras);
const char* rp_integrator_record(struct reb_simulation* r);
int rp_integrator_set_record(struct reb_simulation* r, const char* record);
uint64_t rp_integrator_handovers(struct reb_simulation* r);
/* 1 if the simulation's integrator is ringplug's "ghill". */
int rp_integrator_is_ghill(const struct reb_simulation* r);

/* REBOUNDx operators under ringplug's integrators (compose.c): give every
 * updater operator that REBOUNDx left without a step (it does so for
 * integrators it does not know) half a step before and half after each step.
 * Called at the start of a ghill/ghill_rk4 step; returns 0, or -1 after
 * reporting an error. */
int rp_operators_adopt(struct reb_simulation* r);
/* 1 if rp_operators_adopt would give an operator its steps (and run the first
 * half at once) in the next ghill/ghill_rk4 step. */
int rp_operators_pending(const struct reb_simulation* r);
/* The node of op's step in the REBOUNDx step list starting at n, or NULL. */
const struct rebx_node* rp_step_node(const struct rebx_node* n, const struct rebx_operator* op);

/* 1 if op is the after-step operator of ringplug's guard (compose.c) or of its
 * streaming sums (streaming.c): the post-step operators that ghill's boundary
 * hand-over (hill.c) knows to read nothing it changes. */
int rp_guard_is_end(const struct rebx_operator* op);
int rp_streaming_is_end(const struct rebx_operator* op);
/* REBOUNDx 5.1.0's force walk, which it sets as r->additional_forces when a
 * force is added (exported by libreboundx; declared in its internal core.h, not
 * reboundx.h). */
void rebx_additional_forces(struct reb_simulation* sim);
/* Its step walks, which it sets as r->pre_timestep_modifications and
 * r->post_timestep_modifications when an operator is added there (the same). */
void rebx_pre_timestep_modifications(struct reb_simulation* const r);
void rebx_post_timestep_modifications(struct reb_simulation* const r);

/* 1, with a one-line message in msg (n bytes), if REBOUND's pre- or
 * post-timestep function is no longer REBOUNDx's walk while REBOUNDx has
 * operators there: a function of the user's own set in its place drops them all
 * (ringplug's guard and streaming sums, the user's REBOUNDx operators). */
int rp_walks_replaced(const struct reb_simulation* r, char* msg, size_t n);

/* 1 if op is the guard's before-step operator, which moves no particle (it
 * refuses a step instead: compose.c). */
int rp_guard_is_start(const struct rebx_operator* op);

#endif
