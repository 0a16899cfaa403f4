# rubi-bench-aor: rubid's Observe against a bare gRPC echo floor, in one run.
set(BENCH_PROTO_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${BENCH_PROTO_GEN}/proto)
set(bench_out ${BENCH_PROTO_GEN}/proto/bench_echo)
add_custom_command(
  OUTPUT ${bench_out}.pb.cc ${bench_out}.pb.h ${bench_out}.grpc.pb.cc ${bench_out}.grpc.pb.h
  COMMAND protobuf::protoc
    -I ${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out ${BENCH_PROTO_GEN}
    --grpc_out ${BENCH_PROTO_GEN}
    --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
    ${CMAKE_CURRENT_SOURCE_DIR}/proto/bench_echo.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/proto/bench_echo.proto protobuf::protoc
    gRPC::grpc_cpp_plugin
  COMMENT "protoc bench_echo.proto"
  VERBATIM)

add_library(rubi_bench_proto STATIC ${bench_out}.pb.cc ${bench_out}.grpc.pb.cc)
target_link_libraries(rubi_bench_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(rubi_bench_proto SYSTEM PUBLIC ${BENCH_PROTO_GEN})
target_compile_options(rubi_bench_proto PRIVATE -w)

add_executable(rubi-bench-aor bench_aor.cc echo_floor.cc)
target_include_directories(rubi-bench-aor PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi-bench-aor PRIVATE rubi_bench_proto rubi_proto rubi_models
  CLI11::CLI11 absl::strings absl::str_format Threads::Threads)
# The bench execs rubid from next to itself by default.
add_dependencies(rubi-bench-aor rubid)

# rubi-bench-faces: face-api in Node vs the in-process pipeline vs rubid over gRPC, in one run.
add_executable(rubi-bench-faces bench_faces.cc bench_faces_sides.cc)
target_include_directories(rubi-bench-faces PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi-bench-faces PRIVATE rubi_client rubi_faces rubi_models CLI11::CLI11
  nlohmann_json::nlohmann_json absl::strings absl::str_format Threads::Threads)
# The bench execs rubid from ../server next to itself by default.
add_dependencies(rubi-bench-faces rubid)

# rubi-bench-analytics: GetRubiGram over 1,000,000 sightings via a real rubid, and durable ingest.
# --backend postgres starts a private PostgreSQL with the tests' harness
# (tests/support/store_backends.h).
add_executable(rubi-bench-analytics bench_analytics.cc)
target_include_directories(rubi-bench-analytics PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi-bench-analytics PRIVATE rubi_server rubi_models rubi_proto
  rubi_store_test_support CLI11::CLI11 absl::strings Threads::Threads)
# The bench execs rubid from ../server next to itself by default.
add_dependencies(rubi-bench-analytics rubid)

# rubi-loadgen: a classroom's mixed traffic against a running rubid (docs/loadtest.md). The
# engine is a library so that tests/server/loadgen_test.cc and tests/unit/loadgen_*_test.cc
# can drive it.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(rubi_loadgen STATIC loadgen.cc loadgen_engine.cc loadgen_run.cc loadgen_frames.cc
  loadgen_histogram.cc loadgen_report.cc loadgen_schedule.cc)
target_include_directories(rubi_loadgen PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(rubi_loadgen SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(rubi_loadgen PUBLIC rubi_client rubi_proto nlohmann_json::nlohmann_json
  absl::status absl::statusor absl::strings absl::str_format absl::time Threads::Threads
  PRIVATE yaml-cpp ${OpenCV_LIBS})
add_executable(rubi-loadgen loadgen_main.cc)
target_link_libraries(rubi-loadgen PRIVATE rubi_loadgen CLI11::CLI11)

# rubi-bench-fairness: a small-frame client's p99 alone vs while another client floods big frames
# (loadtest/fairness.h, shared with tests/server/frame_scheduling_test.cc).
add_executable(rubi-bench-fairness bench_fairness.cc)
target_include_directories(rubi-bench-fairness PRIVATE ${PROJECT_SOURCE_DIR})
target_include_directories(rubi-bench-fairness SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(rubi-bench-fairness PRIVATE rubi_proto gRPC::grpc++ CLI11::CLI11
  ${OpenCV_LIBS} Threads::Threads)
