/* The checks of the native API's drivers (tests/c/native_driver.c, tests/c/robot_c_driver.c),
 * over check.h: the thread's last error, and CHECK_OK / CHECK_REFUSED (the exact message) /
 * CHECK_REFUSED_NAMING (a message containing a part). Include after ekf_allocator.h. */
#ifndef EKA_TEST_EKA_CHECK_H
#define EKA_TEST_EKA_CHECK_H

#include <string.h>

#include "check.h"

static const char *status_name(EkaStatus s) {
    const char *n = eka_status_name(s);
    return n ? n : "(unknown)";
}

/* The thread's last error, in a static buffer. */
static const char *last_error(void) {
    static char buf[512];
    eka_last_error(buf, sizeof buf);
    return buf;
}

#define CHECK_OK(call)                                                                           \
    do {                                                                                         \
        EkaStatus st_ = (call);                                                                  \
        CHECK(st_ == EKA_OK, "%s: %s", status_name(st_), last_error());                          \
    } while (0)

/* A refusal with `status` whose message is exactly `msg`. */
#define CHECK_REFUSED(call, status, msg)                                                         \
    do {                                                                                         \
        EkaStatus st_ = (call);                                                                  \
        CHECK(st_ == (status), "got %s (%s)", status_name(st_), last_error());                   \
        CHECK(strcmp(last_error(), (msg)) == 0, "message \"%s\"", last_error());                 \
    } while (0)

/* A refusal with `status` whose message contains `part`. */
#define CHECK_REFUSED_NAMING(call, status, part)                                                 \
    do {                                                                                         \
        EkaStatus st_ = (call);                                                                  \
        CHECK(st_ == (status), "got %s (%s)", status_name(st_), last_error());                   \
        CHECK(strstr(last_error(), (part)) != NULL, "message \"%s\" lacks \"%s\"", last_error(), \
              (part));                                                                           \
    } while (0)

#endif
