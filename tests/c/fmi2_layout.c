/* Prints what the FMI 2.0 standard's headers (fmpy's copy, compiled against in place) make of
 * the types a host and an FMU share: the sizes of the scalar types, the size and member offsets
 * of fmi2CallbackFunctions, and the value of every enumerator. One "key value" per line; run by
 * tests/fmu_abi/headers.rs, which compares them with tests/fmu_abi/ffi.rs (the crates' own types are
 * bindgen's, from these headers: eka-fmi-sys). */
#include <stddef.h>
#include <stdio.h>

#include "fmi2Functions.h"

#define SIZE(t) printf("sizeof(%s) %lu\n", #t, (unsigned long)sizeof(t));
#define OFFSET(m)                                                                                \
    printf("offsetof(fmi2CallbackFunctions.%s) %lu\n", #m,                                       \
           (unsigned long)offsetof(fmi2CallbackFunctions, m));
#define VALUE(e) printf("%s %ld\n", #e, (long)(e));
#define STRING(s) printf("%s %s\n", #s, s);

int main(void) {
    SIZE(fmi2Component)
    SIZE(fmi2FMUstate)
    SIZE(fmi2ValueReference)
    SIZE(fmi2Real)
    SIZE(fmi2Integer)
    SIZE(fmi2Boolean)
    SIZE(fmi2Byte)
    SIZE(fmi2String)
    SIZE(fmi2Status)
    SIZE(fmi2Type)
    SIZE(fmi2StatusKind)
    SIZE(fmi2CallbackFunctions)
    OFFSET(logger)
    OFFSET(allocateMemory)
    OFFSET(freeMemory)
    OFFSET(stepFinished)
    OFFSET(componentEnvironment)
    STRING(fmi2TypesPlatform)
    STRING(fmi2Version)
    VALUE(fmi2True)
    VALUE(fmi2False)
    VALUE(fmi2OK)
    VALUE(fmi2Warning)
    VALUE(fmi2Discard)
    VALUE(fmi2Error)
    VALUE(fmi2Fatal)
    VALUE(fmi2Pending)
    VALUE(fmi2ModelExchange)
    VALUE(fmi2CoSimulation)
    VALUE(fmi2DoStepStatus)
    VALUE(fmi2PendingStatus)
    VALUE(fmi2LastSuccessfulTime)
    VALUE(fmi2Terminated)
    return 0;
}
