/* See fmuargs.h. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fmuargs.h"

static int is_dir(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

static int hex(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The path of a file URI's path part, percent escapes decoded (only to look at the folder). */
static void decode(const char *in, char *out, size_t n) {
    size_t j = 0;
    for (size_t i = 0; in[i] && j + 1 < n; i++) {
        int a, b;
        if (in[i] == '%' && (a = hex(in[i + 1])) >= 0 && (b = hex(in[i + 2])) >= 0) {
            out[j++] = (char)(a * 16 + b);
            i += 2;
        } else {
            out[j++] = in[i];
        }
    }
    out[j] = 0;
}

int fmuargs_resource_uri(const char *uri, char *out, size_t n, char *why, size_t nwhy) {
    if (!uri || !*uri) {
        snprintf(why, nwhy, "fmuResourceLocation is %s: this FMU needs its resources folder "
                 "(file:///<FMU folder>/resources)", uri ? "empty" : "NULL");
        return 0;
    }
    const char *path = NULL;
    if (strncmp(uri, "file:///", 8) == 0) path = uri + 7;
    else if (strncmp(uri, "file://localhost/", 17) == 0) path = uri + 16;
    else if (strncmp(uri, "file:/", 6) == 0 && uri[6] != '/') path = uri + 5;
    if (!path) {
        snprintf(why, nwhy, "fmuResourceLocation = '%s' is not a local file URI "
                 "(file:///<FMU folder>/resources)", uri);
        return 0;
    }
    char folder[PATH_MAX];
    decode(path, folder, sizeof folder);
    if (!is_dir(folder)) {
        snprintf(why, nwhy, "fmuResourceLocation = '%s': no folder %s", uri, folder);
        return 0;
    }
    snprintf(out, n, "file://%s", path);
    return 1;
}

int fmuargs_resource_path(const char *path, char *why, size_t nwhy) {
    if (!path || !*path) {
        snprintf(why, nwhy, "resourcePath is %s: this FMU needs its resources folder",
                 path ? "empty" : "NULL");
        return 0;
    }
    if (!is_dir(path)) {
        snprintf(why, nwhy, "resourcePath = '%s' is not a folder", path);
        return 0;
    }
    return 1;
}

/* modelDescription.xml beside binaries/: two folders above this binary. */
static int description_path(char *out, size_t n) {
    Dl_info info;
    char real[PATH_MAX];
    if (!dladdr((void *)&fmuargs_token_ok, &info) || !info.dli_fname || !realpath(info.dli_fname, real))
        return 0;
    char *slash = strrchr(real, '/');
    if (!slash) return 0;
    *slash = 0;
    snprintf(out, n, "%s/../../modelDescription.xml", real);
    return 1;
}

int fmuargs_token_ok(const char *attr, const char *token, char *why, size_t nwhy) {
    char path[PATH_MAX + 32], key[64];
    if (!description_path(path, sizeof path)) return 1;
    FILE *f = fopen(path, "rb");
    if (!f) return 1;
    /* the attribute sits in the root element, within the first few kB */
    char head[16384];
    size_t got = fread(head, 1, sizeof head - 1, f);
    fclose(f);
    head[got] = 0;
    snprintf(key, sizeof key, " %s=\"", attr);
    const char *start = strstr(head, key);
    if (!start) return 1;
    start += strlen(key);
    const char *end = strchr(start, '"');
    if (!end) return 1;
    size_t len = (size_t)(end - start);
    if (token && strlen(token) == len && strncmp(token, start, len) == 0) return 1;
    snprintf(why, nwhy, "%s = '%s' is not this FMU's (%.*s): the host's modelDescription is "
             "not this FMU's", attr, token ? token : "(NULL)", (int)len, start);
    return 0;
}
