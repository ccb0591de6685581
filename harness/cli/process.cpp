#include "process.h"

#include <fmt/format.h>

#include <filesystem>

#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {

std::string self_exe() {
  std::error_code ec;
  auto p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("cannot find the octbench executable (/proc/self/exe)");
  return p.string();
}

std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                        "0123456789_-./=:,+@%") == std::string::npos)
    return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::vector<std::string> child_global_args(const GlobalOptions& g) {
  std::vector<std::string> args;
  for (const auto& p : g.plugins) args.insert(args.end(), {"--plugin", fs::absolute(p).string()});
  if (g.device != GlobalOptions{}.device) args.insert(args.end(), {"--device", g.device});
  if (g.log_every != GlobalOptions{}.log_every)  // the children's logs as often
    args.insert(args.end(), {"--log-every", fmt::format("{}", g.log_every)});
  return args;
}

}  // namespace octb
