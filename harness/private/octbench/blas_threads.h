// The thread pool of the BLAS library LibTorch calls for its matrix products
// (Debian's LibTorch: OpenBLAS, pthread build). torch::set_num_threads() does
// not reach it: OpenBLAS starts one thread per core at load time and uses them
// for every product large enough, so a "one thread" cell ran two threads on a
// 2-core machine, the second spinning in sched_yield while it waits.
#pragma once

namespace octb {

/// Sets the BLAS library's thread count to `threads` (at least 1) when the
/// process has OpenBLAS loaded (openblas_set_num_threads, found with dlsym);
/// returns the count in effect afterwards, or 0 when no such library is
/// loaded (an MKL or Accelerate build of LibTorch: its own setting applies).
int set_blas_threads(int threads);

/// The threads a process computes with: LibTorch's intra-op threads and
/// OpenBLAS's (set_blas_threads), both `threads`. Every place that sets the
/// thread count calls this, so the two never part.
void set_compute_threads(int threads);

/// The BLAS library's thread count now (openblas_get_num_threads), or 0
/// without OpenBLAS.
int blas_threads();

/// OpenBLAS's own count at the process's start, before set_blas_threads():
/// one per core, or OPENBLAS_NUM_THREADS / OMP_NUM_THREADS (0 without
/// OpenBLAS). Cells trained by octbench before 2026-12-24 all ran with it.
int blas_default_threads();

}  // namespace octb
