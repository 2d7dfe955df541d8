# `chutelab ptv` on coloured-bead recordings (beads/ here, and paper/make_beads): tracer beads
# found by colour, each 3-D point a sphere centre fitted to the tracers' outlines. The bed rises
# above the highest dot plate (30 mm; the paper's 16 rpm bed heaps to the rim, 35 mm), so the
# epipolar search reaches 6 mm beyond the plates.
ptv:
  beads: {enabled: true, diameter_m: 0.003}
  correspondence: {volume_margin_m: 0.006}
  tracking: {dt_s: 0.0005, min_length_frames: 5}
