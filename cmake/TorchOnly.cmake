# The torch-only build (ETO_WITH_OPENCV=OFF): the network, training from photo packs and
# the benchmark, for a machine with a libtorch (e.g. PyTorch's Python package, CUDA
# included) but none of the Debian packages. What it builds: build/eto with the commands
# model, bench, train and export. What it needs besides libtorch: the header-only CLI11,
# nlohmann-json, fmt (used header-only) and Eigen, installed or in the folder ETO_HEADERS
# (scripts/gpu/prepare.sh copies Debian's there). Distributed training is compiled in when
# libtorch ships c10d's Gloo headers.
set(ETO_HEADERS "" CACHE PATH "folder holding CLI/, nlohmann/, fmt/ and Eigen/ headers")
message(STATUS "eto: torch-only build (no OpenCV); headers from '${ETO_HEADERS}'")

include(CheckIncludeFileCXX)
set(CMAKE_REQUIRED_INCLUDES ${TORCH_INCLUDE_DIRS} ${ETO_HEADERS})
set(CMAKE_REQUIRED_FLAGS "${TORCH_CXX_FLAGS} -std=c++17")
check_include_file_cxx(torch/csrc/distributed/c10d/ProcessGroupGloo.hpp ETO_HAVE_GLOO)
unset(CMAKE_REQUIRED_INCLUDES)
unset(CMAKE_REQUIRED_FLAGS)

set(ETO_TORCH_ONLY_SOURCES ${ETO_TORCH_CORE_SOURCES} ${ETO_CORE_SOURCES})
if(ETO_HAVE_GLOO)
  list(APPEND ETO_TORCH_ONLY_SOURCES src/eto/train/distributed.cc)
else()
  message(STATUS "eto: no c10d Gloo headers in this libtorch: single-process training only")
  list(APPEND ETO_TORCH_ONLY_SOURCES src/eto/train/distributed_unavailable.cc)
endif()

add_library(eto_lib STATIC ${ETO_TORCH_ONLY_SOURCES})
set_target_properties(eto_lib PROPERTIES OUTPUT_NAME eto POSITION_INDEPENDENT_CODE ON)
target_include_directories(eto_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
if(ETO_HEADERS)
  target_include_directories(eto_lib SYSTEM PUBLIC ${ETO_HEADERS} ${ETO_HEADERS}/eigen3)
endif()
target_compile_definitions(eto_lib PUBLIC FMT_HEADER_ONLY)
target_link_libraries(eto_lib PUBLIC ${TORCH_LIBRARIES})
target_compile_options(eto_lib PRIVATE -Wall -Wextra ${TORCH_CXX_FLAGS})
target_precompile_headers(eto_lib PRIVATE <torch/torch.h>)

add_executable(eto
  src/eto/cli/main.cc
  src/eto/cli/model_command.cc
  src/eto/cli/bench_command.cc
  src/eto/cli/train_command.cc
)
target_link_libraries(eto PRIVATE eto_lib)

target_compile_options(eto PRIVATE -Wall -Wextra ${TORCH_CXX_FLAGS})
target_precompile_headers(eto PRIVATE <torch/torch.h>)
