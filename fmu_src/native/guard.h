/* What both FMI shims keep to refuse a host's misuse instead of crashing on it.
 *
 * The handles a shim hands out (instances, FMU states) are its own small structs, never
 * pythonfmu's pointers, and every call looks its handle up here before it is dereferenced:
 * NULL, a pointer the shim never returned, or one it has freed (free twice, use after free)
 * is refused. A freed handle's memory is kept for a while (GUARD_QUARANTINE handles) before
 * it is released, so that a stale handle does not name the next object malloc returns.
 *
 * A serialized FMU state is framed: magic, format version, FMI version, the shim's state of
 * the instance, payload length and a checksum, so that bytes that are not one of this FMU's
 * states (garbage, truncated, damaged, another FMU's) are refused before they reach Python. */
#ifndef HALFCAR_GUARD_H
#define HALFCAR_GUARD_H

#include <stddef.h>
#include <stdint.h>

#define GUARD_QUARANTINE 4096

/* Record a live handle (memory from malloc/calloc). */
void guard_register(void *handle);
/* Whether handle is live (registered and not forgotten). Never dereferences it. */
int guard_live(const void *handle);
/* The handle is dead from now on: unregistered; its memory is freed later. */
void guard_forget(void *handle);

/* Bytes of the frame in front of a serialized FMU state's payload. */
#define GUARD_FRAME 32

/* Write the frame of a payload of n bytes at out[0..GUARD_FRAME) (the payload follows it). */
void guard_frame(unsigned char *out, int fmi_version, unsigned state, const unsigned char *payload, size_t n);

/* Check a framed FMU state in a buffer of size bytes: 1 and the state and payload length if
 * it is one of this FMI version's, else 0 and why (one line). */
int guard_unframe(const unsigned char *bytes, size_t size, int fmi_version, unsigned *state, size_t *n, char *why,
                  size_t nwhy);

#endif
