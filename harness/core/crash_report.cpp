#include "octbench/crash_report.h"

#include <execinfo.h>
#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstring>

namespace octb {
namespace {

constexpr int kFatalSignals[] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT};

// The context a crash is reported in, built before anything can crash (the
// handler only reads it). `g_active` is set last and cleared first.
struct Context {
  char what[1024];
  char next[4096];
  char path[4096];
  char tmp[4096 + 32];
  char head[16384];
  char tail[16384];
};
Context g_context;
std::atomic<bool> g_active{false};
std::atomic<bool> g_installed{false};
std::atomic<bool> g_crashing{false};

// Room for the handler to run when the crash is a stack overflow.
alignas(16) char g_alt_stack[64 * 1024];

bool copy_in(char* dst, size_t cap, const std::string& s) {
  if (s.size() + 1 > cap) return false;
  std::memcpy(dst, s.c_str(), s.size() + 1);
  return true;
}

void put(int fd, const char* s) {
  size_t n = std::strlen(s);
  while (n > 0) {
    const ssize_t w = ::write(fd, s, n);
    if (w <= 0) return;
    s += w;
    n -= static_cast<size_t>(w);
  }
}

// Decimal digits of a small non-negative number, without the C library.
void put_int(int fd, long v) {
  char buf[24];
  int i = sizeof buf - 1;
  buf[i] = 0;
  if (v < 0) v = 0;
  do {
    buf[--i] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v > 0 && i > 0);
  put(fd, buf + i);
}

void put_signal(int fd, int sig) {
  put(fd, "signal ");
  put_int(fd, sig);
  put(fd, " (");
  put(fd, fatal_signal_name(sig));
  put(fd, ")");
}

void write_failed_json(int sig) {
  const int fd = ::open(g_context.tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return;
  put(fd, g_context.head);
  put_signal(fd, sig);
  put(fd, g_context.tail);
  const bool ok = ::fsync(fd) == 0 || errno == EINVAL;
  ::close(fd);
  if (ok && ::rename(g_context.tmp, g_context.path) == 0) return;
  ::unlink(g_context.tmp);
}

extern "C" void on_fatal_signal(int sig) {
  if (g_crashing.exchange(true)) {  // a second crash while reporting the first: just die
    ::signal(sig, SIG_DFL);
    ::raise(sig);
    return;
  }
  const bool in_context = g_active.load();
  put(STDERR_FILENO, "\noctbench: crashed with ");
  put_signal(STDERR_FILENO, sig);
  if (in_context) {
    put(STDERR_FILENO, " in ");
    put(STDERR_FILENO, g_context.what);
  }
  put(STDERR_FILENO,
      ". This is a bug (in octbench, a plugin or a library); files written before are kept.\n");
  if (in_context) {
    write_failed_json(sig);
    put(STDERR_FILENO, "octbench: recorded in ");
    put(STDERR_FILENO, g_context.path);
    put(STDERR_FILENO, "\noctbench: ");
    put(STDERR_FILENO, g_context.next);
    put(STDERR_FILENO, "\n");
  }
  put(STDERR_FILENO,
      "octbench: backtrace (addr2line -f -C -e MODULE OFFSET names a frame; a report with it "
      "helps):\n");
  void* frames[64];
  const int n = ::backtrace(frames, 64);
  ::backtrace_symbols_fd(frames, n, STDERR_FILENO);
  // die of the same signal: the exit status says which, and a core is written where enabled
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

}  // namespace

const char* fatal_signal_name(int sig) {
  switch (sig) {
    case SIGSEGV:
      return "SIGSEGV, invalid memory access";
    case SIGBUS:
      return "SIGBUS, bus error";
    case SIGFPE:
      return "SIGFPE, arithmetic exception";
    case SIGILL:
      return "SIGILL, illegal instruction";
    case SIGABRT:
      return "SIGABRT, aborted";
    default:
      return "signal";
  }
}

void install_crash_report() {
  if (g_installed.exchange(true)) return;
  // backtrace() loads libgcc_s on its first call, which allocates: do it now
  void* warm[1];
  (void)::backtrace(warm, 1);
  stack_t ss{};
  ss.ss_sp = g_alt_stack;
  ss.ss_size = sizeof g_alt_stack;
  (void)::sigaltstack(&ss, nullptr);
  for (int sig : kFatalSignals) {
    struct sigaction old {};
    if (::sigaction(sig, nullptr, &old) != 0) continue;
    if (old.sa_handler != SIG_DFL || (old.sa_flags & SA_SIGINFO))
      continue;  // someone else's (a sanitizer's): leave it
    struct sigaction sa {};
    sa.sa_handler = on_fatal_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_ONSTACK | SA_NODEFER;
    ::sigaction(sig, &sa, nullptr);
  }
}

CrashContext::CrashContext(const std::string& what, const std::string& next,
                           const std::string& failed_json_path, const std::string& failed_json_head,
                           const std::string& failed_json_tail) {
  g_active.store(false);
  const std::string tmp = failed_json_path + ".partial-" + std::to_string(::getpid());
  if (copy_in(g_context.what, sizeof g_context.what, what) &&
      copy_in(g_context.next, sizeof g_context.next, next) &&
      copy_in(g_context.path, sizeof g_context.path, failed_json_path) &&
      copy_in(g_context.tmp, sizeof g_context.tmp, tmp) &&
      copy_in(g_context.head, sizeof g_context.head, failed_json_head) &&
      copy_in(g_context.tail, sizeof g_context.tail, failed_json_tail))
    g_active.store(true);
}

CrashContext::~CrashContext() { g_active.store(false); }

}  // namespace octb
