// RAYLAB_HD marks functions that both the host and the device call: one source for every variant.
#pragma once

#if defined(__CUDACC__)
#define RAYLAB_HD __host__ __device__
#define RAYLAB_INLINE __forceinline__
#else
#define RAYLAB_HD
#define RAYLAB_INLINE inline
#endif
