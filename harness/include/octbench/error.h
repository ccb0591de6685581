// Error types used across octbench. Every message names what was wrong and,
// where it can, the file/field and the fix.
#pragma once
#include <stdexcept>
#include <string>

namespace octb {

/// Any error octbench reports to the user. what() is a complete one-line message.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

/// Bad user input (a file, a flag, a config value).
class InputError : public Error {
 public:
  using Error::Error;
};

}  // namespace octb
