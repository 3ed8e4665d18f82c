/* The check macro of the C test drivers of the native API: CHECK(cond, printf-args...) counts a
 * pass or prints the failure with its location and the message. Each driver ends with
 * printf("%d passed, %d failed\n", passed, failed). One translation unit per program, so the
 * counters are plain statics. */
#ifndef EKA_TEST_CHECK_H
#define EKA_TEST_CHECK_H

#include <stdio.h>

static int passed, failed;

#define CHECK(cond, ...)                                                                         \
    do {                                                                                         \
        if (cond) {                                                                              \
            passed++;                                                                            \
        } else {                                                                                 \
            failed++;                                                                            \
            printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                               \
            printf(__VA_ARGS__);                                                                 \
            printf("\n");                                                                        \
        }                                                                                        \
    } while (0)

#endif
