/* prof.c: the marks of prof.h (profiling build only). */
#include <stdio.h>
#include <stdlib.h>
#include "prof.h"
#ifdef RP_PROFILE
#include <omp.h>
struct rp_prof_ev { double t; int id; int ph; };
#define RP_PROF_T 4
#define RP_PROF_CAP (1u << 22)
static struct { struct rp_prof_ev* ev; size_t n; char pad[64]; } rp_prof_buf[RP_PROF_T];
void rp_prof_mark(int id, int ph){
    const double t = omp_get_wtime();
    const int th = omp_get_thread_num();
    if (th >= RP_PROF_T) return;
    if (rp_prof_buf[th].ev == NULL) rp_prof_buf[th].ev = malloc(RP_PROF_CAP*sizeof(struct rp_prof_ev));
    if (rp_prof_buf[th].n < RP_PROF_CAP) rp_prof_buf[th].ev[rp_prof_buf[th].n++] = (struct rp_prof_ev){t, id, ph};
}
void rp_prof_reset(void){ for (int i = 0; i < RP_PROF_T; i++) rp_prof_buf[i].n = 0; }
int rp_prof_dump(const char* path){
    FILE* f = fopen(path, "wb");
    if (!f) return -1;
    for (int i = 0; i < RP_PROF_T; i++){
        long long n = (long long)rp_prof_buf[i].n;
        fwrite(&n, sizeof n, 1, f);
        if (n) fwrite(rp_prof_buf[i].ev, sizeof(struct rp_prof_ev), (size_t)n, f);
    }
    fclose(f);
    return 0;
}
#else
typedef int rp_prof_unused;
#endif
