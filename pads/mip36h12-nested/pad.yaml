# A nested pad of another design than the project's, described only by this layout file (issue 18):
# a 6x6-bit outer marker of DICT_ARUCO_MIP_36H12 whose four central data cells are white, with an inner
# marker of 0.18 of its size on them. bench_vision and tests/test_vision_nested.py fly it beside the
# project's own pad.
dictionary: DICT_ARUCO_MIP_36H12
board_size_m: 0.8
markers:
  - {id: 15, role: outer, size_m: 0.64, center_m: [0.0, 0.0]}
  - {id: 0, role: inner, size_m: 0.1152, center_m: [0.0, 0.0]}
