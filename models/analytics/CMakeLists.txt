# rubi_analytics: classroom analytics on in-memory records (RUBIGram, activity
# preference, ratings correlation, expression timelines). No gRPC, no SQLite:
# the store aggregates, this library computes.
file(GLOB RUBI_ANALYTICS_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(rubi_analytics STATIC ${RUBI_ANALYTICS_SRCS})
target_include_directories(rubi_analytics PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rubi_analytics PUBLIC
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::time
  absl::flat_hash_map)

# models/analytics/tools/<name>.cc -> executable <name with - for _>.
file(GLOB RUBI_ANALYTICS_TOOLS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cc)
foreach(tool_src ${RUBI_ANALYTICS_TOOLS})
  get_filename_component(tool ${tool_src} NAME_WE)
  string(REPLACE "_" "-" tool_name ${tool})
  add_executable(${tool_name} ${tool_src})
  target_link_libraries(${tool_name} PRIVATE rubi_analytics CLI11::CLI11)
endforeach()
