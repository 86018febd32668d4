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
# The demo (README command 1) turns both off: it needs neither GoogleTest nor Google Benchmark.
option(PINNBAKE_TESTS "Build the test suite" ON)
option(PINNBAKE_BENCH "Build the benchmarks" ON)
# Each layer compiles as jumbo translation units of up to 4 files: the headers every file includes
# (Eigen, nlohmann/json, tinygltf) are parsed and their templates instantiated and optimised once per
# batch instead of once per file, about a third less compiler time (docs/development.md, "Building").
# 4, not 8: the same compiler time (139 s against 140 s of CPU for the CLI), but the longest batch is
# bake's first at 22 s instead of 30 s. make starts the layers in an order that changes from one
# configure to the next, and a 30 s batch started last ran alone on one core for most of its time.
option(PINNBAKE_UNITY "Compile each layer in batches of 4 files (unity build)" ON)
option(PINNBAKE_FUZZ "Build the libFuzzer target pinnbake_fuzz (clang: -DCMAKE_CXX_COMPILER=clang++)" OFF)

# Rebuilds in several trees (worktrees, the sanitizer tree in CI) reuse objects through ccache when the
# machine has it; nothing depends on it.
find_program(PINNBAKE_CCACHE ccache)
if(PINNBAKE_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${PINNBAKE_CCACHE})
endif()

# libcrypto is linked statically (below). A tree configured before that cached the shared
# library's path: forget it (and the other cache entries named), so that find_package looks again.
function(pinnbake_forget_shared library)
  if(${library} AND NOT ${library} MATCHES "\\.a$")
    foreach(entry IN ITEMS ${library} ${ARGN})
      unset(${entry} CACHE)
    endforeach()
  endif()
endfunction()

