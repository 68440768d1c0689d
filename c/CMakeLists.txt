# ecompass C library: C99, float32, no heap. Usable without CMake too:
# copy include/ecompass.h and src/*.c into a firmware project.
cmake_minimum_required(VERSION 3.10)
project(ecompass_c VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Tests, benchmark and -Werror only when this is the top-level project,
# not when a firmware project adds it with add_subdirectory().
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(ECOMPASS_TOP_LEVEL ON)
else()
  set(ECOMPASS_TOP_LEVEL OFF)
endif()
option(ECOMPASS_BUILD_TESTS "Build the test-vector program" ${ECOMPASS_TOP_LEVEL})
option(ECOMPASS_BUILD_BENCH "Build the benchmark loop" ${ECOMPASS_TOP_LEVEL})
# A polynomial atan2 instead of libm's atan2f in ecompass_heading_deg
# (max error 7e-4 deg, fewer instructions; see src/heading.c).
option(ECOMPASS_FAST_ATAN2 "Use the library's fast atan2 approximation for the heading" OFF)

if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang" AND ECOMPASS_TOP_LEVEL)
  set(ECOMPASS_WARNINGS -Wall -Wextra -Werror -Wpedantic -Wshadow -Wconversion -Wdouble-promotion)
  set(ECOMPASS_TEST_WARNINGS -Wall -Wextra -Werror -Wpedantic)
endif()

add_library(ecompass STATIC
  src/apply.c
  src/attitude.c
  src/axes.c
  src/heading.c
  src/update.c)
target_include_directories(ecompass PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(ecompass PRIVATE ${ECOMPASS_WARNINGS})
if(ECOMPASS_FAST_ATAN2)
  target_compile_definitions(ecompass PUBLIC ECOMPASS_FAST_ATAN2)
endif()
find_library(ECOMPASS_LIBM m)
if(ECOMPASS_LIBM)
  target_link_libraries(ecompass PUBLIC ${ECOMPASS_LIBM})
endif()

# The float64 column kernels that the Python package builds at install (setup.py,
# loaded with ctypes); not part of the firmware library. Built here only so that
# `make test-c` keeps them warning-free under the same flags.
if(ECOMPASS_TOP_LEVEL)
  add_library(ecompass_columns STATIC host/columns.c host/fixed_text.c host/fit_rows.c)
  target_include_directories(ecompass_columns PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_compile_options(ecompass_columns PRIVATE ${ECOMPASS_WARNINGS})
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(ecompass_columns PRIVATE -fno-math-errno -ffp-contract=off)
  endif()
endif()

if(ECOMPASS_BUILD_TESTS)
  enable_testing()
  add_executable(ecompass_tests tests/test_vectors.c)
  target_include_directories(ecompass_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_compile_options(ecompass_tests PRIVATE ${ECOMPASS_TEST_WARNINGS})
  target_link_libraries(ecompass_tests PRIVATE ecompass)
  add_test(NAME vectors COMMAND ecompass_tests ${CMAKE_CURRENT_SOURCE_DIR}/tests/vectors.csv)
  # The same vectors against a build with the fast atan2, plus its error sweep.
  add_library(ecompass_fast STATIC src/apply.c src/attitude.c src/axes.c src/heading.c src/update.c)
  target_include_directories(ecompass_fast PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_compile_options(ecompass_fast PRIVATE ${ECOMPASS_WARNINGS})
  target_compile_definitions(ecompass_fast PUBLIC ECOMPASS_FAST_ATAN2)
  if(ECOMPASS_LIBM)
    target_link_libraries(ecompass_fast PUBLIC ${ECOMPASS_LIBM})
  endif()
  add_executable(ecompass_tests_fast tests/test_vectors.c)
  target_include_directories(ecompass_tests_fast PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_compile_options(ecompass_tests_fast PRIVATE ${ECOMPASS_TEST_WARNINGS})
  target_link_libraries(ecompass_tests_fast PRIVATE ecompass_fast)
  add_test(NAME vectors_fast_atan2 COMMAND ecompass_tests_fast ${CMAKE_CURRENT_SOURCE_DIR}/tests/vectors.csv)
endif()

if(ECOMPASS_BUILD_BENCH)
  add_executable(ecompass_bench bench/bench_update.c)
  target_compile_options(ecompass_bench PRIVATE ${ECOMPASS_TEST_WARNINGS})
  target_link_libraries(ecompass_bench PRIVATE ecompass)
endif()
