# rubi_client: C++ client library for rubid; rubictl: its command-line tool.
# tls_flags.cc: the --tls-* flags every client tool shares.
add_library(rubi_client STATIC rubi_client.cc tls_flags.cc)
target_include_directories(rubi_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_client PUBLIC rubi_proto gRPC::grpc++ CLI11::CLI11 absl::status
  absl::statusor absl::strings)

add_executable(rubictl rubictl.cc rubictl_faces.cc rubictl_aor_images.cc rubictl_analytics.cc rubictl_unknown.cc
  rubictl_tls.cc rubictl_admin.cc)
# rubi_faces brings OpenCV, which reads the image formats the daemon does not take encoded.
target_link_libraries(rubictl PRIVATE rubi_client rubi_credential rubi_tls rubi_models rubi_faces rubi_aor_learn CLI11::CLI11
  absl::strings absl::str_format absl::time nlohmann_json::nlohmann_json)
# The end-to-end tests and the demo need rubi-sim whenever they need rubictl.
add_dependencies(rubictl rubi-sim)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/CMakeLists.txt)
  add_subdirectory(dashboard)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/robot_sim/CMakeLists.txt)
  add_subdirectory(robot_sim)
endif()
