# rubi_models: perception and decision code. No gRPC here.
file(GLOB RUBI_MODELS_SRCS CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/aor/*.cc)
add_library(rubi_models STATIC ${RUBI_MODELS_SRCS})
target_include_directories(rubi_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_models PUBLIC
  Eigen3::Eigen
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::inlined_vector
  nlohmann_json::nlohmann_json
  Threads::Threads)

# Tools that produce model directories.
file(GLOB RUBI_MODEL_TOOLS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
foreach(tool_src ${RUBI_MODEL_TOOLS})
  get_filename_component(tool ${tool_src} NAME_WE)
  string(REPLACE "_" "-" tool_name ${tool})
  add_executable(${tool_name} ${tool_src})
  target_link_libraries(${tool_name} PRIVATE rubi_models CLI11::CLI11 spdlog::spdlog)
endforeach()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/faces/CMakeLists.txt)
  add_subdirectory(faces)
endif()

# libtorch (optional, for DAOR): looked for here, before aor_learn and daor,
# because imported targets are visible only in the directory that found them
# and below it, and rubi-train (aor_learn) links rubi_daor (daor) when Torch
# is there (models/daor/CMakeLists.txt).
find_package(Torch QUIET)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/aor_learn/CMakeLists.txt)
  add_subdirectory(aor_learn)
endif()

# DAOR on libtorch: optional, needs rubi_aor_learn (models/daor/CMakeLists.txt).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/daor/CMakeLists.txt AND TARGET rubi_aor_learn)
  add_subdirectory(daor)
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/analytics/CMakeLists.txt)
  add_subdirectory(analytics)
endif()
