/* What the project's C hosts (host/closed_loop.c, tests/hosts/cs_host.c) share: reading
 * a file whole and a minimal scan of the model description's XML attributes. A header of
 * static functions, so that each host stays one compilation unit (cs_host.c is built for
 * Linux and with mingw-w64 for Windows). */
#ifndef TORUS_HOST_XML_H
#define TORUS_HOST_XML_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the whole file at `path`, NUL-terminated (free it), or NULL */
static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    if (s && fread(s, 1, (size_t)n, f) != (size_t)n) { free(s); s = NULL; }
    if (s) s[n] = 0;
    fclose(f);
    return s;
}

/* the value of attribute `attr` in the first element after `from` (minimal XML scan) */
static int attribute(const char *from, const char *attr, char *out, size_t len) {
    char key[64];
    snprintf(key, sizeof key, " %s=\"", attr);
    const char *p = strstr(from, key);
    if (!p) return 0;
    p += strlen(key);
    const char *q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= len) return 0;
    memcpy(out, p, (size_t)(q - p));
    out[q - p] = 0;
    return 1;
}

#endif
