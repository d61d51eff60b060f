// Runs one of raylab's Python scripts (reports/*.py, or another under the source tree, such as
// the package experiments/bench/) with the project's .venv python when it exists
// (scripts/install-deps.sh), else Debian's /usr/bin/python3, arguments passed as argv entries
// (no shell in between), and returns its exit status.
#pragma once

#include <string>
#include <vector>

namespace raylab::cli {

// `script` is a path relative to the source tree: a file, or a package's folder (Python runs
// its __main__.py).
int run_python_script(const std::string& script, const std::vector<std::string>& args);

// A script of reports/: run_python_script("reports/" + script, args).
int run_report_script(const std::string& script, const std::vector<std::string>& args);

}  // namespace raylab::cli
