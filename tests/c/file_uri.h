/* fmuResourceLocation as an importer passes it (FMI 2.0, fmi2Instantiate): the file URI of an
 * unpacked FMU's resources directory. Shared by fmu_driver.c and bench_frame_robot.c; each
 * includes it once, after defining _XOPEN_SOURCE 700 (realpath). */
#ifndef EKA_TEST_FILE_URI_H
#define EKA_TEST_FILE_URI_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* "file://" + the absolute path of `dir` + "/resources", each byte outside RFC 3986's
 * unreserved set and '/' percent-encoded. Returns 0 when `dir` does not resolve or the URI does
 * not fit in `cap` bytes. */
static int file_uri(const char *dir, char *out, size_t cap) {
    char *abs = realpath(dir, NULL);
    if (!abs) return 0;
    size_t k = (size_t)snprintf(out, cap, "file://");
    int ok = 1;
    for (const unsigned char *c = (const unsigned char *)abs; *c && ok; c++) {
        int plain = (*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') ||
                    strchr("-._~/", *c);
        int n = plain ? snprintf(out + k, cap - k, "%c", *c) : snprintf(out + k, cap - k, "%%%02X", *c);
        if (n < 0 || (size_t)n >= cap - k) ok = 0; else k += (size_t)n;
    }
    free(abs);
    int n = snprintf(out + k, cap - k, "/resources");
    return ok && n > 0 && (size_t)n < cap - k;
}

#endif
