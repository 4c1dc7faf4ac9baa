/**
 * contact.h: the spring-dashpot contact force (contact.c), as Python sees it.
 *
 * The state of a "ringplug_contacts" REBOUNDx force starts with the four
 * structs below, in this order; ringplug/contact.py maps them with ctypes
 * (keep the two in step).  Everything after them is private to contact.c.
 * SI units throughout.
 */
#ifndef RP_CONTACT_H
#define RP_CONTACT_H

#include <stdint.h>
#include "ringplug.h"

/* The contact law and the neighbour-list settings (set from Python). */
struct rp_contact_params {
    /* Calibrated law (omega0 > 0): every pair, whatever its masses, has the same
     * restitution and contact duration: k = m* omega0^2, c = 2 zeta m* omega0
     * with the reduced mass m* = mi mj/(mi + mj). */
    double omega0;            /* natural angular frequency of the contact (rad/s) */
    double zeta;              /* damping ratio (dimensionless) */
    /* Fixed law (omega0 == 0): the same spring and dashpot for every pair. */
    double k;                 /* spring constant (N/m) */
    double c;                 /* dashpot constant (kg/s) */
    double t_contact;         /* duration of a head-on contact (s); for the step check */
    double min_impact_speed;  /* impacts slower than this (m/s) are not counted */
    double skin;              /* Verlet skin (m); 0: neighbour grid rebuilt every evaluation */
    int32_t check_dt;         /* check the step against t_contact (fixed-step integrators) */
    int32_t dt_warned;        /* the few-steps warning has been given */
    double min_steps;         /* refuse a step with fewer steps per contact than this */
    int32_t scheme;           /* RP_CONTACT_SCHEME_* */
    int32_t eps_law;          /* RP_EPS_* (calibrated law only) */
    /* Velocity-dependent restitution (eps_law BRIDGES): eps(v) = min(1, (v/eps_v_c)^-eps_p)
     * with v the pair's normal approach speed at the contact's onset. */
    double eps_v_c;           /* m/s */
    double eps_p;             /* dimensionless, >= 0 */
    /* Friction (mu > 0, calibrated law, FORCE scheme under ghill): a tangential
     * spring-dashpot with a Coulomb limit mu |F_n|, calibrated so that a sticking
     * contact of duration t_contact reverses the contact point's tangential
     * velocity times eps_t; particle spins in the contact state. */
    double mu;                /* friction coefficient, >= 0; 0: no friction */
    double eps_t;             /* tangential restitution of a sticking contact, in (0, 1] */
};

/* The restitution law of the calibrated contacts. */
#define RP_EPS_CONSTANT 0     /* eps_n of the calibration (zeta, omega0) for every contact */
#define RP_EPS_BRIDGES 1      /* damping chosen per contact at its onset (see contact.c) */

/* How the contact law enters a step.  FORCE: an acceleration, like any other
 * force, for every integrator.  EXACT: under ghill, the exact pair-contact
 * operator of contact.c between ghill's two half kicks (other integrators fall
 * back to FORCE). */
#define RP_CONTACT_SCHEME_FORCE 0
#define RP_CONTACT_SCHEME_EXACT 1

/* Counters, updated at every sampled evaluation (see contact.c). */
struct rp_contact_counters {
    uint64_t impacts;         /* new contacts so far (the impact rule in contact.c) */
    uint64_t overlapping;     /* overlapping pairs at the last sampled evaluation */
    double max_overlap;       /* largest overlap / min(Ri, Rj) seen at any evaluation */
    uint64_t evaluations;     /* force evaluations so far */
    uint64_t samples;         /* sampled evaluations so far */
    uint64_t builds;          /* neighbour-list builds so far */
    uint64_t last_step;       /* r->steps_done at the last sampled evaluation */
    int32_t have_sampled;     /* a sampled evaluation has happened */
    int32_t memory_valid;     /* the previous sample's contacts are known */
    double contact_time;      /* sum over pairs and sampled steps of the time in contact (s) */
};

