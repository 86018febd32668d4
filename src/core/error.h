// pinnbake::Error: the one exception type the core throws; the CLI catches it, prints its message as
// one line on stderr and exits with its code. Warnings never throw: they go to a Diagnostics list
// and the bake goes on.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace pinnbake {

// Documented process exit codes (docs/cli.md "Exit codes"). Keep the numbers stable: scripts test them.
enum class Exit : int {
  ok = 0,
  usage = 1,      // bad command line, option value or config key
  bad_input = 2,  // malformed or unsupported glTF, unsafe URI, non-finite keys
  io = 3,         // a file could not be read or written
  strict = 4,     // --strict and a node fell back or missed a key by more than --key-tolerance
  internal = 5,   // a bug: an exception that is not a pinnbake::Error
};

class Error : public std::runtime_error {
 public:
  Error(Exit code, const std::string& message) : std::runtime_error(message), code_(code) {}
  Exit code() const { return code_; }

 private:
  Exit code_;
};

[[noreturn]] inline void fail(Exit code, const std::string& message) { throw Error(code, message); }

// Non-fatal findings that name the glTF object ("animations[0].channels[3]: ...").
struct Diagnostics {
  std::vector<std::string> warnings;
  void warn(std::string message) { warnings.push_back(std::move(message)); }
};

}  // namespace pinnbake
