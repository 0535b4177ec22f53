cmake_minimum_required(VERSION 3.18)
project(eto VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)
# The CLI lands at build/eto, the tests at build/eto_tests.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

option(ETO_BUILD_TESTS "Build the test binary" ON)
# OFF: the torch-only build (network, training from photo packs, benchmark) for machines
# with a libtorch but no OpenCV, e.g. the GPU machine's PyTorch (cmake/TorchOnly.cmake).
option(ETO_WITH_OPENCV "Build everything: matching, evaluation, batch matching, tests" ON)

find_package(Torch REQUIRED)
# A CUDA build of libtorch (e.g. the one inside PyTorch's Python package) brings torch_cuda;
# Debian's libtorch is CPU-only. The code is device-agnostic: `--device cuda` works when
# the library and the machine have CUDA.
if(TARGET torch_cuda OR TORCH_CUDA_LIBRARIES)
  set(ETO_WITH_CUDA ON)
  message(STATUS "eto: libtorch with CUDA")
else()
  set(ETO_WITH_CUDA OFF)
  message(STATUS "eto: CPU-only libtorch")
endif()

# ---------------------------------------------------------------------------------------
# Sources. Translation units that include torch are listed apart: they share one
# precompiled header, and the rest of the code base compiles without torch. The "core"
# lists need neither OpenCV nor SQLite (the torch-only build is made of them).
set(ETO_TORCH_CORE_SOURCES
  src/eto/util/runtime.cc
  src/eto/model/config.cc
  src/eto/model/layers.cc
  src/eto/model/hypothesis_geometry.cc
  src/eto/model/backbone.cc
  src/eto/model/transformer.cc
  src/eto/model/decoder.cc
  src/eto/model/hypothesis_head.cc
  src/eto/model/segmentation.cc
  src/eto/model/refinement.cc
  src/eto/model/network.cc
  src/eto/model/image_tensor.cc
  src/eto/model/weights.cc
  src/eto/data/homography_pairs.cc
  src/eto/data/ground_truth.cc
  src/eto/train/losses.cc
  src/eto/train/trainer.cc
)
# The fused window attention's loops are vectorised through `#pragma omp simd` (no OpenMP
# runtime involved).
set_source_files_properties(src/eto/model/refinement.cc PROPERTIES COMPILE_OPTIONS -fopenmp-simd)
set(ETO_CORE_SOURCES
  src/eto/util/fs.cc
  src/eto/util/framed_file.cc
  src/eto/util/progress.cc
  src/eto/eval/metrics.cc
)
if(NOT ETO_WITH_OPENCV)
  include(cmake/TorchOnly.cmake)
  return()
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d hdf)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(SQLiteCpp REQUIRED)

# ---------------------------------------------------------------------------------------
# The library.
set(ETO_TORCH_SOURCES ${ETO_TORCH_CORE_SOURCES}
  src/eto/model/eto_matcher.cc
  src/eto/data/photo_folder.cc
  src/eto/data/depth_pairs.cc
  src/eto/train/validation.cc
  src/eto/train/distributed.cc
)
set(ETO_SOURCES ${ETO_CORE_SOURCES}
  src/eto/image/image.cc
  src/eto/image/synthetic.cc
  src/eto/data/room_scenes.cc
  src/eto/geometry/homography.cc
  src/eto/geometry/patch_alignment.cc
  src/eto/geometry/pose.cc
  src/eto/core/matcher.cc
  src/eto/core/rewarp.cc
  src/eto/core/view_search.cc
  src/eto/features/classical_matcher.cc
  src/eto/matchers/factory.cc
  src/eto/io/image_io.cc
  src/eto/io/matches_io.cc
  src/eto/io/visualize.cc
  src/eto/io/plot.cc
  src/eto/eval/pairs.cc
  src/eto/eval/homography_eval.cc
  src/eto/eval/pose_eval.cc
  src/eto/batch/pair_list.cc
  src/eto/batch/match_database.cc
  src/eto/batch/colmap_export.cc
  src/eto/batch/match_pairs.cc
)

