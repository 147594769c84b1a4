//! The program's allocator: the system's, asking Linux to back allocations of 4 MiB and more
//! with transparent huge pages (`madvise(MADV_HUGEPAGE)`), which many kernels are set to give
//! only when asked (`/sys/kernel/mm/transparent_hugepage/enabled` = `madvise`, as on this
//! project's machines).
//!
//! The MPM's particle arrays (about 500 bytes a particle) and grid (32 bytes a node) are
//! read and written through every step in an order that jumps between pages: a 3×3×3
//! stencil touches three z-layers of nodes 135 kB apart on a 64³ grid, a block's particles
//! come from several arrays. On 4 kB pages each such jump can be a TLB miss, which in a
//! virtual machine costs a two-level page walk (what it measured: docs/perf.md, "MPM").
//!
//! Elsewhere (not Linux) the system allocator as it is. A refused `madvise` (a kernel
//! without transparent huge pages) changes nothing.

use std::alloc::{GlobalAlloc, Layout, System};

/// The system allocator, with huge pages asked for large allocations (module doc).
pub struct HugePages;

/// From this size an allocation is asked huge pages (2 MiB each: at least one whole page
/// falls inside).
const LARGE: usize = 4 << 20;

/// Ask for huge pages under the whole 4 kB pages of `size` bytes at `ptr`.
#[cfg(target_os = "linux")]
fn advise(ptr: *mut u8, size: usize) {
    const PAGE: usize = 4096;
    if ptr.is_null() || size < LARGE {
        return;
    }
    let start = (ptr as usize).next_multiple_of(PAGE);
    let end = (ptr as usize + size) / PAGE * PAGE;
    if end > start {
        // SAFETY: the range is within the allocation just made (whole pages of it), and
        // MADV_HUGEPAGE changes how the kernel backs it, not its contents.
        unsafe { libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_: *mut u8, _: usize) {}

// SAFETY: every call goes to `System` with the caller's arguments; `advise` only gives the
// kernel advice about memory just allocated.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's.
        let ptr = unsafe { System.alloc(layout) };
        advise(ptr, layout.size());
        ptr
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's.
        let ptr = unsafe { System.alloc_zeroed(layout) };
        advise(ptr, layout.size());
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's.
        let new = unsafe { System.realloc(ptr, layout, new_size) };
        advise(new, new_size);
        new
    }
}
