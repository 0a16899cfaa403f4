# rubi_aor_learn: the learning side of active object recognition (rubi-train):
# image track datasets, the COIL-20 benchmark adapter, the image observation
# model, DQL / Dirichlet / BTS + LSTM learners and the accuracy benchmark.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs objdetect)

file(GLOB RUBI_AOR_LEARN_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER RUBI_AOR_LEARN_SRCS EXCLUDE REGEX ".*/train_[a-z]+\\.cc$")
add_library(rubi_aor_learn STATIC ${RUBI_AOR_LEARN_SRCS})
target_include_directories(rubi_aor_learn PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(rubi_aor_learn PUBLIC
  rubi_models
  ${OpenCV_LIBS}
  Eigen3::Eigen
  absl::status absl::statusor absl::strings absl::str_format
  nlohmann_json::nlohmann_json
  spdlog::spdlog)

add_executable(rubi-train ${CMAKE_CURRENT_SOURCE_DIR}/train_main.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/train_run.cc)
target_link_libraries(rubi-train PRIVATE rubi_aor_learn CLI11::CLI11)
