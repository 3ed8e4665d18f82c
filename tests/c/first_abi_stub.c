/* A stand-in for the 0.1 library that tests/c/first_header_driver.c was linked against: the one
 * function it calls, with the 0.1 signature, in a library whose soname is
 * libekf_allocator.so.0.1 (the Makefile sets it). It writes nothing: the driver only shows which
 * library the loader binds it to. */
#include "ekf_allocator.h"

EkaStatus eka_config_default(EkaConfig *out) {
    (void)out;
    return EKA_OK;
}
