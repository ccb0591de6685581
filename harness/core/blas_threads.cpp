#include "octbench/blas_threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>

#include <algorithm>

namespace octb {
namespace {

using SetFn = void (*)(int);
using GetFn = int (*)();

struct Blas {
  SetFn set = nullptr;
  GetFn get = nullptr;
  int initial = 0;
};

const Blas& blas() {
  static const Blas b = [] {
    Blas x;
    x.set = reinterpret_cast<SetFn>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
    x.get = reinterpret_cast<GetFn>(::dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
    if (!x.set || !x.get) x.set = nullptr, x.get = nullptr;
    x.initial = x.get ? x.get() : 0;
    return x;
  }();
  return b;
}

}  // namespace

int set_blas_threads(int threads) {
  const Blas& b = blas();
  if (!b.set) return 0;
  b.set(std::max(1, threads));
  return b.get();
}

void set_compute_threads(int threads) {
  at::set_num_threads(threads);
  set_blas_threads(threads);  // OpenBLAS keeps a pool of its own
}

int blas_threads() {
  const Blas& b = blas();
  return b.get ? b.get() : 0;
}

int blas_default_threads() { return blas().initial; }

}  // namespace octb
