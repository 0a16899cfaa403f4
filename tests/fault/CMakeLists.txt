# Fault tests: tests/fault/<name>_fault_test.cc, real rubid child processes on
# 127.0.0.1:0 killed, starved or fed broken files (docs/testing.md); label
# `fault`. They reuse tests/server/rubid_test_util.h (RubidProcess).
file(GLOB RUBI_FAULT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fault_test.cc)
foreach(src ${RUBI_FAULT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rubi_server rubi_client rubi_store_test_support
    GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE RUBI_SHARED_DIR="${RUBI_SHARED_DIR}"
    RUBID_PATH="$<TARGET_FILE:rubid>" RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(${name} rubid rubi-robot-sim)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS fault TIMEOUT 180)
endforeach()
