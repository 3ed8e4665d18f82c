/* The variadic fmi2CallbackLogger for tests/fmu_abi.rs, which stable Rust cannot define.
 *
 * It formats the message with vsnprintf, as a C host does, and hands the text to a sink written
 * in Rust. componentEnvironment must point to an abi_log_env; a NULL environment or sink drops
 * the message. Built by `make abi-logger` into target/c/libabi_logger.so, against the standard's
 * fmi2FunctionTypes.h (fmpy's), and dlopened by the test. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2FunctionTypes.h"

typedef void (*abi_log_sink)(void *user, const char *instance, int status, const char *category,
                             const char *message);

typedef struct {
    abi_log_sink sink;
    void *user;
} abi_log_env;

void abi_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                fmi2String category, fmi2String format, ...) {
    abi_log_env *e = (abi_log_env *)env;
    char small[1024];
    char *buf = small;
    va_list ap;
    int n;
    if (!e || !e->sink) return;
    if (!format) {
        e->sink(e->user, instance, status, category, "(NULL format)");
        return;
    }
    va_start(ap, format);
    n = vsnprintf(small, sizeof small, format, ap);
    va_end(ap);
    if (n < 0) {
        e->sink(e->user, instance, status, category, "(vsnprintf failed)");
        return;
    }
    if ((size_t)n >= sizeof small) {
        buf = (char *)malloc((size_t)n + 1);
        if (!buf) return;
        va_start(ap, format);
        vsnprintf(buf, (size_t)n + 1, format, ap);
        va_end(ap);
    }
    e->sink(e->user, instance, status, category, buf);
    if (buf != small) free(buf);
}

/* A logger of the standard's type, or this does not compile. */
const fmi2CallbackLogger abi_logger_is_a_logger = abi_logger;
