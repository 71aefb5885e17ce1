/* Adapter from the plant loop's controller call to a generated float32 NAME_step. */
#ifndef PG_ADAPTER_H
#define PG_ADAPTER_H
#include <stdint.h>

/* cdef begin */
typedef struct {
    uintptr_t step;    /* address of NAME_step */
    uintptr_t state;   /* address of a NAME_state_t */
} pg_f32_ctx_t;
int pg_f32_ctrl(void *ctx, const double *e, const double *y, double *u);
/* cdef end */

#endif
