cmake_minimum_required(VERSION 3.25)
project(raylab VERSION 0.1.0 LANGUAGES CXX)

# CUDA is optional: the CPU variants, the scene model, experiments and reports build without it.
option(RAYLAB_ENABLE_CUDA "Build the CUDA variants when nvcc is found" ON)
option(RAYLAB_SANITIZE "AddressSanitizer + UndefinedBehaviorSanitizer on the CPU code" OFF)
set(RAYLAB_CUDA_ARCHITECTURES "90" CACHE STRING "CUDA architectures to build for (H100/H200 = 90)")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# The loaders' libFuzzer targets alone (the fuzz preset, scripts/fuzz.sh): none of the rest.
option(RAYLAB_FUZZ "Build only the libFuzzer targets of the loaders (clang; tests/fuzz)" OFF)
if(RAYLAB_FUZZ)
  find_package(nlohmann_json 3.10 CONFIG REQUIRED)
  find_package(tinyobjloader CONFIG REQUIRED)
  add_subdirectory(tests/fuzz)
  return()
endif()

set(RAYLAB_HAVE_CUDA OFF)
if(RAYLAB_ENABLE_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    set(CMAKE_CUDA_ARCHITECTURES ${RAYLAB_CUDA_ARCHITECTURES})
    enable_language(CUDA)
    set(CMAKE_CUDA_STANDARD 17)
    set(CMAKE_CUDA_STANDARD_REQUIRED ON)
    find_package(CUDAToolkit REQUIRED)
    set(RAYLAB_HAVE_CUDA ON)
    message(STATUS "raylab: CUDA ${CMAKE_CUDA_COMPILER_VERSION} found, building CUDA variants for sm_${RAYLAB_CUDA_ARCHITECTURES}")
  else()
    message(STATUS "raylab: no nvcc found, building without the CUDA variants")
  endif()
else()
  message(STATUS "raylab: CUDA disabled (RAYLAB_ENABLE_CUDA=OFF)")
endif()

find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3.10 CONFIG REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
find_package(PNG REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(GTest REQUIRED)
find_package(embree 3 CONFIG QUIET)
set(RAYLAB_HAVE_EMBREE ${embree_FOUND})
if(RAYLAB_HAVE_EMBREE)
  message(STATUS "raylab: Embree ${embree_VERSION} found, building cpu-embree")
else()
  message(STATUS "raylab: no Embree 3 found (libembree-dev), building without cpu-embree")
endif()
find_path(STB_INCLUDE_DIR stb/stb_image_write.h REQUIRED)

# NVTX3 is header-only; take it from the toolkit when there is one, so CPU-only builds still
# annotate when the headers exist.
set(RAYLAB_HAVE_NVTX OFF)
if(NOT TARGET CUDA::nvtx3)
  find_package(CUDAToolkit QUIET)
endif()
if(TARGET CUDA::nvtx3)
  set(RAYLAB_HAVE_NVTX ON)
endif()
set(RAYLAB_HAVE_CUPTI OFF)
if(RAYLAB_HAVE_CUDA AND TARGET CUDA::cupti)
  set(RAYLAB_HAVE_CUPTI ON)
endif()

# Warnings on our code only: every target of ours links raylab_warnings, and third-party headers
# come in as system headers (the distribution's, imported targets', the CUDA toolkit's, STB's),
# where the compilers do not warn. RAYLAB_WERROR (on in the ci preset) makes a warning in our code
# an error, in C++ and in .cu files (the host compiler's and nvcc's own), so that CI fails on a
# new one; it stays off elsewhere, so that another machine's newer compiler (the device's) with
# warnings of its own still builds.
option(RAYLAB_WERROR "Warnings in raylab's own code are errors (the ci preset turns it on)" OFF)
add_library(raylab_warnings INTERFACE)
target_compile_options(raylab_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wno-missing-field-initializers>
  $<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-Wall,-Wextra --expt-relaxed-constexpr>)
if(RAYLAB_WERROR)
  target_compile_options(raylab_warnings INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-Werror>
                         $<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-Werror -Werror=all-warnings>)
endif()
# Line tables in every CUDA object, in every build type: raylab profile --source maps PCs to
# file:line through them, and -lineinfo leaves the SASS unchanged (unlike -G).
add_compile_options($<$<COMPILE_LANGUAGE:CUDA>:-lineinfo>)
# No contraction of a * b + c into one fused multiply-add in host code, whatever -march a build
# is given: the spawning rules and the watertight triangle test depend on each product being
# rounded on its own (mul_rn in renderers/core/precision.h, docs/model.md). With -mfma
# (-march=native on any recent x86) GCC contracts by default, and the light-on-surface and
# grazing-ground hard cases failed on every CPU variant and the reference. The default
# -march=x86-64 has no FMA to contract into, so its code is the same with or without this.
# nvcc's device code keeps --fmad=true: its decisions use mul_rn.
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=off>
                    $<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-ffp-contract=off>)
if(RAYLAB_SANITIZE)
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-fsanitize=address,undefined>
                      $<$<COMPILE_LANGUAGE:CXX>:-fno-omit-frame-pointer>)
  add_link_options(-fsanitize=address,undefined)
endif()

# The commit recorded in every results file. RAYLAB_GIT_COMMIT in the environment overrides it,
# for a copy of the tree whose .git is not the source's (the device machine's copy).
if(DEFINED ENV{RAYLAB_GIT_COMMIT})
  set(RAYLAB_GIT_COMMIT "$ENV{RAYLAB_GIT_COMMIT}")
else()
  execute_process(COMMAND git rev-parse --short=12 HEAD WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
                  OUTPUT_VARIABLE RAYLAB_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
endif()
if(NOT RAYLAB_GIT_COMMIT)
  set(RAYLAB_GIT_COMMIT "unknown")
endif()

include(CTest)
add_subdirectory(renderers)
add_subdirectory(profiling)
add_subdirectory(experiments)
add_subdirectory(cli)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
