#include "octbench/preemption.h"

#include <pthread.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <mutex>
#include <thread>

namespace octb {
namespace {

std::atomic<int> g_signal{0};
std::atomic<bool> g_armed{false};

sigset_t preemption_signals() {
  sigset_t s;
  sigemptyset(&s);
  sigaddset(&s, SIGTERM);
  sigaddset(&s, SIGUSR1);
  return s;
}

void note_signal(int sig) {
  if (g_signal.exchange(sig) != 0) return;  // SLURM may signal every process of the job
  static const char msg[] = "octbench: stop requested, checkpointing at the next step\n";
  (void)!::write(STDERR_FILENO, msg, sizeof msg - 1);
}

// For a thread that was running before the watcher blocked the signals (in a
// program whose main() did not start it): the flag, as the watcher sets it.
extern "C" void on_preemption_signal(int sig) { note_signal(sig); }

// The one thread that takes SIGTERM and SIGUSR1. Every other thread blocks them,
// so no signal interrupts a training step: interrupted steps corrupted the heap
// in 3 of 42 tries (LibTorch 1.13 with oneDNN; scripts/signal-stress.sh, README).
[[noreturn]] void watch() {
  const sigset_t set = preemption_signals();
  for (;;) {
    int sig = 0;
    if (::sigwait(&set, &sig) != 0) continue;
    if (g_armed.load()) {
      note_signal(sig);
      continue;
    }
    // a command that does not checkpoint: the signal's default action, which ends
    // the process by that signal (128 + N), as if nothing had blocked it
    struct sigaction dfl {};
    dfl.sa_handler = SIG_DFL;
    sigemptyset(&dfl.sa_mask);
    ::sigaction(sig, &dfl, nullptr);
    sigset_t one;
    sigemptyset(&one);
    sigaddset(&one, sig);
    ::pthread_sigmask(SIG_UNBLOCK, &one, nullptr);
    ::raise(sig);
  }
}

}  // namespace

void start_signal_watcher() {
  static std::once_flag once;
  std::call_once(once, [] {
    const sigset_t set = preemption_signals();
    // blocked here, and so in every thread this one starts from now on
    ::pthread_sigmask(SIG_BLOCK, &set, nullptr);
    std::thread(watch).detach();
  });
}

void install_preemption_handlers() {
  start_signal_watcher();
  struct sigaction sa {};
  sa.sa_handler = on_preemption_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGUSR1, &sa, nullptr);
  g_armed.store(true);
}

void reset_preemption_signals_in_child() {
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  sigemptyset(&dfl.sa_mask);
  ::sigaction(SIGTERM, &dfl, nullptr);
  ::sigaction(SIGUSR1, &dfl, nullptr);
  const sigset_t set = preemption_signals();
  ::pthread_sigmask(SIG_UNBLOCK, &set, nullptr);
}

bool preemption_requested() { return g_signal.load(std::memory_order_relaxed) != 0; }

int preemption_signal() { return g_signal.load(std::memory_order_relaxed); }

void request_preemption_for_test(bool on) { g_signal.store(on ? SIGUSR1 : 0); }

}  // namespace octb
