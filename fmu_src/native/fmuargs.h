/* Checks of the arguments of fmi2Instantiate / fmi3Instantiate* that pythonfmu's library
 * does not make (it crashes on a NULL or unusual resource location and takes any GUID):
 * the FMU's own modelDescription.xml is found from this binary's place
 * (binaries/<platform>/X.so -> ../../modelDescription.xml). */
#ifndef HALFCAR_FMUARGS_H
#define HALFCAR_FMUARGS_H

#include <stddef.h>

/* Normalize an FMI 2.0 resource URI into out: file:///p, file://localhost/p and file:/p
 * become file:///p (the rest unchanged, percent escapes included). Returns 0 and writes
 * why if the URI is NULL, not a file URI, or names no existing folder. */
int fmuargs_resource_uri(const char *uri, char *out, size_t n, char *why, size_t nwhy);

/* Whether an FMI 3.0 resource path names an existing folder (0 and why if not). */
int fmuargs_resource_path(const char *path, char *why, size_t nwhy);

/* Whether token equals the modelDescription's attribute attr ("guid" or
 * "instantiationToken"); 1 also when the file cannot be read (nothing to compare). */
int fmuargs_token_ok(const char *attr, const char *token, char *why, size_t nwhy);

#endif