/* Sums over sampled evaluations since the last read (reset by Python). */
struct rp_contact_sums {
    uint64_t samples;         /* sampled evaluations summed */
    double Fz_cross;          /* z-force (N) on the particle above z = 0 from its partner below */
    double Fx_cross;          /* x-force (N) on the particle at x > 0 from its partner at x < 0 */
    double virial[9];         /* sum over pairs of (ri - rj)_a F_b on i (N m), row-major a, b */
};

struct rp_contacts_public {
    struct rp_force_head head;
    struct rp_contact_params params;
    struct rp_contact_counters counters;
    struct rp_contact_sums sums;
};

/* Make a REBOUNDx force (created by rebx_create_force) the contact force.
 * Returns the state (whose first part is struct rp_contacts_public), or NULL. */
struct rp_contacts_public* rp_contacts_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                             const struct rp_contact_params* params);

/* The pairs in contact at the last sampled evaluation, as 2*n particle indices
 * (i < j), written to `out` if it holds 2*cap entries.  Returns n. */
size_t rp_contacts_memory(const struct rp_contacts_public* s, uint32_t* out, size_t cap);

/* Replace that memory (a checkpoint) for a simulation of N particles; the next
 * evaluation rebuilds the neighbour list.  Returns 0, or -1 (bad index or no
 * memory). */
int rp_contacts_set_memory(struct rp_contacts_public* s, const uint32_t* pairs, size_t n, size_t N);

/* The per-pair state of the contact history with Bridges restitution or friction:
 * the normal law chosen at the contact's onset and the tangential spring. */
struct rp_pair_state {
    double w;                 /* natural angular frequency of the contact (rad/s) */
    double a;                 /* its damping rate c/(2 m*) (1/s) */
    double xi[3];             /* tangential spring displacement (m) */
};

/* The contact history of the pairs that rp_contacts_memory lists, in its order:
 * their flags (`flags`, n entries) and per-pair states (`st`, n entries, only when
 * the state has them: Bridges restitution or friction).  Returns n, or (size_t)-1
 * if cap < n. */
size_t rp_contacts_history(const struct rp_contacts_public* s, uint8_t* flags,
                           struct rp_pair_state* st, size_t cap);
/* Restore that history after rp_contacts_set_memory with the same pairs.  Returns
 * 0, or -1 (count mismatch or no per-pair states). */
int rp_contacts_set_history(struct rp_contacts_public* s, const uint8_t* flags,
                            const struct rp_pair_state* st, size_t n);

/* Particle spins (rad/s, in the rotating frame of the patch, 3 per particle) with
 * friction: copy out (returns N, 0 without friction) or in (returns 0, or -1). */
size_t rp_contacts_spins(const struct rp_contacts_public* s, double* out, size_t cap_N);
int rp_contacts_set_spins(struct rp_contacts_public* s, const double* in, size_t N);

/* Restitution and duration (times omega0) of the clipped law's head-on impact at
 * damping ratio zeta, in closed form; and the damping ratio of a restitution in
 * (0, 1] (the inverse).  For Python's checks against its own calibration. */
void rp_clipped_impact(double zeta, double* eps, double* tau);
double rp_zeta_for_eps(double eps);

/* The exact pair-contact operator, for ghill (hill.c).  Pending: 1 if the
 * simulation has a contact force with the EXACT scheme (ghill then splits its
 * kick in two halves around rp_contacts_operator).  Operator: give every
 * particle the first half kick v += a kick, then apply the operator over the
 * step dt centred on the current (mid-step) time; returns 1 if it gave the kick
 * (0 only after an error found first, or without an EXACT contact force: the
 * caller kicks then).  Errors are reported through reb_simulation_error and
 * r->status, as from the force. */
int rp_contacts_operator_pending(struct reb_simulation* r);
int rp_contacts_operator(struct reb_simulation* r, double dt, double kick);

#endif
