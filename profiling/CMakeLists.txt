# NVTX helpers, timers, the CUPTI collector and the metric catalog.
file(GLOB RAYLAB_PROFILING_SOURCES CONFIGURE_DEPENDS *.cpp)
if(RAYLAB_HAVE_CUDA)
  file(GLOB RAYLAB_PROFILING_CUDA_SOURCES CONFIGURE_DEPENDS *.cu)
  list(APPEND RAYLAB_PROFILING_SOURCES ${RAYLAB_PROFILING_CUDA_SOURCES})
endif()
add_library(raylab_profiling STATIC ${RAYLAB_PROFILING_SOURCES})
target_include_directories(raylab_profiling PUBLIC ${PROJECT_SOURCE_DIR})
# Source profiles record line paths relative to the checkout they were built from.
set_source_files_properties(source_collector.cpp PROPERTIES
                            COMPILE_DEFINITIONS RAYLAB_SOURCE_ROOT="${PROJECT_SOURCE_DIR}")
target_link_libraries(raylab_profiling PUBLIC raylab_renderers nlohmann_json::nlohmann_json
                                       PRIVATE raylab_warnings ${CMAKE_DL_LIBS})
if(RAYLAB_HAVE_CUDA)
  target_link_libraries(raylab_profiling PUBLIC CUDA::cudart_static)
endif()
# Where the toolkit's cuobjdump is, for the SASS listing's fp64 counters (sass_listing.cpp).
if(CUDAToolkit_BIN_DIR)
  set_property(SOURCE sass_listing.cpp APPEND PROPERTY
               COMPILE_DEFINITIONS RAYLAB_CUDA_BIN_DIR="${CUDAToolkit_BIN_DIR}")
endif()
if(RAYLAB_HAVE_CUPTI)
  # CUPTI is loaded with dlopen (profiling/cupti_api.cpp), not linked: a binary that finds no
  # libcupti at run time still starts and says "CUPTI missing" instead of failing to load.
  # The toolkit's library is tried first, by the path found here.
  get_target_property(RAYLAB_CUPTI_LIBRARY CUDA::cupti IMPORTED_LOCATION)
  target_include_directories(raylab_profiling PRIVATE
                             $<TARGET_PROPERTY:CUDA::cupti,INTERFACE_INCLUDE_DIRECTORIES>)
  target_compile_definitions(raylab_profiling PUBLIC RAYLAB_HAVE_CUPTI=1)
  if(RAYLAB_CUPTI_LIBRARY)
    target_compile_definitions(raylab_profiling PRIVATE
                               RAYLAB_CUPTI_LIBRARY_PATH="${RAYLAB_CUPTI_LIBRARY}")
  endif()
endif()

# A tiny NVTX injection library for tests: NVTX loads it through NVTX_INJECTION64_PATH and it
# records every push/pop/mark, so a test can prove the ranges are emitted without a GPU.
if(BUILD_TESTING AND RAYLAB_HAVE_NVTX)
  add_library(raylab_nvtx_recorder SHARED testing/nvtx_recorder.cpp)
  target_link_libraries(raylab_nvtx_recorder PRIVATE CUDA::nvtx3 raylab_warnings)
  set_target_properties(raylab_nvtx_recorder PROPERTIES
                        LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                        CXX_VISIBILITY_PRESET hidden)
  # The unit tests look for it here; built with `all`, so `ctest` after a build finds it.
  target_compile_definitions(raylab_profiling PUBLIC
      RAYLAB_NVTX_RECORDER_PATH="$<TARGET_FILE:raylab_nvtx_recorder>")
endif()
