// RAYLAB_HD marks functions that both the host and the device call: one source for every variant.
// RAYLAB_FORCE_INLINE is RAYLAB_INLINE that the host compiler must also honour: for the few hot
// functions it otherwise calls out of line (each measured with callgrind:
// reports/baselines/spawn-cost-cpu-xeon-2core.md).
#pragma once

#if defined(__CUDACC__)
#define RAYLAB_HD __host__ __device__
#define RAYLAB_INLINE __forceinline__
#define RAYLAB_FORCE_INLINE __forceinline__
#else
#define RAYLAB_HD
#define RAYLAB_INLINE inline
#define RAYLAB_FORCE_INLINE inline __attribute__((always_inline))
#endif
