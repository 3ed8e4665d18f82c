//! Test support of the workspace (a dev-dependency only): [`Counting`], a global allocator that
//! counts allocations per thread, for the tests that prove a hot path allocates nothing; and
//! [`strict_cc`] and [`fresh_dir`], for the C checks of the test host's types against the FMI
//! headers (tests/fmu_abi/headers.rs).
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
