#include "gltf/validate.h"

#include "core/error.h"

namespace pinnbake::gltf {

std::vector<Finding> validate(const Asset&) { return {}; }

std::string format(const Asset& asset, const Finding& f) { return asset.path + ": " + f.object + ": " + f.reason; }

void require_valid(const Asset& asset) {
  const auto findings = validate(asset);
  if (findings.empty()) return;
  std::string msg = format(asset, findings.front());
  if (findings.size() > 1) msg += " (and " + std::to_string(findings.size() - 1) + " more)";
  fail(Exit::bad_input, msg);
}

}  // namespace pinnbake::gltf
