#include <valgrind/callgrind.h>
static int collecting = 0;
void cg_start(void) { CALLGRIND_START_INSTRUMENTATION; }
void cg_on(void) { if (!collecting) { CALLGRIND_TOGGLE_COLLECT; collecting = 1; } }
void cg_off(void) { if (collecting) { CALLGRIND_TOGGLE_COLLECT; collecting = 0; } }
