/* The FOPDT model with a fault in every doStep from fault_time on, while the disturbance d
 * is above fault_d (sandbox tests): 1 writes through a null pointer (SIGSEGV), 2 loops
 * forever, 3 allocates 8 MB per step and never frees it, using the memory as naive code does
 * (a failed allocation is written to anyway). */
#include <stdlib.h>
#include <string.h>

#define model_record_inputs fopdt_record_inputs
#include "../../../models/fopdt/fopdt.c"
#undef model_record_inputs

static char *volatile kept; /* each block points to the one before: nothing is freed */

static void fault(Model *m, double time) {
    if (V[VR_fault] == 0 || time < V[VR_fault_time] || !(V[VR_d] > V[VR_fault_d])) return;
    if (V[VR_fault] == 1) {
        *(volatile int *)0 = 1;
    } else if (V[VR_fault] == 2) {
        for (volatile unsigned long i = 0;; i++) {
        }
    } else if (V[VR_fault] == 3) {
        size_t size = 8u << 20;
        char *p = malloc(size);
        memset(p, 1, size);
        *(char **)p = kept;
        kept = p;
    }
}

int model_record_inputs(Model *m, double time) {
    fault(m, time);
    return fopdt_record_inputs(m, time);
}
