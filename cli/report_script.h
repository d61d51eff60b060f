// Runs one of raylab's Python scripts (reports/*.py) with the project's .venv python when it
// exists (scripts/install-deps.sh), else Debian's /usr/bin/python3, arguments
// passed as argv entries (no shell in between), and returns its exit status.
#pragma once

#include <string>
#include <vector>

namespace raylab::cli {

int run_report_script(const std::string& script, const std::vector<std::string>& args);

}  // namespace raylab::cli
