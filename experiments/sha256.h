// SHA-256 of a spec's text, so a results file says exactly which spec produced it (no crypto
// library is among the project's dependencies, and this is all we need of one).
#pragma once

#include <string>

namespace raylab {

// Lower-case hex digest.
std::string sha256_hex(const std::string& data);

}  // namespace raylab
