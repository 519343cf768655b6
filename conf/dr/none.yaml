# No-DR: every world the nominal ξ = [1, 1, 1, 1]; physical DR and pushes stay on (spatial.yaml), as in the paper's
# No-DR baseline.
defaults:
  - spatial
  - _self_
mode: none