add_library(eto_torch_objects OBJECT ${ETO_TORCH_SOURCES})
target_include_directories(eto_torch_objects PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(eto_torch_objects PUBLIC
  ${TORCH_LIBRARIES} ${OpenCV_LIBS} Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json)
target_compile_options(eto_torch_objects PRIVATE -Wall -Wextra ${TORCH_CXX_FLAGS})
target_compile_definitions(eto_torch_objects PUBLIC ETO_WITH_OPENCV)
set_target_properties(eto_torch_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_precompile_headers(eto_torch_objects PRIVATE <torch/torch.h>)

add_library(eto_lib STATIC ${ETO_SOURCES} $<TARGET_OBJECTS:eto_torch_objects>)
set_target_properties(eto_lib PROPERTIES OUTPUT_NAME eto POSITION_INDEPENDENT_CODE ON)
target_include_directories(eto_lib PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(eto_lib PUBLIC
  ${TORCH_LIBRARIES} ${OpenCV_LIBS} Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json
  SQLiteCpp)
target_compile_options(eto_lib PRIVATE -Wall -Wextra)
target_compile_definitions(eto_lib PUBLIC ETO_WITH_OPENCV)

# ---------------------------------------------------------------------------------------
# The command-line tool.
add_executable(eto
  src/eto/cli/main.cc
  src/eto/cli/common.cc
  src/eto/cli/match_command.cc
  src/eto/cli/eval_command.cc
  src/eto/cli/model_command.cc
  src/eto/cli/bench_command.cc
  src/eto/cli/train_command.cc
  src/eto/cli/plot_command.cc
  src/eto/cli/match_pairs_command.cc
)
target_link_libraries(eto PRIVATE eto_lib CLI11::CLI11)
# The weights file the eto method (the default one) uses without a model path, in the library
# (eto::DefaultModelPath, src/eto/matchers/factory.cc) and so in the CLI: the model that ships
# in the repository (models/README.md). One place names it.
# ETO_MODEL (cache) overrides it; left empty, a build directory follows the shipped model
# when a newer one replaces it (a cached path would keep naming the old file).
set(ETO_MODEL "" CACHE FILEPATH "weights file the eto method uses without --model (empty: the shipped model)")
set(ETO_DEFAULT_MODEL "${CMAKE_CURRENT_SOURCE_DIR}/models/training/cpu-rooms-mix/checkpoint/model.etow")
if(ETO_MODEL)
  set(ETO_DEFAULT_MODEL "${ETO_MODEL}")
endif()
set_source_files_properties(src/eto/matchers/factory.cc PROPERTIES
  COMPILE_DEFINITIONS "ETO_DEFAULT_MODEL=\"${ETO_DEFAULT_MODEL}\";ETO_INSTALL_DATADIR=\"${CMAKE_INSTALL_DATADIR}\";ETO_INSTALLED_MODEL=\"${CMAKE_INSTALL_FULL_DATADIR}/eto/model.etow\"")
# The model and bench commands include torch: share the library's precompiled header.
set_source_files_properties(src/eto/cli/model_command.cc src/eto/cli/bench_command.cc
  src/eto/cli/train_command.cc
  PROPERTIES COMPILE_OPTIONS "${TORCH_CXX_FLAGS}")
target_compile_options(eto PRIVATE -Wall -Wextra)

# ---------------------------------------------------------------------------------------
# The package: `cmake --install build --prefix P` gives P/lib/libeto.a, P/include/eto/...,
# P/bin/eto, P/share/eto/models, and P/lib/cmake/eto so that `find_package(eto)` provides
# the target eto::eto (see examples/).
set_target_properties(eto_lib PROPERTIES EXPORT_NAME eto)
install(TARGETS eto_lib EXPORT etoTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS eto RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# An installed eto finds the shipped model at <prefix>/<datadir>/eto/model.etow.
install(FILES "${ETO_DEFAULT_MODEL}" DESTINATION ${CMAKE_INSTALL_DATADIR}/eto RENAME model.etow)
install(DIRECTORY src/eto DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  FILES_MATCHING PATTERN "*.h"
  PATTERN "testing" EXCLUDE PATTERN "cli" EXCLUDE)
install(EXPORT etoTargets NAMESPACE eto:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/eto)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/etoConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/etoConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/eto)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/etoConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/etoConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/etoConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/eto)

# ---------------------------------------------------------------------------------------
# One test binary (each libtorch process spends ~0.6 s starting).
if(ETO_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_executable(eto_tests
    src/eto/testing/test_main.cc
    src/eto/testing/scratch.cc
    src/eto/testing/scene.cc
    src/eto/testing/cli_run.cc
    src/eto/testing/mutate.cc
    src/eto/util/fs_test.cc
    src/eto/image/image_test.cc
    src/eto/io/image_io_test.cc
    src/eto/geometry/homography_test.cc
    src/eto/geometry/patch_alignment_test.cc
    src/eto/geometry/pose_test.cc
    src/eto/core/rewarp_test.cc
    src/eto/core/view_search_test.cc
    src/eto/features/classical_matcher_test.cc
    src/eto/matchers/factory_test.cc
    src/eto/eval/metrics_test.cc
    src/eto/eval/pairs_test.cc
    src/eto/eval/eval_test.cc
    src/eto/cli/cli_test.cc
    src/eto/model/hypothesis_geometry_test.cc
    src/eto/model/network_test.cc
    src/eto/data/homography_pairs_test.cc
    src/eto/data/ground_truth_test.cc
    src/eto/data/room_scenes_test.cc
    src/eto/train/train_test.cc
    src/eto/batch/batch_test.cc
    cmake/package_test.cc
  )
  target_link_libraries(eto_tests PRIVATE eto_lib GTest::gtest)
  target_precompile_headers(eto_tests PRIVATE <torch/torch.h> <gtest/gtest.h>)
  target_compile_definitions(eto_tests PRIVATE
    ETO_CLI_PATH="$<TARGET_FILE:eto>"
    ETO_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    ETO_BUILD_DIR="${CMAKE_CURRENT_BINARY_DIR}"
    ETO_OPENCV_DATA="/usr/share/doc/opencv-doc/examples/data")
  add_dependencies(eto_tests eto)
  add_test(NAME eto_tests COMMAND eto_tests)
endif()
