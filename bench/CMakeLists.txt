file(GLOB PINNBAKE_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${PINNBAKE_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE pinnbake_lib benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE PINNBAKE_TESTDATA_DIR="${CMAKE_SOURCE_DIR}/testdata")
  # tests/gltf/synthetic.h builds the benchmark's input files, as it does the tests'.
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/tests ${CMAKE_SOURCE_DIR}/tools)
endforeach()

# The scale bench's input generator (bench/scale.sh): not a benchmark, the same synthetic springs.
add_executable(springs_gen springs_gen.cpp)
target_link_libraries(springs_gen PRIVATE pinnbake_lib)
target_include_directories(springs_gen PRIVATE ${CMAKE_SOURCE_DIR}/tests)
