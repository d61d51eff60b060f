# GoogleTest through CTest. Labels: unit (pure functions), cpu (renders on the host),
# gpu (needs a CUDA device; skips with the reason when there is none).
include(GoogleTest)

function(raylab_add_test_dir dir label)
  file(GLOB sources CONFIGURE_DEPENDS ${dir}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  set(target raylab_tests_${dir})
  add_executable(${target} ${sources} ${ARGN})
  target_link_libraries(${target} PRIVATE raylab_renderers raylab_profiling
                                          raylab_experiments GTest::gtest_main raylab_warnings)
  target_compile_definitions(${target} PRIVATE RAYLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                              RAYLAB_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${target} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

raylab_add_test_dir(unit unit)
raylab_add_test_dir(cpu cpu)
if(RAYLAB_HAVE_CUDA)
  raylab_add_test_dir(gpu gpu)
endif()

# Python tests (reports, the bench package, the validation scripts, CLI end to end) run through
# pytest from scripts/test.sh.

if(RAYLAB_HAVE_CUDA)
  # cuda-fixed and later variants: no fp64 in the compiler's output; cuda-baseline: its leaks.
  add_test(NAME cuda_fp64_check
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-no-fp64.sh ${CMAKE_CUDA_COMPILER})
  set_tests_properties(cuda_fp64_check PROPERTIES LABELS unit)
endif()
