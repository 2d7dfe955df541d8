# Warnings (as errors) for chutelab's own targets only, never for third-party headers.
function(chutelab_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
  # g++ 12 reports -Wrestrict false positives inside std::string (GCC bug 105329).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(CHUTELAB_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# chutelab_module(NAME piv SOURCES ... DEPS ...): library chutelab_<name> with its public
# header folder include/ (headers included as "chutelab/<name>/...").
function(chutelab_module)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  set(target chutelab_${ARG_NAME})
  add_library(${target} ${ARG_SOURCES})
  add_library(chutelab::${ARG_NAME} ALIAS ${target})
  target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(${target} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  chutelab_target_defaults(${target})
endfunction()

# chutelab_test(NAME piv_tests SOURCES ... DEPS ...): a GoogleTest executable registered with ctest.
function(chutelab_test)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_include_directories(${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  target_compile_definitions(${ARG_NAME} PRIVATE
    CHUTELAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    CHUTELAB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  chutelab_target_defaults(${ARG_NAME})
  include(GoogleTest)
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()
