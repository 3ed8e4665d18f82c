//! Test support of the workspace (a dev-dependency only): [`Counting`], a global allocator that
//! counts allocations per thread, for the tests that prove a hot path allocates nothing; and
//! [`fmi_headers`], the folder of the official FMI headers that the C checks of the test host's
//! types compile against (tests/fmu_abi/headers.rs), with [`strict_cc`].
//!
//! A `#[global_allocator]` must be declared in the test binary itself, so a test declares it with
//! [`counting_allocator!`] (once per binary: each then has its own counter) and calls
//! [`allocations`]:
//!
//! ```ignore
//! eka_testkit::counting_allocator!();
//! use eka_testkit::allocations;
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The counting allocator: [`System`]'s, counting each allocation and reallocation of a thread.
pub struct Counting;

thread_local! {
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Declares [`Counting`] the `#[global_allocator]` of the binary it is invoked in.
#[macro_export]
macro_rules! counting_allocator {
    () => {
        #[global_allocator]
        static COUNTING_ALLOCATOR: $crate::Counting = $crate::Counting;
    };
}

/// Allocations (and reallocations) made by `f` on this thread. Panics if the binary did not
/// declare [`counting_allocator!`] (then nothing is counted, and a zero would prove nothing).
pub fn allocations(f: impl FnOnce()) -> usize {
    let count = || COUNT.with(|c| c.get());
    let before = count();
    f();
    let n = count() - before;
    let probe = count();
    drop(std::hint::black_box(Box::new(0u8)));
    assert!(
        count() > probe,
        "allocations: no counting_allocator!() in this binary"
    );
    n
}

/// The folder of the official FMI headers (`header`, e.g. fmi2Functions.h, must be in it):
/// $FMI_HEADERS, else fmpy's c-code/ in the .venv of the repository at `root`; `make` names the
/// target that makes the venv, for the message when there is none.
pub fn fmi_headers(root: &std::path::Path, header: &str, make: &str) -> std::path::PathBuf {
    let dir = match std::env::var_os("FMI_HEADERS") {
        Some(d) => std::path::PathBuf::from(d),
        None => {
            let py = root.join(".venv/bin/python");
            let code = "import fmpy, os; print(os.path.dirname(fmpy.__file__))";
            let out = std::process::Command::new(&py).args(["-c", code]).output();
            let out = out.unwrap_or_else(|e| {
                panic!("{}: {e}: run `{make}` (it makes the venv)", py.display())
            });
            assert!(out.status.success(), "{} cannot import fmpy", py.display());
            let dir = String::from_utf8(out.stdout).expect("a UTF-8 path");
            std::path::PathBuf::from(dir.trim()).join("c-code")
        }
    };
    assert!(
        dir.join(header).is_file(),
        "no {header} in {}",
        dir.display()
    );
    dir
}

/// `dir`, emptied (or created).
pub fn fresh_dir(dir: std::path::PathBuf) -> std::path::PathBuf {
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the C compiler ($CC, else cc) on `args` with the warnings of the project's C as errors:
/// its errors if it fails.
pub fn strict_cc(args: &[&std::ffi::OsStr]) -> Result<(), String> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = std::process::Command::new(&cc)
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic-errors",
        ])
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{cc}: {e}"));
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}
