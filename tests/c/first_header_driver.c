/* A program built against the first ekf_allocator.h, of version 0.1, whose
 *
 *     EkaStatus eka_config_default(EkaConfig *out);
 *
 * took no size: the Makefile derives that header from include/ekf_allocator.h by restoring the
 * one-argument declaration, and links the program against a stand-in for the 0.1 library (soname
 * libekf_allocator.so.0.1, tests/c/first_abi_stub.c). Linked so, the program needs
 * libekf_allocator.so.0.1 at run time. The current library's soname changed with its ABI
 * (libekf_allocator.so.0.2), so against it the loader refuses to start the program: it cannot
 * call the two-argument function with garbage in the size register, as it could when the
 * signature changed under the same soname (issue 23). `make test-c-native` runs it both ways. */
#include <stdio.h>

#include "ekf_allocator.h"

int main(void) {
    EkaConfig cfg;
    EkaStatus s = eka_config_default(&cfg);
    printf("eka_config_default(&cfg) = %d\n", (int)s);
    return s == EKA_OK ? 0 : 1;
}
