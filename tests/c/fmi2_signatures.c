/* The function types through which tests/fmu_abi/ffi.rs (the suite's foreign host) calls the
 * fmi2* exports, against the FMI 2.0 standard's own headers (fmpy ships them; they are compiled
 * against where they are, never copied here). Compiled, never run, by tests/fmu_abi/headers.rs
 * with -Werror -pedantic-errors and one generated header, fmi2_host.h: ffi.rs's table as typedefs
 * ffi_<name>_t. Each is assigned to the standard's fmi2<name>TYPE*: a drifted signature is an
 * incompatible pointer, a function missing from the table an unknown type. The list below is the
 * standard's Co-Simulation API (FMI 2.0, §2.1 and §4.2), all of it. The exports themselves are
 * checked as they compile (export_fmi2!, eka-fmi-sys). */
#include "fmi2FunctionTypes.h"

#include "fmi2_host.h"

#define FMI2_CS_FUNCTIONS(X)                                                                     \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate)          \
    X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode)                    \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal)                   \
    X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger)       \
    X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate)                     \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate)                   \
    X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) X(fmi2SetRealInputDerivatives)    \
    X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus)             \
    X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus)                         \
    X(fmi2GetStringStatus)

#define CHECK(name) name##TYPE *const host_##name = (ffi_##name##_t *)0;
FMI2_CS_FUNCTIONS(CHECK)
#undef CHECK
