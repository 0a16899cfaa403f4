# DAOR tests (models/daor, libtorch): built only when rubi_daor is (Torch
# found). They start real rubid processes, like tests/server.
# Torch's imported targets are local to the directory that found them.
find_package(Torch REQUIRED)
add_executable(daor_test daor_test.cc)
target_link_libraries(daor_test PRIVATE rubi_daor rubi_server rubi_client rubi_store_test_support
  GTest::gtest_main GTest::gmock)
target_compile_definitions(daor_test PRIVATE RUBI_SHARED_DIR="${RUBI_SHARED_DIR}"
  RUBID_PATH="$<TARGET_FILE:rubid>" RUBICTL_PATH="$<TARGET_FILE:rubictl>"
  RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(daor_test rubid)
# One CTest entry for the whole binary: the fixture trains once (about 15 s)
# instead of once per test case.
add_test(NAME daor_test COMMAND daor_test)
set_tests_properties(daor_test PROPERTIES LABELS "unit;daor" TIMEOUT 300)
