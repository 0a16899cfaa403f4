# rubi_daor + rubi-train-daor: DAOR (chapter 5) trained on libtorch
# (Debian: libtorch-dev, C++ PyTorch 1.13, CPU; scripts/setup.sh installs it).
# Optional: built only when CMake finds Torch (Debian installs TorchConfig.cmake
# under /usr/lib/<arch>/cmake/Torch, on CMake's default search path). rubid
# never links libtorch: it serves the exported model with models/aor.
find_package(Torch QUIET)
if(NOT Torch_FOUND)
  message(STATUS "DAOR: libtorch not found (apt-get install libtorch-dev); rubi-train-daor and "
                 "its tests are not built")
  return()
endif()
message(STATUS "DAOR: libtorch ${Torch_VERSION} found; building rubi-train-daor")

add_library(rubi_daor STATIC ${CMAKE_CURRENT_SOURCE_DIR}/daor.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/daor_run.cc)
target_include_directories(rubi_daor PUBLIC ${PROJECT_SOURCE_DIR})
# libtorch's headers are not -Wextra clean: include them as system headers.
target_include_directories(rubi_daor SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
target_link_libraries(rubi_daor PUBLIC rubi_aor_learn ${TORCH_LIBRARIES})

add_executable(rubi-train-daor ${CMAKE_CURRENT_SOURCE_DIR}/daor_main.cc)
target_link_libraries(rubi-train-daor PRIVATE rubi_daor CLI11::CLI11 spdlog::spdlog)

# `rubi-train all` trains and evaluates DAOR too (models/daor/daor_run.h, no
# libtorch headers) when this directory is built; without Torch rubi-train
# builds without it and its tables say that DAOR was not built.
if(TARGET rubi-train)
  target_link_libraries(rubi-train PRIVATE rubi_daor)
  target_compile_definitions(rubi-train PRIVATE RUBI_HAVE_DAOR=1)
endif()