find_package(TinyGLTF CONFIG REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# SHA-256 for the report; OpenSSL ships a CMake module, not a config file. Linked statically: the
# shared libcrypto costs every start ~120 page faults and 21,000 relocations for one hash function
# (bench/README.md, "Process start"), the static archive adds only the SHA-256 code.
set(OPENSSL_USE_STATIC_LIBS TRUE)
pinnbake_forget_shared(OPENSSL_CRYPTO_LIBRARY OPENSSL_SSL_LIBRARY)
find_package(OpenSSL REQUIRED)
# PNG waterfalls (diag/png.h) with stb_image_write: Debian's libstb, which libtinygltf already loads, ships
# a pkg-config file, not a CMake config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)

add_compile_options(-Wall -Wextra -Wshadow)
# GCC 12's middle-end warnings fire falsely inside Eigen's fixed-size AVX-512 reductions and
# transposes (_mm512_undefined_pd) and libstdc++'s string copies at -O2/-O3 (GCC bugs 105329, 105593,
# 105651, 106247; fixed in GCC 13). They point into system headers, not at our code, so they are off for
# GCC 12 only; GCC 13 and Clang builds keep them.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  add_compile_options(-Wno-array-bounds -Wno-maybe-uninitialized -Wno-uninitialized -Wno-restrict)
endif()
# GCC 12's basic-block SLP vectorizer drops the rounding of double -> float -> double round trips it packs
# (two adjacent doubles each rounded to float32, as the sampler does to times and values a glTF will hold:
# they come back unrounded; tests/gltf/track_test.cpp). A miscompile, not a choice of precision: off for
# GCC 12. The loop vectorizer is unaffected and stays on.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  add_compile_options(-fno-tree-slp-vectorize)
endif()
if(PINNBAKE_NATIVE)
  add_compile_options(-march=native)
endif()
# Fewer, shorter-hashed dynamic dependencies: every start pays for each shared library's relocations.
add_link_options(LINKER:-O1,--as-needed)
if(PINNBAKE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PINNBAKE_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Every library instrumented for coverage and the sanitizers; only the fuzz target links libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(PINNBAKE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# One static library per layer (src/<layer>), linked in the data-flow order; a layer sees only the
# layers below it. A static library links nothing, so OPTIMIZE_DEPENDENCIES lets every layer compile at
# once instead of waiting for the layers below it to be archived (the chain core -> nn -> physics -> fit
# -> diag -> bake left one of two cores idle for most of a cold build).
# The layers that move bytes and text rather than FLOPs (IO: core, gltf, diag, bake) compile at -O2: a
# fifth less compiler time than -O3 for them; nn, physics and fit, where the fits spend their time, keep
# the build type's flags (-O3 in Release: -O2 there costs the spring fit ~10 %).
function(pinnbake_layer name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "IO" "" "")
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/${name}/*.cpp)
  add_library(pinnbake_${name} STATIC ${srcs})
  target_include_directories(pinnbake_${name} PUBLIC ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(pinnbake_${name} PUBLIC ${arg_UNPARSED_ARGUMENTS})
  set_target_properties(pinnbake_${name} PROPERTIES UNITY_BUILD ${PINNBAKE_UNITY} UNITY_BUILD_BATCH_SIZE 4
                                                    OPTIMIZE_DEPENDENCIES ON)
  if(arg_IO AND CMAKE_BUILD_TYPE STREQUAL "Release")
    target_compile_options(pinnbake_${name} PRIVATE -O2)
  endif()
endfunction()
pinnbake_layer(core IO OpenSSL::Crypto Threads::Threads)
target_compile_definitions(pinnbake_core PUBLIC PINNBAKE_VERSION="${PROJECT_VERSION}")
pinnbake_layer(gltf IO pinnbake_core TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json Eigen3::Eigen)
pinnbake_layer(nn pinnbake_core Eigen3::Eigen)
pinnbake_layer(physics pinnbake_nn)
pinnbake_layer(fit pinnbake_physics)
# The diagnostics write and read EXR files with OpenEXRCore, OpenEXR's C library (diag/exr.h). The C++
# library (OpenEXR::OpenEXR, with Iex, IlmThread and Imath) is a large part of every process start to load
# (bench/README.md); the tests read the files back with it, independently.
# diag reads what a fit returned through fit/result.h, plain structs with no code of fit's behind them, so it
# links the core only, not fit's solvers (nor nn or physics below them).
pinnbake_layer(diag IO pinnbake_core Eigen3::Eigen nlohmann_json::nlohmann_json OpenEXR::OpenEXRCore PkgConfig::STB)
# The HTML page (diag/html.h) embeds three.js from the pinned npm package cmake/setup.sh installs into
# build/js; gzipped into a generated source at build time. Without the package (README command 1) the
# generated source lists no modules and `--html` says what to install; re-run cmake after installing it.
set(PINNBAKE_THREE_DIR "${CMAKE_BINARY_DIR}/js/node_modules/three" CACHE PATH "npm package three embedded in HTML pages")
set(three_cpp "${CMAKE_BINARY_DIR}/generated/three_modules.cpp")
set(three_files build/three.core.js build/three.module.js examples/jsm/utils/BufferGeometryUtils.js
    examples/jsm/utils/SkeletonUtils.js examples/jsm/loaders/GLTFLoader.js examples/jsm/controls/OrbitControls.js)
list(TRANSFORM three_files PREPEND "${PINNBAKE_THREE_DIR}/")
set(have_three TRUE)
foreach(f IN LISTS three_files)
  if(NOT EXISTS "${f}")
    set(have_three FALSE)
  endif()
endforeach()
if(have_three)
  add_custom_command(OUTPUT "${three_cpp}"
    COMMAND ${CMAKE_COMMAND} -DTHREE=${PINNBAKE_THREE_DIR} -DOUT=${three_cpp} -DWORK=${CMAKE_BINARY_DIR}/generated/gz
            -P ${CMAKE_SOURCE_DIR}/cmake/embed_js.cmake
    DEPENDS ${three_files} "${PINNBAKE_THREE_DIR}/package.json" ${CMAKE_SOURCE_DIR}/cmake/embed_js.cmake
    COMMENT "Embedding three.js for HTML pages")
else()
  message(STATUS "three.js not found in ${PINNBAKE_THREE_DIR}: pinnbake --html will ask for it (cmake/setup.sh)")
  file(CONFIGURE OUTPUT "${three_cpp}" CONTENT "// Generated by CMakeLists.txt: built without the npm package three.
#include \"diag/html.h\"

namespace pinnbake::diag {
const char* const kThreeVersion = \"\";
const std::vector<EmbeddedModule>& three_modules() {
  static const std::vector<EmbeddedModule> none;
  return none;
}
}  // namespace pinnbake::diag
")
endif()
target_sources(pinnbake_diag PRIVATE "${three_cpp}")
set_source_files_properties("${three_cpp}" PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)  # data, not code
pinnbake_layer(bake IO pinnbake_gltf pinnbake_fit pinnbake_diag)
# The thesis's parameter study and the per-node settings ranking (`pinnbake explore`): a research harness on
# top of the pipeline, not a stage of it.
pinnbake_layer(explore IO pinnbake_bake)
add_library(pinnbake_lib INTERFACE)
target_link_libraries(pinnbake_lib INTERFACE pinnbake_explore)

# The CLI parses options and prints; the work is in the layers. -O1 compiles CLI11's templates in two
# thirds of -O3's time. An object library, so that its 20-30 s compile runs beside the layers' instead of
# alone at the end of a cold build (an executable's sources wait for the libraries it links).
add_library(pinnbake_cli OBJECT tools/pinnbake.cpp)
target_link_libraries(pinnbake_cli PRIVATE pinnbake_lib CLI11::CLI11)
set_target_properties(pinnbake_cli PROPERTIES OPTIMIZE_DEPENDENCIES ON)
target_compile_options(pinnbake_cli PRIVATE -O1)
add_executable(pinnbake $<TARGET_OBJECTS:pinnbake_cli>)
target_link_libraries(pinnbake PRIVATE pinnbake_lib)

add_executable(pinnbake_gen_testdata tools/gen_testdata.cpp)
target_link_libraries(pinnbake_gen_testdata PRIVATE pinnbake_lib)
# One-property mutations of glTF files (tools/mutations.h): the fuzzer's extra seeds (tools/fuzz.sh).
add_executable(pinnbake_mutations tools/gen_mutations.cpp)
target_link_libraries(pinnbake_mutations PRIVATE pinnbake_lib)

if(PINNBAKE_FUZZ)
  add_executable(pinnbake_fuzz tools/fuzz_bake.cpp)
  target_link_libraries(pinnbake_fuzz PRIVATE pinnbake_lib)
  target_link_options(pinnbake_fuzz PRIVATE -fsanitize=fuzzer)
endif()

if(PINNBAKE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PINNBAKE_BENCH)
  find_package(benchmark CONFIG REQUIRED)
  add_subdirectory(bench)
endif()
