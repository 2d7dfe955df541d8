// Rendering options shared by the synth tests: flat white beads, no wall, no highlights, so a
// bead's pixels are its exact projected disc.
#pragma once

#include "chutelab/synth/scene_renderer.h"

namespace chutelab::synth {

inline SceneRenderOptions PlainRenderOptions() {
  SceneRenderOptions options;
  options.wall.enabled = false;
  options.specular = 0;
  options.ambient = 1.0;
  options.diffuse = 0;
  options.bead_albedo = 1.0f;
  options.supersample = 4;
  return options;
}

}  // namespace chutelab::synth
