/* Compiled into a test FMU only when it is built to load slowly (native_fmus.build_fmu's
 * load_seconds, as SLOW_LOAD_SECONDS): its shared library then sleeps that long while a
 * process loads it, once per process, as a large library on a slow file system or a
 * library that initializes a runtime makes its host wait. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

__attribute__((constructor)) static void slow_load(void)
{
    struct timespec left = {(time_t)SLOW_LOAD_SECONDS, 0};
    while (nanosleep(&left, &left) != 0)
        ;  /* a signal cut it short: sleep what is left */
}
