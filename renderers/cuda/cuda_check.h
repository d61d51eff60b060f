// Every CUDA call and launch is checked: a failure becomes a CudaError naming the call, the
// file and line, and the runtime's message. Host code only.
#pragma once

#include <cuda_runtime.h>

#include <stdexcept>
#include <string>

namespace raylab {

class CudaError : public std::runtime_error {
 public:
  CudaError(cudaError_t code, const std::string& what) : std::runtime_error(what), code_(code) {}
  cudaError_t code() const { return code_; }

 private:
  cudaError_t code_;
};

[[noreturn]] void throw_cuda_error(cudaError_t code, const char* call, const char* file, int line);

inline void check_cuda(cudaError_t code, const char* call, const char* file, int line) {
  if (code != cudaSuccess) throw_cuda_error(code, call, file, line);
}

}  // namespace raylab

#define RAYLAB_CUDA_CHECK(call) ::raylab::check_cuda((call), #call, __FILE__, __LINE__)
// After a <<<...>>> launch: launch errors now, execution errors at the next synchronisation.
#define RAYLAB_CUDA_CHECK_LAUNCH(name) \
  ::raylab::check_cuda(cudaGetLastError(), "launch of " name, __FILE__, __LINE__)
