# libFuzzer targets, built with clang (IRVOL_FUZZ=ON; scripts/fuzz.sh builds them into build-fuzz/). The
# libraries are compiled with -fsanitize=fuzzer-no-link,address,undefined (the top-level CMakeLists.txt); the
# targets link libFuzzer's main with -fsanitize=fuzzer.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "IRVOL_FUZZ needs clang (CC=clang-14 CXX=clang++-14), not ${CMAKE_CXX_COMPILER_ID}")
endif()

# The glTF/GLB loader, irvol's range checks, the grid fit, the CPU voxelizer, interior fill, light placement.
add_executable(fuzz_gltf fuzz_gltf.cpp)
target_link_libraries(fuzz_gltf PRIVATE irvol_core irvol_warnings)
target_link_options(fuzz_gltf PRIVATE -fsanitize=fuzzer)

# The command line's option values (the simulation and device options, irvol_cli_options).
add_executable(fuzz_options fuzz_options.cpp)
target_link_libraries(fuzz_options PRIVATE irvol_cli_options irvol_warnings)
target_link_options(fuzz_options PRIVATE -fsanitize=fuzzer)
