# Building against an installed eto:
#   cmake --install build --prefix /opt/eto
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=/opt/eto && cmake --build build-examples
cmake_minimum_required(VERSION 3.18)
project(eto_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(eto REQUIRED)
add_executable(match_two_images match_two_images.cc)
target_link_libraries(match_two_images PRIVATE eto::eto)
