# The robot loop examples against an installed ekf_allocator (`make install PREFIX=<dir>`):
#   cmake -S examples/robot -B build -DCMAKE_PREFIX_PATH=<dir> && cmake --build build
# gives build/panda_loop (C99, panda_loop.c) and build/panda_loop_cpp (C++17 over
# ekf_allocator.hpp), which print the same bytes. `make test-robot-examples` builds and runs them.
cmake_minimum_required(VERSION 3.16)
project(ekf_allocator_robot_examples C CXX)

find_package(ekf_allocator REQUIRED)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

add_executable(panda_loop panda_loop.c)
target_link_libraries(panda_loop PRIVATE ekf_allocator::ekf_allocator m)

add_executable(panda_loop_cpp panda_loop.cpp)
target_link_libraries(panda_loop_cpp PRIVATE ekf_allocator::ekf_allocator)

foreach(t panda_loop panda_loop_cpp)
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${t} PRIVATE -Wall -Wextra -pedantic)
  endif()
endforeach()
