chutelab_test(NAME core_tests
  SOURCES camera_files_test.cpp columns_test.cpp config_test.cpp image_test.cpp hdf5_test.cpp input_checks_test.cpp
          output_test.cpp progress_test.cpp text_table_test.cpp
  # fixtures are written with OpenCV; HDF5 directly for a link the API never writes
  DEPS chutelab_core opencv_imgcodecs chutelab_hdf5)

# Products must open in Python: h5py reads a field written by core, with named dimensions.
find_program(SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SYSTEM_PYTHON3)
  add_executable(write_sample_field write_sample_field.cpp)
  target_link_libraries(write_sample_field PRIVATE chutelab_core)
  add_test(NAME core_h5py_opens_field
           COMMAND ${CMAKE_COMMAND} -DWRITER=$<TARGET_FILE:write_sample_field>
                   -DPYTHON=${SYSTEM_PYTHON3} -DSCRIPT=${CMAKE_CURRENT_SOURCE_DIR}/check_h5py.py
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/sample_field.h5
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_h5py_check.cmake)
endif()

# chutelab info on a real camera recording (../shared/camera_files): what its header states.
if(TARGET chutelab)
  add_test(NAME core_info_camera_recording
           COMMAND chutelab info ${PROJECT_SOURCE_DIR}/../shared/camera_files/ball_12bit.mraw)
  set_tests_properties(core_info_camera_recording PROPERTIES PASS_REGULAR_EXPRESSION
    "Photron mraw.*frames +15 .*384 x 384 px.*bit depth +12 \\(stored packed 12-bit\\).*30000 fps")
  # One image is described as one; a file that is none of a product, a recording or an image is
  # exit 2 saying so.
  add_test(NAME core_info_one_image
           COMMAND chutelab info ${PROJECT_SOURCE_DIR}/data_samples/beads/cam1/00000.png)
  set_tests_properties(core_info_one_image PROPERTIES PASS_REGULAR_EXPRESSION
    "00000.png: one image, 512 x 512 px, 8-bit, colour")
  add_test(NAME core_info_neither
           COMMAND sh -c "'$<TARGET_FILE:chutelab>' info '${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.txt'; echo \"exit $?\"")
  set_tests_properties(core_info_neither PROPERTIES PASS_REGULAR_EXPRESSION
    "not a chutelab product \\(HDF5\\), a camera recording or an image.*exit 2")
endif()
