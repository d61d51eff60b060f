#include "renderers/cuda/cuda_check.h"

namespace raylab {

void throw_cuda_error(cudaError_t code, const char* call, const char* file, int line) {
  std::string where = std::string(file);
  auto slash = where.rfind("renderers/");
  if (slash != std::string::npos) where = where.substr(slash);
  throw CudaError(code, std::string(call) + " failed at " + where + ":" + std::to_string(line) +
                            ": " + cudaGetErrorName(code) + " (" + cudaGetErrorString(code) + ")");
}

}  // namespace raylab
