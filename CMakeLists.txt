cmake_minimum_required(VERSION 3.25)
project(pinnbake VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PINNBAKE_NATIVE "Tune for this CPU (-march=native); the fits are FLOP-bound" ON)
option(PINNBAKE_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(PINNBAKE_TESTS "Build the test suite" ON)
option(PINNBAKE_BENCH "Build the benchmarks" ON)

find_package(TinyGLTF CONFIG REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# SHA-256 for the report; OpenSSL ships a CMake module, not a config file.
find_package(OpenSSL REQUIRED)

add_compile_options(-Wall -Wextra -Wshadow)
if(PINNBAKE_NATIVE)
  add_compile_options(-march=native)
endif()
if(PINNBAKE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# One library per layer would add nothing but link lines: the layers are folders of one library.
file(GLOB PINNBAKE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*/*.cpp)
add_library(pinnbake_lib STATIC ${PINNBAKE_SOURCES})
target_include_directories(pinnbake_lib PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_compile_definitions(pinnbake_lib PUBLIC PINNBAKE_VERSION="${PROJECT_VERSION}")
target_link_libraries(pinnbake_lib PUBLIC TinyGLTF::TinyGLTF Eigen3::Eigen nlohmann_json::nlohmann_json
                      OpenEXR::OpenEXR OpenSSL::Crypto Threads::Threads)

add_executable(pinnbake tools/pinnbake.cpp)
target_link_libraries(pinnbake PRIVATE pinnbake_lib CLI11::CLI11)

add_executable(pinnbake_gen_testdata tools/gen_testdata.cpp)
target_link_libraries(pinnbake_gen_testdata PRIVATE pinnbake_lib)

if(PINNBAKE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PINNBAKE_BENCH)
  find_package(benchmark CONFIG REQUIRED)
  add_subdirectory(bench)
endif()
