chutelab_test(NAME synth_tests SOURCES scene_renderer_test.cpp dem_render_test.cpp piv_geometry_test.cpp
              DEPS chutelab_synth)
