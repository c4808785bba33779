/* vectors.h -- a tiny reader for lib/protocol/test_vectors.json (host tests only).
 * The file is flat: sections are arrays of objects whose values are strings or integers. */
#ifndef VECTORS_H
#define VECTORS_H
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *vec_load(const char *path)
{
    FILE *f = fopen(path, "rb");
    long n;
    char *buf;
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = (char *)malloc((size_t)n + 1); /* host test only */
    if (fread(buf, 1, (size_t)n, f) != (size_t)n) { fprintf(stderr, "short read\n"); exit(2); }
    buf[n] = 0;
    fclose(f);
    return buf;
}

/* iterate objects of section `name`: returns pointer to the next '{' after *cur, or NULL */
static const char *vec_next(const char *doc, const char *name, const char **cur)
{
    char key[64];
    const char *sec, *end, *obj;
    snprintf(key, sizeof key, "\"%s\": [", name);
    sec = strstr(doc, key);
    if (!sec) return NULL;
    end = strchr(sec, ']');
    obj = strchr(*cur ? *cur : sec, '{');
    if (!obj || obj > end) return NULL;
    *cur = strchr(obj, '}');
    return obj;
}

/* value of "key" inside the object at obj (up to its '}'): string into out, returns 1 if found */
static int vec_str(const char *obj, const char *key, char *out, size_t cap)
{
    char k[64];
    const char *end = strchr(obj, '}'), *p, *q;
    snprintf(k, sizeof k, "\"%s\": \"", key);
    p = strstr(obj, k);
    if (!p || p > end) return 0;
    p += strlen(k);
    q = strchr(p, '"');
    if ((size_t)(q - p) >= cap) { fprintf(stderr, "value too long\n"); exit(2); }
    memcpy(out, p, (size_t)(q - p));
    out[q - p] = 0;
    return 1;
}

static long vec_int(const char *obj, const char *key)
{
    char k[64];
    const char *end = strchr(obj, '}'), *p;
    snprintf(k, sizeof k, "\"%s\": ", key);
    p = strstr(obj, k);
    if (!p || p > end) { fprintf(stderr, "missing key %s\n", key); exit(2); }
    return strtol(p + strlen(k), NULL, 10);
}

static size_t vec_hex(const char *hex, unsigned char *out, size_t cap)
{
    size_t n = strlen(hex) / 2, i;
    if (n > cap) { fprintf(stderr, "hex too long\n"); exit(2); }
    for (i = 0; i < n; i++) {
        unsigned v;
        sscanf(hex + 2 * i, "%2x", &v);
        out[i] = (unsigned char)v;
    }
    return n;
}
#endif
