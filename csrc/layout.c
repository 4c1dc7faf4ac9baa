/**
 * layout.c: the layout of every struct that Python maps with ctypes.
 *
 * ringplug/_layout.py reads this table at import and checks each ctypes mirror
 * against it (size, and each field's name, offset and size), so a field added
 * here without its mirror fails the import with the struct and field named
 * instead of corrupting memory.  A struct mapped from Python gets a row here.
 */
#include <stddef.h>
#include <string.h>
#include "ringplug.h"
#include "contact.h"
#include "streaming.h"

struct rp_layout_row {
    const char* type;     /* struct name without "struct " */
    const char* field;    /* NULL: the row of the struct itself */
    size_t offset;        /* bytes; 0 for the struct's row */
    size_t size;          /* bytes: sizeof the field, or of the struct */
};

#define RP_STRUCT(T) {#T, NULL, 0, sizeof(struct T)}
#define RP_FIELD(T, f) {#T, #f, offsetof(struct T, f), sizeof(((struct T*)0)->f)}

static const struct rp_layout_row rp_layout[] = {
    RP_STRUCT(rp_force_head),
    RP_FIELD(rp_force_head, free_state),
    RP_FIELD(rp_force_head, token),

    RP_STRUCT(rp_hill),
    RP_FIELD(rp_hill, Omega),
    RP_FIELD(rp_hill, kappa),
    RP_FIELD(rp_hill, nu2),

    RP_STRUCT(rp_contact_params),
    RP_FIELD(rp_contact_params, omega0),
    RP_FIELD(rp_contact_params, zeta),
    RP_FIELD(rp_contact_params, k),
    RP_FIELD(rp_contact_params, c),
    RP_FIELD(rp_contact_params, t_contact),
    RP_FIELD(rp_contact_params, min_impact_speed),
    RP_FIELD(rp_contact_params, skin),
    RP_FIELD(rp_contact_params, check_dt),
    RP_FIELD(rp_contact_params, dt_warned),
    RP_FIELD(rp_contact_params, min_steps),
    RP_FIELD(rp_contact_params, scheme),
    RP_FIELD(rp_contact_params, eps_law),
    RP_FIELD(rp_contact_params, eps_v_c),
    RP_FIELD(rp_contact_params, eps_p),
    RP_FIELD(rp_contact_params, mu),
    RP_FIELD(rp_contact_params, eps_t),

    RP_STRUCT(rp_pair_state),
    RP_FIELD(rp_pair_state, w),
    RP_FIELD(rp_pair_state, a),
    RP_FIELD(rp_pair_state, xi),

    RP_STRUCT(rp_contact_counters),
    RP_FIELD(rp_contact_counters, impacts),
    RP_FIELD(rp_contact_counters, overlapping),
    RP_FIELD(rp_contact_counters, max_overlap),
    RP_FIELD(rp_contact_counters, evaluations),
    RP_FIELD(rp_contact_counters, samples),
    RP_FIELD(rp_contact_counters, builds),
    RP_FIELD(rp_contact_counters, last_step),
    RP_FIELD(rp_contact_counters, have_sampled),
    RP_FIELD(rp_contact_counters, memory_valid),
    RP_FIELD(rp_contact_counters, contact_time),

    RP_STRUCT(rp_contact_sums),
    RP_FIELD(rp_contact_sums, samples),
    RP_FIELD(rp_contact_sums, Fz_cross),
    RP_FIELD(rp_contact_sums, Fx_cross),
    RP_FIELD(rp_contact_sums, virial),

    RP_STRUCT(rp_contacts_public),
    RP_FIELD(rp_contacts_public, head),
    RP_FIELD(rp_contacts_public, params),
    RP_FIELD(rp_contacts_public, counters),
    RP_FIELD(rp_contacts_public, sums),

    RP_STRUCT(rp_streaming_sums),
    RP_FIELD(rp_streaming_sums, steps),
    RP_FIELD(rp_streaming_sums, n_cross_z),
    RP_FIELD(rp_streaming_sums, n_cross_x),
    RP_FIELD(rp_streaming_sums, time),
    RP_FIELD(rp_streaming_sums, q_z),
    RP_FIELD(rp_streaming_sums, q_x),

    RP_STRUCT(rp_streaming_public),
    RP_FIELD(rp_streaming_public, head),
    RP_FIELD(rp_streaming_public, sums),
};

size_t rp_layout_rows(void){
    return sizeof(rp_layout)/sizeof(rp_layout[0]);
}

/* Row i: its struct name, field name ("" for the struct's own row), offset and
 * size (bytes).  Returns 0, or -1 if i is out of range. */
int rp_layout_row(size_t i, const char** type, const char** field, size_t* offset, size_t* size){
    if (i >= rp_layout_rows()) return -1;
    const struct rp_layout_row* row = &rp_layout[i];
    *type = row->type;
    *field = row->field ? row->field : "";
    *offset = row->offset;
    *size = row->size;
    return 0;
}
