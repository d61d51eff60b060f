# libFuzzer targets for the loaders (configure with the `fuzz` preset: clang, RAYLAB_FUZZ=ON).
# Only the code they read is built, with AddressSanitizer and UBSan (any UB report aborts), so
# the fuzz build takes a minute, not the whole project's ten; scripts/fuzz.sh runs them.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "RAYLAB_FUZZ needs clang (libFuzzer): configure with the fuzz preset")
endif()

set(RAYLAB_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=all
                           -fno-omit-frame-pointer)
add_library(raylab_fuzz_loaders STATIC
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_errors.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_fields.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_sax.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_reader.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_objects.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene_json_writer.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/scene.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/validate.cpp
  ${PROJECT_SOURCE_DIR}/renderers/scene/obj_mesh.cpp
  ${PROJECT_SOURCE_DIR}/experiments/results_writer.cpp
  no_slurm.cpp)
target_include_directories(raylab_fuzz_loaders PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(raylab_fuzz_loaders PUBLIC ${RAYLAB_FUZZ_SANITIZERS}
                                           PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(raylab_fuzz_loaders PUBLIC -fsanitize=address,undefined)
target_link_libraries(raylab_fuzz_loaders PUBLIC nlohmann_json::nlohmann_json
                                          PRIVATE tinyobjloader::tinyobjloader)

foreach(name scene_json obj results)
  add_executable(${name}_fuzzer ${name}_fuzzer.cpp)
  target_compile_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
  target_link_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name}_fuzzer PRIVATE raylab_fuzz_loaders)
  target_compile_definitions(${name}_fuzzer PRIVATE RAYLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
