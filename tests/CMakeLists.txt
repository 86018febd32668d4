find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

# One binary for every *_test.cpp (one test file per source file); ctest sees each TEST.
file(GLOB PINNBAKE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(pinnbake_tests ${PINNBAKE_TEST_SOURCES} test_util.cpp)
target_link_libraries(pinnbake_tests PRIVATE pinnbake_lib GTest::gtest_main)
target_compile_definitions(pinnbake_tests PRIVATE
  PINNBAKE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  PINNBAKE_TESTDATA_DIR="${CMAKE_SOURCE_DIR}/testdata"
  PINNBAKE_ASSETS_DIR="${CMAKE_SOURCE_DIR}/../shared/assets"
  PINNBAKE_JS_DIR="${CMAKE_BINARY_DIR}/js"
  PINNBAKE_JS_SCRIPTS="${CMAKE_CURRENT_SOURCE_DIR}/js"
  PINNBAKE_EXE="$<TARGET_FILE:pinnbake>"
  PINNBAKE_GEN_EXE="$<TARGET_FILE:pinnbake_gen_testdata>")
add_dependencies(pinnbake_tests pinnbake pinnbake_gen_testdata)
gtest_discover_tests(pinnbake_tests WORKING_DIRECTORY ${CMAKE_BINARY_DIR} DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600)
