/* A C program built against an older ekf_allocator.h, whose EkaConfig is smaller than the
 * library's: the Makefile derives that header from include/ekf_allocator.h by deleting the
 * struct's last field (`gradient_gain`, 8 bytes), which is how the struct grew between versions.
 * Linked to the current library, the program follows the documented flow,
 *
 *     eka_config_default(&cfg, sizeof cfg);  eka_allocator_new(&cfg, &a);
 *
 * and both calls must refuse it with EKA_INVALID_CONFIG, write nothing into or past the caller's
 * struct and read nothing past it. The struct lives in a guarded buffer (canary bytes after it),
 * and once more in a heap block of exactly its size, so that valgrind (make memcheck-c-native)
 * sees any access past it. Ends with "N passed, M failed"; exit status 1 if anything failed. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ekf_allocator.h"
#include "check.h"


static const char *last_error(void) {
    static char buf[512];
    eka_last_error(buf, sizeof buf);
    return buf;
}

#define FILL 0x5A

/* The caller's struct followed by canary bytes, as it would sit among the caller's data. */
struct Guarded {
    EkaConfig cfg;
    unsigned char tail[64];
};

static int all_bytes(const void *p, size_t n, unsigned char v) {
    const unsigned char *b = (const unsigned char *)p;
    size_t i;
    for (i = 0; i < n; i++)
        if (b[i] != v) return 0;
    return 1;
}

int main(void) {
    struct Guarded g;
    EkaConfig *heap;
    EkaAllocator *a = (EkaAllocator *)&g; /* any non-NULL: must come back NULL */
    EkaStatus s;
    char expect[256];

    printf("older header: sizeof(EkaConfig) = %u bytes\n", (unsigned)sizeof(EkaConfig));

    /* eka_config_default with the caller's size: refused, nothing written. */
    memset(&g, FILL, sizeof g);
    s = eka_config_default(&g.cfg, sizeof g.cfg);
    CHECK(s == EKA_INVALID_CONFIG, "eka_config_default gave %d", (int)s);
    CHECK(all_bytes(&g, sizeof g, FILL), "eka_config_default wrote into or past the struct");
    snprintf(expect, sizeof expect, "eka_config_default: the caller's EkaConfig has %u bytes",
             (unsigned)sizeof(EkaConfig));
    CHECK(strncmp(last_error(), expect, strlen(expect)) == 0, "message \"%s\"", last_error());

    /* The same into a heap block of exactly the caller's size. */
    heap = (EkaConfig *)malloc(sizeof *heap);
    if (!heap) return 2;
    memset(heap, FILL, sizeof *heap);
    s = eka_config_default(heap, sizeof *heap);
    CHECK(s == EKA_INVALID_CONFIG, "eka_config_default gave %d", (int)s);
    CHECK(all_bytes(heap, sizeof *heap, FILL), "eka_config_default wrote into the struct");

    /* A caller filling the struct by hand, with its own size first: eka_allocator_new refuses it
     * before reading past its first field. */
    memset(heap, 0, sizeof *heap);
    heap->struct_size = (uint32_t)sizeof *heap;
    heap->method = EKA_METHOD_EKF2;
    heap->n_joints = 3;
    heap->lengths[0] = heap->lengths[1] = heap->lengths[2] = 0.4;
    s = eka_allocator_new(heap, &a);
    CHECK(s == EKA_INVALID_CONFIG, "eka_allocator_new gave %d", (int)s);
    CHECK(a == NULL, "*out not NULLed on failure");
    snprintf(expect, sizeof expect,
             "eka_allocator_new: cfg: struct_size: the caller's EkaConfig has %u bytes",
             (unsigned)sizeof(EkaConfig));
    CHECK(strncmp(last_error(), expect, strlen(expect)) == 0, "message \"%s\"", last_error());
    free(heap);

    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
