# rubi-dashboard: the teacher's web page (cpp-httplib) over rubid's Analytics,
# Classroom and People services. Debian's libcpp-httplib-dev ships a compiled
# library and a pkg-config file (no CMake package); its header must see the
# same feature macros the library was built with, which the .pc file carries
# (CPPHTTPLIB_OPENSSL_SUPPORT among them: httplib::SSLServer serves HTTPS).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(OpenSSL REQUIRED COMPONENTS SSL Crypto)

# The web app (web/*.html, *.js, *.css) is embedded at build time: the files
# stay ordinary files in the repository and a change to one rebuilds the page.
file(GLOB RUBI_DASHBOARD_WEB CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*)
set(RUBI_DASHBOARD_WEB_CC ${CMAKE_CURRENT_BINARY_DIR}/dashboard_web_files.cc)
add_custom_command(OUTPUT ${RUBI_DASHBOARD_WEB_CC}
  COMMAND ${CMAKE_COMMAND} -DOUT=${RUBI_DASHBOARD_WEB_CC} "-DFILES=${RUBI_DASHBOARD_WEB}"
    -DBASE=${CMAKE_CURRENT_SOURCE_DIR}/web -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  DEPENDS ${RUBI_DASHBOARD_WEB} ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  COMMENT "Embedding the dashboard's web files"
  VERBATIM)

add_library(rubi_dashboard STATIC dashboard_api.cc dashboard_page.cc ${RUBI_DASHBOARD_WEB_CC}
  dashboard_session.cc
  dashboard_users.cc
  dashboard_guard.cc)
target_include_directories(rubi_dashboard PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_dashboard PUBLIC rubi_proto gRPC::grpc++ nlohmann_json::nlohmann_json
  absl::strings absl::time absl::status absl::statusor OpenSSL::Crypto)

add_executable(rubi-dashboard dashboard_main.cc)
target_compile_definitions(rubi-dashboard PRIVATE CPPHTTPLIB_OPENSSL_SUPPORT)
target_link_libraries(rubi-dashboard PRIVATE rubi_dashboard rubi_client PkgConfig::HTTPLIB
  CLI11::CLI11 OpenSSL::SSL OpenSSL::Crypto)
