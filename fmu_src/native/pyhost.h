/* Find and start a Python interpreter for a pythonfmu FMU, then load pythonfmu's library.
 *
 * The FMI shims (fmi2_shim.c, fmi3_shim.c) are the FMU's binary. pythonfmu's and
 * pythonfmu3's own binary (shipped beside the shim as libpythonfmu-export.so) calls the
 * Python C API without linking libpython, so it loads only into a process that already has
 * Python. pyhost_load() gives it one: see pyhost.c for the search order. */
#ifndef HALFCAR_PYHOST_H
#define HALFCAR_PYHOST_H

#include <stddef.h>

/* Receives one message; error != 0 for a failure the host must see. */
typedef void (*pyhost_log_fn)(void *env, int error, const char *message);

/* Make sure Python runs in this process and return the handle of pythonfmu's library
 * (NULL after logging every candidate tried and why it failed). Thread safe; the work is
 * done once per loaded shim, later calls return the same handle or the same failure. */
void *pyhost_load(pyhost_log_fn log, void *env);

#endif
