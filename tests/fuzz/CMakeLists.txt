# Fuzz tests: tests/fuzz/<name>_fuzz_test.cc, one gtest binary each, label
# `fuzz`. Bounded, seeded iterations (RUBI_FUZZ_SEED / RUBI_FUZZ_ITERS, see
# fuzz_util.h and docs/testing.md); the whole label runs in well under a
# minute with `ctest -j2 -L fuzz`.
find_package(ZLIB REQUIRED)

file(GLOB RUBI_FUZZ_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz_test.cc)
foreach(src ${RUBI_FUZZ_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rubi_server ZLIB::ZLIB GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS fuzz TIMEOUT 120)
endforeach()

# limits_walk_test: every field of every request in proto/, oversized, by
# descriptor (server/limits.h); label fuzz like the rest.
add_executable(limits_walk_test limits_walk_test.cc)
target_link_libraries(limits_walk_test PRIVATE rubi_server GTest::gtest_main)
target_compile_definitions(limits_walk_test PRIVATE RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(limits_walk_test DISCOVERY_TIMEOUT 30 PROPERTIES LABELS fuzz TIMEOUT 300)

# libFuzzer entry points (LLVMFuzzerTestOneInput) for open-ended runs on a
# machine with clang: cmake -DCMAKE_CXX_COMPILER=clang++ -DRUBI_LIBFUZZER=ON.
# Not built by default and not part of CI (no clang there).
option(RUBI_LIBFUZZER "Build libFuzzer targets from tests/fuzz/libfuzzer (needs clang)" OFF)
if(RUBI_LIBFUZZER)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "RUBI_LIBFUZZER=ON needs clang (-fsanitize=fuzzer)")
  endif()
  file(GLOB RUBI_LIBFUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libfuzzer/*.cc)
  foreach(src ${RUBI_LIBFUZZERS})
    get_filename_component(name ${src} NAME_WE)
    add_executable(libfuzzer_${name} ${src})
    target_compile_options(libfuzzer_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(libfuzzer_${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(libfuzzer_${name} PRIVATE rubi_server)
  endforeach()
endif()
