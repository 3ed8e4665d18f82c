/* Test only, never packaged: a stand-in for bcryptprimitives.dll, which Debian's wine 8 lacks.
 * Rust's std imports ProcessPrng from it (Windows 10 and later have it), so the FMUs' win64 DLLs
 * would not load under that wine. Placed beside the wine-run test driver, this forwards to
 * RtlGenRandom (advapi32's SystemFunction036), which wine has. */
#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T size) {
    for (; size > 0;) {
        ULONG n = size > 0x40000000 ? 0x40000000 : (ULONG)size;
        if (!SystemFunction036(data, n)) return FALSE;
        data += n;
        size -= n;
    }
    return TRUE;
}
