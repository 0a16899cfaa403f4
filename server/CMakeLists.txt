# rubi_credential: token hashing and generation, shared with rubictl (no gRPC).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(rubi_credential STATIC credential.cc caller.cc)
target_include_directories(rubi_credential PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_credential PUBLIC OpenSSL::Crypto absl::status absl::statusor
  absl::str_format absl::strings)

# rubi_tls: certificates for rubid's TLS (making them for rubictl and tests,
# checking rubid's files at startup); OpenSSL, no gRPC.
add_library(rubi_tls STATIC tls_certs.cc tls_files.cc)
target_include_directories(rubi_tls PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_tls PUBLIC OpenSSL::Crypto absl::status absl::statusor
  absl::strings absl::str_format absl::time)

add_subdirectory(store)

# rubi_server: everything rubid is made of except main(), so tests can run the
# service in-process. rubid: the daemon.
add_library(rubi_server STATIC
  auth.cc
  config.cc
  episode_store.cc
  handlers.cc
  metrics.cc
  model_registry.cc
  active_recognition_service.cc
  episode_stream.cc
  face_engine.cc
  face_engine_unknown.cc
  image_decode.cc
  perception_service.cc
  perception_stream.cc
  rubid_server.cc
  proto_time.cc
  request_limits.cc
  classroom_engine.cc
  classroom_service.cc
  analytics_engine.cc
  analytics_service.cc
  lifecycle_engine.cc
  admin_service.cc)
target_include_directories(rubi_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_server PUBLIC
  rubi_proto
  rubi_models
  rubi_aor_learn
  rubi_faces
  rubi_analytics
  rubi_store
  rubi_credential
  rubi_tls
  gRPC::grpc++
  gRPC::grpc++_reflection
  prometheus-cpp::core
  prometheus-cpp::pull
  spdlog::spdlog
  yaml-cpp
  nlohmann_json::nlohmann_json
  CLI11::CLI11
  absl::flat_hash_map absl::synchronization absl::time absl::status absl::statusor
  absl::strings absl::str_format
  Threads::Threads)

add_executable(rubid main.cc)
target_link_libraries(rubid PRIVATE rubi_server)
