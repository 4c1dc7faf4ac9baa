/* prof.h: per-region, per-thread wall-clock marks of a profiling build
 * (-DRP_PROFILE); nothing in an ordinary build. */
#ifndef RP_PROF_H
#define RP_PROF_H
#ifdef RP_PROFILE
void rp_prof_mark(int id, int ph);
#define RP_PROF(id, ph) rp_prof_mark(id, ph)
#else
#define RP_PROF(id, ph) ((void)0)
#endif
#endif
