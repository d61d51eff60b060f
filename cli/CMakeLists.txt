file(GLOB RAYLAB_CLI_SOURCES CONFIGURE_DEPENDS *.cpp)
add_executable(raylab ${RAYLAB_CLI_SOURCES})
target_link_libraries(raylab PRIVATE raylab_renderers raylab_profiling
                                     raylab_experiments CLI11::CLI11 raylab_warnings)
target_compile_definitions(raylab PRIVATE RAYLAB_VERSION="${PROJECT_VERSION}")
if(RAYLAB_HAVE_CUDA)
  target_link_libraries(raylab PRIVATE CUDA::cudart_static)
endif()
set_target_properties(raylab PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
