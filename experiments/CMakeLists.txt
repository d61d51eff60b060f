# Spec parsing, sweep expansion, the runner and the results writer.
file(GLOB RAYLAB_EXPERIMENT_SOURCES CONFIGURE_DEPENDS *.cpp)
add_library(raylab_experiments STATIC ${RAYLAB_EXPERIMENT_SOURCES})
target_include_directories(raylab_experiments PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(raylab_experiments PUBLIC raylab_renderers raylab_profiling
                                         nlohmann_json::nlohmann_json PRIVATE raylab_warnings)
target_compile_definitions(raylab_experiments PRIVATE
  RAYLAB_VERSION="${PROJECT_VERSION}"
  RAYLAB_GIT_COMMIT="${RAYLAB_GIT_COMMIT}"
  RAYLAB_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  RAYLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RAYLAB_CUDA_ARCHS="${RAYLAB_CUDA_ARCHITECTURES}"
  RAYLAB_CXX_FLAGS="${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${CMAKE_BUILD_TYPE}}")
