/* The handle registry and the FMU state frame of the FMI shims (see guard.h). */
#include "guard.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- live handles: an open-addressing hash set of pointers -------------------------- */

#define EMPTY ((uintptr_t)0)
#define DELETED ((uintptr_t)1) /* no handle is at address 1 */

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static uintptr_t *slots;
static size_t capacity, used; /* used counts live and deleted slots */
static void *quarantine[GUARD_QUARANTINE];
static size_t next_out;

static size_t slot_of(uintptr_t key, size_t cap) {
    key ^= key >> 33;
    key *= 0xff51afd7ed558ccdULL;
    key ^= key >> 33;
    return (size_t)key & (cap - 1);
}

static int grow(void) {
    size_t cap = capacity ? capacity * 2 : 64;
    uintptr_t *fresh = calloc(cap, sizeof *fresh);
    if (!fresh) return 0;
    size_t live = 0;
    for (size_t i = 0; i < capacity; i++) {
        if (slots[i] == EMPTY || slots[i] == DELETED) continue;
        size_t j = slot_of(slots[i], cap);
        while (fresh[j] != EMPTY) j = (j + 1) & (cap - 1);
        fresh[j] = slots[i];
        live++;
    }
    free(slots);
    slots = fresh;
    capacity = cap;
    used = live;
    return 1;
}

/* Slot of key, or SIZE_MAX; called with the lock held. */
static size_t find(uintptr_t key) {
    if (!capacity) return SIZE_MAX;
    for (size_t j = slot_of(key, capacity), k = 0; k < capacity; j = (j + 1) & (capacity - 1), k++) {
        if (slots[j] == EMPTY) return SIZE_MAX;
        if (slots[j] == key) return j;
    }
    return SIZE_MAX;
}

void guard_register(void *handle) {
    pthread_mutex_lock(&lock);
    if ((used + 1) * 2 <= capacity || grow()) {
        size_t j = slot_of((uintptr_t)handle, capacity);
        while (slots[j] != EMPTY && slots[j] != DELETED) j = (j + 1) & (capacity - 1);
        if (slots[j] == EMPTY) used++;
        slots[j] = (uintptr_t)handle;
    }
    pthread_mutex_unlock(&lock);
}

int guard_live(const void *handle) {
    if ((uintptr_t)handle <= DELETED) return 0;
    pthread_mutex_lock(&lock);
    int live = find((uintptr_t)handle) != SIZE_MAX;
    pthread_mutex_unlock(&lock);
    return live;
}

void guard_forget(void *handle) {
    void *release = NULL;
    pthread_mutex_lock(&lock);
    size_t j = find((uintptr_t)handle);
    if (j != SIZE_MAX) {
        slots[j] = DELETED;
        release = quarantine[next_out];
        quarantine[next_out] = handle;
        next_out = (next_out + 1) % GUARD_QUARANTINE;
    }
    pthread_mutex_unlock(&lock);
    free(release);
}

/* ---- the frame of a serialized FMU state --------------------------------------------- */

static const unsigned char MAGIC[8] = {'H', 'a', 'l', 'f', 'C', 'a', 'r', 'S'};
#define FORMAT 1

static uint64_t fnv1a(uint64_t h, const unsigned char *p, size_t n) {
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

static void put(unsigned char *p, uint64_t v, int n) {
    for (int i = 0; i < n; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static uint64_t get(const unsigned char *p, int n) {
    uint64_t v = 0;
    for (int i = 0; i < n; i++) v |= (uint64_t)p[i] << (8 * i);
    return v;
}

static uint64_t checksum(const unsigned char *head, const unsigned char *payload, size_t n) {
    return fnv1a(fnv1a(0xcbf29ce484222325ULL, head, 24), payload, n);
}

void guard_frame(unsigned char *out, int fmi_version, unsigned state, const unsigned char *payload, size_t n) {
    memcpy(out, MAGIC, sizeof MAGIC);
    put(out + 8, FORMAT, 2);
    put(out + 10, (uint64_t)fmi_version, 1);
    put(out + 11, 0, 1);
    put(out + 12, state, 4);
    put(out + 16, n, 8);
    put(out + 24, checksum(out, payload, n), 8);
}

int guard_unframe(const unsigned char *bytes, size_t size, int fmi_version, unsigned *state, size_t *n, char *why,
                  size_t nwhy) {
    if (size < GUARD_FRAME || memcmp(bytes, MAGIC, sizeof MAGIC)) {
        snprintf(why, nwhy, "the %zu bytes are not a serialized FMU state of this FMU", size);
        return 0;
    }
    if (get(bytes + 8, 2) != FORMAT || get(bytes + 10, 1) != (uint64_t)fmi_version) {
        snprintf(why, nwhy, "a serialized FMU state of format %u for FMI %u.0, not format %d for FMI %d.0",
                 (unsigned)get(bytes + 8, 2), (unsigned)get(bytes + 10, 1), FORMAT, fmi_version);
        return 0;
    }
    uint64_t length = get(bytes + 16, 8);
    if (length > size - GUARD_FRAME) { /* a larger buffer is fine: the host's, as it allocated it */
        snprintf(why, nwhy, "the serialized FMU state holds %zu bytes of data, its header says %llu (truncated)",
                 size - GUARD_FRAME, (unsigned long long)length);
        return 0;
    }
    if (get(bytes + 24, 8) != checksum(bytes, bytes + GUARD_FRAME, (size_t)length)) {
        snprintf(why, nwhy, "the serialized FMU state is damaged (checksum mismatch)");
        return 0;
    }
    *state = (unsigned)get(bytes + 12, 4);
    *n = (size_t)length;
    return 1;
}
