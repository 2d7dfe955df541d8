# dot plate rendered by chutelab render plates
rows: 21
cols: 21
pitch_m: 0.005
dot_diameter_m: 0.0012
polarity: dark
reference: {row: 0, col: 0, X: -0.05, Y: -0.05}
markers:
  - {row: 10, col: 10, diameter_m: 0.0024}
  - {row: 10, col: 12, diameter_m: 0.0024}
