# rubi_faces: native OpenCV-dnn implementations of the @vladmandic/face-api nets (no gRPC).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs objdetect dnn)
# XNNPACK (Debian libxnnpack-dev + libpthreadpool-dev) ships no CMake or pkg-config files.
find_path(XNNPACK_INCLUDE_DIR xnnpack.h REQUIRED)
find_library(XNNPACK_LIBRARY XNNPACK REQUIRED)

file(GLOB RUBI_FACES_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(rubi_faces STATIC ${RUBI_FACES_SRCS})
target_include_directories(rubi_faces PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(rubi_faces SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_include_directories(rubi_faces SYSTEM PRIVATE ${XNNPACK_INCLUDE_DIR})
target_link_libraries(rubi_faces PUBLIC
  ${OpenCV_LIBS}
  ${XNNPACK_LIBRARY}
  Eigen3::Eigen
  absl::status absl::statusor absl::strings absl::str_format
  nlohmann_json::nlohmann_json
  Threads::Threads)

# models/faces/tools/<name>.cc -> executable <name with - for _>.
file(GLOB RUBI_FACES_TOOLS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
foreach(tool_src ${RUBI_FACES_TOOLS})
  get_filename_component(tool ${tool_src} NAME_WE)
  string(REPLACE "_" "-" tool_name ${tool})
  add_executable(${tool_name} ${tool_src})
  target_link_libraries(${tool_name} PRIVATE rubi_faces CLI11::CLI11)
endforeach()
