find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

# The real-asset tests read the shared Khronos samples beside the checkout (../shared/assets), or the
# machine's /work/shared/assets when the checkout lives elsewhere; they skip with a message when neither exists.
set(default_assets "${CMAKE_SOURCE_DIR}/../shared/assets")
if(NOT IS_DIRECTORY "${default_assets}" AND IS_DIRECTORY "/work/shared/assets")
  set(default_assets "/work/shared/assets")
endif()
set(PINNBAKE_ASSETS_DIR "${default_assets}" CACHE PATH "Khronos sample assets for the real-asset tests")

add_library(pinnbake_test_util STATIC test_util.cpp)
# tools/ for testdata_motions.h: the analytic truth behind testdata/.
target_include_directories(pinnbake_test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}/tools)
# Independent readers of what pinnbake writes: OpenEXR's C++ library for the diagnostics (pinnbake writes
# them with the C one) and libpng for the PNGs (pinnbake encodes them with stb_image_write).
find_package(PNG REQUIRED)
target_link_libraries(pinnbake_test_util PUBLIC pinnbake_core nlohmann_json::nlohmann_json GTest::gtest OpenEXR::OpenEXR PNG::PNG)
target_compile_definitions(pinnbake_test_util PUBLIC
  PINNBAKE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  PINNBAKE_TESTDATA_DIR="${CMAKE_SOURCE_DIR}/testdata"
  PINNBAKE_ASSETS_DIR="${PINNBAKE_ASSETS_DIR}"
  PINNBAKE_JS_DIR="${CMAKE_BINARY_DIR}/js"
  PINNBAKE_JS_SCRIPTS="${CMAKE_CURRENT_SOURCE_DIR}/js"
  PINNBAKE_BLENDER_SCRIPTS="${CMAKE_CURRENT_SOURCE_DIR}/blender"
  PINNBAKE_EXE="$<TARGET_FILE:pinnbake>"
  PINNBAKE_GEN_EXE="$<TARGET_FILE:pinnbake_gen_testdata>")

# One test binary per layer folder (tests/<layer>/*_test.cpp, one test file per source file), linked
# against that layer only; ctest sees each TEST.
function(pinnbake_tests layer)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*_test.cpp)
  if(NOT srcs)
    return()
  endif()
  add_executable(${layer}_tests ${srcs})
  target_link_libraries(${layer}_tests PRIVATE $<IF:$<STREQUAL:${layer},tools>,pinnbake_explore,pinnbake_${layer}> pinnbake_test_util GTest::gtest_main)
  add_dependencies(${layer}_tests pinnbake pinnbake_gen_testdata)
  # Labelled by layer: CI's sanitizer pass selects the layers' own tests (`ctest -L`).
  gtest_discover_tests(${layer}_tests WORKING_DIRECTORY ${CMAKE_BINARY_DIR} DISCOVERY_TIMEOUT 60
                       TEST_FILTER "-ReadmeSlow.*" PROPERTIES TIMEOUT 600 LABELS ${layer})
endfunction()
foreach(layer core gltf nn physics fit diag bake explore tools)
  pinnbake_tests(${layer})
endforeach()
# The EXR test writes a real rope fit's diagnostics; the diag layer itself does not link fit.
target_link_libraries(diag_tests PRIVATE pinnbake_fit)

# The Slurm recipe of docs/cli.md on a real single-node cluster the script starts and stops itself (needs root,
# slurm-wlm and munge from cmake/setup.sh). Skips with a message where the cluster cannot start, fails
# there under CI=true.
add_test(NAME slurm.shards COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm/run_shards.sh $<TARGET_FILE:pinnbake>
         ${CMAKE_SOURCE_DIR}/testdata)
set_tests_properties(slurm.shards PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

# README command 1 in a fresh clone: a whole build of the CLI, minutes on a loaded 2-core machine
# (`ctest -L slow` runs it alone, `ctest -LE slow` skips it).
gtest_discover_tests(tools_tests WORKING_DIRECTORY ${CMAKE_BINARY_DIR} DISCOVERY_TIMEOUT 60
                     TEST_FILTER "ReadmeSlow.*" PROPERTIES TIMEOUT 1800 LABELS slow)

# The HTML page in a real browser (tests/js/page.test.mjs): Debian's chromium, headless, from cmake/setup.sh.
# Skips (77) without chromium, fails there under CI=true. PINNBAKE_SCREENSHOT=FILE regenerates the README's
# figure: `PINNBAKE_SCREENSHOT=$PWD/tests/figures/demo_page.png ctest --test-dir build -R browser.page` (the
# overlay view). The textured-asset case reads PINNBAKE_ASSETS_DIR and runs the validator from PINNBAKE_JS_DIR.
# Registered without Node too: it then says so and skips (77), or fails under CI=true.
find_program(PINNBAKE_NODE node)
if(PINNBAKE_NODE)
  add_test(NAME browser.page COMMAND ${PINNBAKE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/js/page.test.mjs)
else()
  add_test(NAME browser.page COMMAND sh -c
    "echo 'browser.page: node not found when cmake ran (cmake/setup.sh, then re-run cmake)'; [ \"$CI\" = true ] && exit 1; exit 77")
endif()
set_tests_properties(browser.page PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS tools
  ENVIRONMENT "PINNBAKE_EXE=$<TARGET_FILE:pinnbake>;PINNBAKE_TESTDATA=${CMAKE_SOURCE_DIR}/testdata;PINNBAKE_ASSETS_DIR=${PINNBAKE_ASSETS_DIR};PINNBAKE_JS_DIR=${CMAKE_BINARY_DIR}/js;PINNBAKE_JS_SCRIPTS=${CMAKE_CURRENT_SOURCE_DIR}/js")
