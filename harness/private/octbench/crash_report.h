// Crash reports: what a fatal signal leaves behind.
//
// A crash (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT: a bug in octbench, in a
// plugin or in a library) ends the process, and files already written stay
// as they are (every write is atomic). What install_crash_report() adds is
// what the user needs next:
//   - one line on stderr naming the signal and what was running ("cell
//     markerB-inception-vol-3d-s1 of suite paper-markers"), and how to go on;
//   - a backtrace (glibc's backtrace_symbols_fd: module, offset, address, for
//     `addr2line -f -C -e MODULE OFFSET`);
//   - the failed.json a CrashContext names, so that `octbench status` shows the
//     cell as failed with the signal and `--resume` / `submit --retry-failed`
//     run it again (it resumes from its last checkpoint).
// The signal is then raised again with its default action: the exit status
// still says which signal it was, and a core is written where enabled.
//
// Contract: the handler allocates nothing and calls only async-signal-safe
// functions (write, open, fsync, rename, the backtrace that was loaded at
// install). A handler installed before (a sanitizer's, a fuzzer's) is left in
// place. The handler runs on its own stack, so a stack overflow is reported too.
#pragma once
#include <string>

namespace octb {

/// Installs the handlers (idempotent). Call once, early, in the main thread.
void install_crash_report();

/// While one exists, a crash is reported as happening in `what`, followed by
/// the line `next` (how to go on), and `failed_json_head` + `signal N (NAME)`
/// + `failed_json_tail` is written atomically to `failed_json_path`. All of it
/// is built beforehand (the handler cannot allocate); head and tail must join
/// into valid JSON. Not nested: a second one replaces the first until it is
/// destroyed.
class CrashContext {
 public:
  CrashContext(const std::string& what, const std::string& next,
               const std::string& failed_json_path, const std::string& failed_json_head,
               const std::string& failed_json_tail);
  ~CrashContext();
  CrashContext(const CrashContext&) = delete;
  CrashContext& operator=(const CrashContext&) = delete;
};

/// The name of a fatal signal ("SIGSEGV"), "signal" for others.
const char* fatal_signal_name(int sig);

}  // namespace octb
