# Unit tests of the core (no server): tests/unit/<name>_test.cc, one binary each.
# Server tests (a real rubid on 127.0.0.1:0): tests/server/<name>_test.cc.
# Foreign-client tests (Python grpcio): tests/python/test_*.py.
include(GoogleTest)

set(RUBI_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH
    "Shared datasets and models (tests that need them skip when absent)")

# Every core library that exists (faces and AOR learning arrive as their own
# targets under models/).
set(RUBI_CORE_LIBS rubi_models)
foreach(lib rubi_faces rubi_aor_learn rubi_analytics)
  if(TARGET ${lib})
    list(APPEND RUBI_CORE_LIBS ${lib})
  endif()
endforeach()

# ---- test support library (tests/support) ----
# Harnesses that start real servers on 127.0.0.1 for tests: a private
# PostgreSQL 15 (postgres_server.h) and HAProxy with deploy/haproxy/haproxy.cfg
# (haproxy_server.h). GoogleTest-independent; link rubi_test_support from any
# test that needs them. harness_test (label `support`) tests the harnesses.
find_package(PkgConfig REQUIRED)
pkg_check_modules(RUBI_LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_library(rubi_test_support STATIC
  support/postgres_server.cc
  support/haproxy_server.cc
  support/process_util.cc)
target_include_directories(rubi_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_test_support PUBLIC PkgConfig::RUBI_LIBPQ
  absl::status absl::statusor absl::strings absl::str_format absl::time)
add_executable(harness_test support/harness_test.cc)
target_link_libraries(harness_test PRIVATE rubi_test_support gRPC::grpc++ GTest::gtest_main)
target_compile_definitions(harness_test PRIVATE RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(harness_test DISCOVERY_TIMEOUT 30 PROPERTIES LABELS support TIMEOUT 120)
# ---- end test support library ----
# The store suite's backends (support/store_backends.h): SQLite files and
# databases on the shared test PostgreSQL.
add_library(rubi_store_test_support STATIC support/store_backends.cc)
target_link_libraries(rubi_store_test_support PUBLIC rubi_test_support rubi_store)

file(GLOB RUBI_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cc)
foreach(src ${RUBI_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ${RUBI_CORE_LIBS} GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE RUBI_SHARED_DIR="${RUBI_SHARED_DIR}")
  if(name MATCHES "^loadgen_")  # the load generator's engine (loadtest/)
    target_link_libraries(${name} PRIVATE rubi_loadgen)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS unit)
endforeach()

file(GLOB RUBI_SERVER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cc)
foreach(src ${RUBI_SERVER_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rubi_server rubi_client rubi_store_test_support
    GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE RUBI_SHARED_DIR="${RUBI_SHARED_DIR}"
    RUBID_PATH="$<TARGET_FILE:rubid>" RUBICTL_PATH="$<TARGET_FILE:rubictl>"
    RUBI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(${name} rubid rubictl)
  if(name MATCHES "^loadgen_")
    target_link_libraries(${name} PRIVATE rubi_loadgen)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS server)
endforeach()

# Fuzz tests (tests/fuzz, label fuzz) and fault tests against real rubid
# processes (tests/fault, label fault); docs/testing.md.
# DAOR on libtorch (tests/daor, label daor): only when models/daor is built.
if(TARGET rubi_daor)
  add_subdirectory(daor)
endif()

add_subdirectory(fuzz)
add_subdirectory(fault)
add_subdirectory(deploy)

file(GLOB RUBI_PY_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/test_*.py)
foreach(src ${RUBI_PY_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME python.${name} COMMAND /usr/bin/python3 ${src})
  set_tests_properties(python.${name} PROPERTIES LABELS python TIMEOUT 120
    ENVIRONMENT "RUBID=$<TARGET_FILE:rubid>;RUBICTL=$<TARGET_FILE:rubictl>;RUBI_SIM=$<TARGET_FILE:rubi-sim>;RUBI_PROTO_DIR=${PROJECT_SOURCE_DIR}/proto")
endforeach()
# The Python client package (client/python; docs/python-client.md): pip-installs
# it into a temporary folder and starts four rubids and HAProxy.
set_tests_properties(python.test_client_package PROPERTIES TIMEOUT 300)

# Teacher dashboard in headless Chromium against a real rubid with scoped
# teacher credentials + the demo session in two classrooms
# (tests/browser/test_dashboard.py: sign in, see only your classroom, sign
# out); exits 77 = skipped when chromium or the face-api files are missing.
# The dashboard's attack test (tests/python/test_dashboard_security.py: no
# session, Host/Origin, CSRF, content types, cookies, HTTPS, --listen) is
# found by the python glob above; it also needs the dashboard binary.
if(TARGET rubi-dashboard AND TARGET rubi-robot-sim)
  add_test(NAME browser.dashboard COMMAND /usr/bin/python3
    ${CMAKE_CURRENT_SOURCE_DIR}/browser/test_dashboard.py)
  set_tests_properties(browser.dashboard PROPERTIES LABELS browser TIMEOUT 900
    SKIP_RETURN_CODE 77
    ENVIRONMENT "RUBID=$<TARGET_FILE:rubid>;RUBI_DASHBOARD=$<TARGET_FILE:rubi-dashboard>;RUBI_ROBOT_SIM=$<TARGET_FILE:rubi-robot-sim>;RUBI_REPO=${PROJECT_SOURCE_DIR}")
  # The teacher's workbench (tests/browser/test_workbench.py: enrol from
  # photos, name a cluster, a child's page, exports, delete everywhere);
  # RUBI_SCREENSHOT_DIR=docs/img keeps its screenshots (docs/dashboard.md).
  add_test(NAME browser.workbench COMMAND /usr/bin/python3
    ${CMAKE_CURRENT_SOURCE_DIR}/browser/test_workbench.py)
  set_tests_properties(browser.workbench PROPERTIES LABELS browser TIMEOUT 900
    SKIP_RETURN_CODE 77
    ENVIRONMENT "RUBID=$<TARGET_FILE:rubid>;RUBI_DASHBOARD=$<TARGET_FILE:rubi-dashboard>;RUBI_ROBOT_SIM=$<TARGET_FILE:rubi-robot-sim>;RUBI_REPO=${PROJECT_SOURCE_DIR}")
  set_tests_properties(python.test_dashboard_security PROPERTIES LABELS "python;dashboard"
    TIMEOUT 300 SKIP_RETURN_CODE 77
    ENVIRONMENT "RUBID=$<TARGET_FILE:rubid>;RUBICTL=$<TARGET_FILE:rubictl>;RUBI_DASHBOARD=$<TARGET_FILE:rubi-dashboard>")
endif()

# Deploy files (tests/deploy, label deploy; docs/operations.md): promtool
# check rules / check config / test rules on deploy/prometheus
# (deploy.alert_rules; exits 77 = skipped without promtool, Debian's
# `prometheus` package), and every rubi_ series the alert rules and the
# Grafana dashboards name is exported by a real rubid (deploy.metric_names).
add_test(NAME deploy.alert_rules COMMAND /usr/bin/python3
  ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_alert_rules.py)
set_tests_properties(deploy.alert_rules PROPERTIES LABELS deploy TIMEOUT 120
  SKIP_RETURN_CODE 77 ENVIRONMENT "RUBI_REPO=${PROJECT_SOURCE_DIR}")
add_test(NAME deploy.metric_names COMMAND /usr/bin/python3
  ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_metric_names.py)
set_tests_properties(deploy.metric_names PROPERTIES LABELS deploy TIMEOUT 120
  SKIP_RETURN_CODE 77 ENVIRONMENT "RUBID=$<TARGET_FILE:rubid>;RUBI_REPO=${PROJECT_SOURCE_DIR}")
