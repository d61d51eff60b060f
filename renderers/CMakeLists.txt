# Host code of every variant and the scene model. Files are picked up per folder; a new variant
# adds one line to renderers/registry.cpp.
file(GLOB RAYLAB_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp)
file(GLOB RAYLAB_SCENE_SOURCES CONFIGURE_DEPENDS scene/*.cpp)
file(GLOB RAYLAB_CPU_SOURCES CONFIGURE_DEPENDS cpu/*.cpp)
if(NOT RAYLAB_HAVE_EMBREE)
  # cpu-embree (cpu_embree.cpp, embree_accel.cpp) needs Embree.
  list(FILTER RAYLAB_CPU_SOURCES EXCLUDE REGEX "embree[^/]*\\.cpp$")
endif()

add_library(raylab_renderers STATIC registry.cpp builtin_variants.cpp ${RAYLAB_CORE_SOURCES} ${RAYLAB_SCENE_SOURCES}
                                    ${RAYLAB_CPU_SOURCES})
target_include_directories(raylab_renderers PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(raylab_renderers SYSTEM PUBLIC ${STB_INCLUDE_DIR})
target_link_libraries(raylab_renderers
  PUBLIC nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX
  PRIVATE raylab_warnings tinyobjloader::tinyobjloader PNG::PNG)
# bvh_build.cpp passes 32-byte aligned nodes by value, and GCC notes at every build that the ABI
# of such parameters changed in GCC 4.6 (-Wpsabi): nothing raylab links was built by an older GCC.
set_source_files_properties(scene/bvh_build.cpp PROPERTIES COMPILE_OPTIONS
                            $<$<CXX_COMPILER_ID:GNU>:-Wno-psabi>)
if(RAYLAB_HAVE_NVTX)
  target_link_libraries(raylab_renderers PUBLIC CUDA::nvtx3)
  target_compile_definitions(raylab_renderers PUBLIC RAYLAB_HAVE_NVTX=1)
endif()
if(RAYLAB_HAVE_EMBREE)
  # PUBLIC: renderers/cpu/embree_accel.h, which tests include, includes Embree's header.
  target_link_libraries(raylab_renderers PUBLIC embree)
  target_compile_definitions(raylab_renderers PUBLIC RAYLAB_HAVE_EMBREE=1)
endif()

if(RAYLAB_HAVE_CUDA)
  file(GLOB RAYLAB_CUDA_SOURCES CONFIGURE_DEPENDS cuda/*.cu cuda/*.cpp)
  add_library(raylab_cuda STATIC ${RAYLAB_CUDA_SOURCES})
  target_include_directories(raylab_cuda PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(raylab_cuda PUBLIC raylab_renderers CUDA::cudart_static PRIVATE raylab_warnings)
  # registry.cpp calls the CUDA variants' register functions.
  target_link_libraries(raylab_renderers PUBLIC raylab_cuda)
  set_target_properties(raylab_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
  target_compile_definitions(raylab_renderers PUBLIC RAYLAB_HAVE_CUDA=1)
endif()

