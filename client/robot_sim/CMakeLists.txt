# rubi-robot-sim: replays classroom session scripts (activities + frames)
# against rubid, and writes the demo session and the scripted Yale study.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)

add_library(rubi_robot_sim STATIC session_script.cc study.cc)
target_include_directories(rubi_robot_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_robot_sim PUBLIC yaml-cpp nlohmann_json::nlohmann_json
  absl::status absl::statusor absl::strings absl::str_format)

add_executable(rubi-robot-sim robot_sim_main.cc)
target_include_directories(rubi-robot-sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(rubi-robot-sim PRIVATE rubi_robot_sim rubi_client rubi_proto gRPC::grpc++ CLI11::CLI11
  absl::time ${OpenCV_LIBS})
