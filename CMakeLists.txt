cmake_minimum_required(VERSION 3.25)
project(rubi VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra)

option(RUBI_WERROR "Treat warnings as errors in rubi's own code" OFF)
if(RUBI_WERROR)
  add_compile_options(-Werror)
endif()

# Sanitized builds for the tests (docs/testing.md), in a build directory of
# their own: -DRUBI_SANITIZE=address,undefined (any -fsanitize= list; gcc or
# clang). UBSan findings abort, so a test that trips one fails.
set(RUBI_SANITIZE "" CACHE STRING "Comma-separated -fsanitize= list, e.g. address,undefined")
if(RUBI_SANITIZE)
  add_compile_options(-fsanitize=${RUBI_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${RUBI_SANITIZE})
endif()

find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(GTest CONFIG REQUIRED)
find_package(benchmark CONFIG)

enable_testing()

add_subdirectory(proto)
add_subdirectory(models)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(loadtest)
add_subdirectory(tests)
include(cmake/Packaging.cmake)
