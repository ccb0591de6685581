// A dataset file is first opened and checked in a forked child
// (Dataset::preflight_in_child), under a cap on its address space.
#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>

#include "dataset_schema.h"
#include "h5_file.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/preemption.h"

namespace octb {

using namespace h5;  // NOLINT(google-build-using-namespace): the HDF5 helpers of h5_file.h

// libhdf5 parses a file's superblock, object headers and heaps before octbench
// can check anything, and on malformed files it can crash there (the h5
// fuzzer found a heap-use-after-free under H5Aexists). So a file is first
// opened and checked in a forked child: when the child dies of a signal or
// hangs, the file is refused and this process never hands it to the library.
// (Crash isolation, not memory safety: damage that does not crash the child
// is not seen.) Dataset::open (dataset.cpp) forks and waits; the child runs
// Dataset::preflight_in_child, here.

namespace {
// libhdf5 sizes some of its buffers from fields of the file (the h5 fuzzer
// found a 4.3 GB allocation under H5Dread, made from a file of a few KB). The
// child may grow its address space by this much; past it an allocation fails
// there, the child reports an error, and the file is refused. (Not under
// AddressSanitizer, which reserves terabytes of address space up front; the
// fuzzers cap allocations themselves.)
constexpr uint64_t kPreflightGrowthBytes = uint64_t{2} << 30;

#if defined(__SANITIZE_ADDRESS__)
#define OCTB_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define OCTB_ASAN 1
#endif
#endif

void limit_address_space_growth(uint64_t bytes) {
#ifndef OCTB_ASAN
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return;
  unsigned long long pages = 0;
  const int got = std::fscanf(f, "%llu", &pages);
  std::fclose(f);
  if (got != 1) return;
  const uint64_t now = pages * static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
  struct rlimit rl;
  rl.rlim_cur = rl.rlim_max = now + bytes;
  ::setrlimit(RLIMIT_AS, &rl);
#else
  (void)bytes;
#endif
}
}  // namespace

void Dataset::preflight_in_child(const std::string& path) {
  std::fflush(nullptr);
  int msg[2];
  if (::pipe(msg) != 0) return;  // no pipe to spare: check in this process, as before
  const pid_t pid = ::fork();
  if (pid < 0) {  // no process to spare: check in this one, as before
    ::close(msg[0]);
    ::close(msg[1]);
    return;
  }
  if (pid == 0) {
    ::close(msg[0]);
    in_preflight_child = true;
    // a crash must end the child by its signal, whatever handlers the process
    // installed (a fuzzer's or a sanitizer's would turn it into an exit code)
    for (int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT, SIGALRM}) ::signal(sig, SIG_DFL);
    reset_preemption_signals_in_child();  // no watcher thread here: SIGTERM ends the child
    ::alarm(60);
    limit_address_space_growth(kPreflightGrowthBytes);
    // fault injection for the tests: the library crashing on this file
    const char* f = std::getenv("OCTBENCH_FAULT_INJECT");
    if (!f) f = std::getenv("OCTB_FAULT_INJECT");  // the older name, still read
    if (f && std::string(f) == "hdf5-crash") ::raise(SIGSEGV);
    int rc = 0;
    try {
      Dataset::open_impl(path);
    } catch (const InputError& e) {
      // the parent refuses the file with this message, without opening it itself
      const std::string m = e.what();
      for (size_t off = 0; off < m.size();) {
        const ssize_t w = ::write(msg[1], m.data() + off, m.size() - off);
        if (w <= 0) break;
        off += static_cast<size_t>(w);
      }
      rc = 3;
    } catch (...) {
      rc = 4;
    }
    ::_exit(rc);
  }
  ::close(msg[1]);
  std::string refusal;
  char buf[4096];
  for (;;) {
    const ssize_t r = ::read(msg[0], buf, sizeof buf);
    if (r > 0) {
      if (refusal.size() < (1u << 16)) refusal.append(buf, static_cast<size_t>(r));
    } else if (r == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(msg[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 3 && !refusal.empty()) throw InputError(refusal);
  const bool crashed =
      WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) != 0 &&
                              WEXITSTATUS(status) != 3 && WEXITSTATUS(status) != 4);
  if (crashed && !WIFSIGNALED(status))
    fail(path, fmt::format("the file crashed the HDF5 library while its structure was checked "
                           "(exit status {}, in a "
                           "separate process): it is malformed; refused",
                           WEXITSTATUS(status)));
  if (crashed)
    fail(path, fmt::format(
                   "the file crashed the HDF5 library while its structure was checked ({}{}): it "
                   "is malformed; "
                   "refused (re-create it with `octbench import` or `octbench simulate`)",
                   WTERMSIG(status) == SIGALRM ? "no answer in 60 s" : strsignal(WTERMSIG(status)),
                   WTERMSIG(status) == SIGALRM ? "" : ", in a separate process"));
}

}  // namespace octb
