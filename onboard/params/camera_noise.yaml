# The measured camera model of the fast camera mode (onboard/sim/camera_model.py), written by
# scripts/measure_camera_model.py from rendered frames; see provenance at the end. Do not edit by hand.
range_edges_m:
- 0.0
- 1.0
- 2.0
- 3.5
- 5.5
- 8.0
- 14.0
angle_edges_deg:
- 0.0
- 12.0
- 24.0
- 90.0
degradations:
  mild:
    p_found:
      outer:
      - - 0.9091
        - 0.9091
        - 0.9091
      - - 0.9091
        - 0.9091
        - 0.9091
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      inner:
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 0.55
        - 0.8182
        - 0.8182
      - - 0.55
        - 0.8182
        - 0.8182
    sigma_px:
      outer:
      - - 0.0606
        - 0.0606
        - 0.0606
      - - 0.0606
        - 0.0606
        - 0.0606
      - - 0.0362
        - 0.0506
        - 0.0506
      - - 0.0364
        - 0.0284
        - 0.0284
      - - 0.0179
        - 0.0192
        - 0.0192
      - - 0.025
        - 0.0313
        - 0.0313
      inner:
      - - 0.0344
        - 0.0234
        - 0.0234
      - - 0.0247
        - 0.0256
        - 0.0256
      - - 0.0348
        - 0.0366
        - 0.0353
      - - 0.0591
        - 0.0511
        - 0.0353
      - - 0.0882
        - 0.1136
        - 0.1136
      - - 0.0882
        - 0.1136
        - 0.1136
    shift_px:
      outer:
      - - 0.0158
        - 0.0158
        - 0.0158
      - - 0.0158
        - 0.0158
        - 0.0158
      - - 0.0086
        - 0.028
        - 0.028
      - - 0.0084
        - 0.0129
        - 0.0129
      - - 0.0053
        - 0.0073
        - 0.0073
      - - 0.007
        - 0.0071
        - 0.0071
      inner:
      - - 0.0085
        - 0.0075
        - 0.0075
      - - 0.006
        - 0.0065
        - 0.0065
      - - 0.014
        - 0.0118
        - 0.0155
      - - 0.1022
        - 0.0815
        - 0.0155
      - - 0.1572
        - 0.1301
        - 0.1301
      - - 0.1572
        - 0.1301
        - 0.1301
    grow_bias_px:
      outer:
      - - 0.1935
        - 0.1935
        - 0.1935
      - - 0.1935
        - 0.1935
        - 0.1935
      - - 0.0557
        - -0.1581
        - -0.1581
      - - -0.0092
        - 0.0047
        - 0.0047
      - - 0.0672
        - 0.0396
        - 0.0396
      - - 0.0206
        - 0.0476
        - 0.0476
      inner:
      - - -0.0331
        - -0.0809
        - -0.0809
      - - -0.0389
        - -0.0547
        - -0.0547
      - - 0.0494
        - 0.0189
        - 0.0057
      - - -0.0446
        - 0.0186
        - 0.0057
      - - -0.136
        - -0.1197
        - -0.1197
      - - -0.136
        - -0.1197
        - -0.1197
    grow_px:
      outer:
      - - 0.6003
        - 0.6003
        - 0.6003
      - - 0.6003
        - 0.6003
        - 0.6003
      - - 0.218
        - 0.3946
        - 0.3946
      - - 0.0964
        - 0.3303
        - 0.3303
      - - 0.0453
        - 0.0777
        - 0.0777
      - - 0.0582
        - 0.0353
        - 0.0353
      inner:
      - - 0.1883
        - 0.1115
        - 0.1115
      - - 0.0265
        - 0.0522
        - 0.0522
      - - 0.0868
        - 0.1031
        - 0.0983
      - - 0.0822
        - 0.0593
        - 0.0983
      - - 0.043
        - 0.0585
        - 0.0585
      - - 0.043
        - 0.0585
        - 0.0585
    detect_ms_by_range:
    - 107.28
    - 122.91
    - 179.88
    - 167.08
    - 113.31
    - 92.28
    counts:
      outer:
        in_view:
        - - 0
          - 0
          - 0
        - - 11
          - 3
          - 0
        - - 21
          - 9
          - 4
        - - 20
          - 11
          - 1
        - - 19
          - 8
          - 4
        - - 9
          - 8
          - 2
        found:
        - - 0
          - 0
          - 0
        - - 10
          - 3
          - 0
        - - 21
          - 9
          - 4
        - - 20
          - 11
          - 1
        - - 19
          - 8
          - 4
        - - 9
          - 8
          - 2
      inner:
        in_view:
        - - 33
          - 16
          - 3
        - - 22
          - 19
          - 4
        - - 24
          - 18
          - 14
        - - 21
          - 13
          - 3
        - - 20
          - 11
          - 5
        - - 3
          - 2
          - 2
        found:
        - - 33
          - 16
          - 3
        - - 22
          - 19
          - 4
        - - 24
          - 18
          - 14
        - - 21
          - 13
          - 3
        - - 11
          - 9
          - 3
        - - 0
          - 1
          - 0
  clean:
    p_found:
      outer:
      - - 0.9286
        - 0.9286
        - 0.9286
      - - 0.9286
        - 0.9286
        - 0.9286
      - - 1.0
        - 0.75
        - 0.75
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      inner:
      - - 1.0
        - 0.9565
        - 0.9565
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 0.5333
        - 0.5385
        - 0.5385
      - - 0.5333
        - 0.5385
        - 0.5385
    sigma_px:
      outer:
      - - 0.0845
        - 0.0845
        - 0.0845
      - - 0.0845
        - 0.0845
        - 0.0845
      - - 0.0469
        - 0.0469
        - 0.0469
      - - 0.0609
        - 0.0379
        - 0.0379
      - - 0.0233
        - 0.0198
        - 0.0198
      - - 0.0481
        - 0.0428
        - 0.0428
      inner:
      - - 0.0203
        - 0.0163
        - 0.0163
      - - 0.032
        - 0.0249
        - 0.0249
      - - 0.0446
        - 0.0582
        - 0.0582
      - - 0.0492
        - 0.0567
        - 0.0567
      - - 0.0624
        - 0.0567
        - 0.0567
      - - 0.0624
        - 0.0567
        - 0.0567
    shift_px:
      outer:
      - - 0.0274
        - 0.0274
        - 0.0274
      - - 0.0274
        - 0.0274
        - 0.0274
      - - 0.0166
        - 0.0166
        - 0.0166
      - - 0.0132
        - 0.0096
        - 0.0096
      - - 0.0061
        - 0.0072
        - 0.0072
      - - 0.0093
        - 0.0069
        - 0.0069
      inner:
      - - 0.0069
        - 0.003
        - 0.003
      - - 0.0088
        - 0.0061
        - 0.0061
      - - 0.008
        - 0.0099
        - 0.0099
      - - 0.0161
        - 0.0131
        - 0.0131
      - - 0.0513
        - 0.0131
        - 0.0131
      - - 0.0513
        - 0.0131
        - 0.0131
    grow_bias_px:
      outer:
      - - 0.3475
        - 0.3475
        - 0.3475
      - - 0.3475
        - 0.3475
        - 0.3475
      - - -0.0091
        - -0.0091
        - -0.0091
      - - -0.021
        - -0.0172
        - -0.0172
      - - 0.0331
        - -0.0576
        - -0.0576
      - - 0.0433
        - 0.0349
        - 0.0349
      inner:
      - - -0.0556
        - -0.0293
        - -0.0293
      - - -0.0638
        - -0.0534
        - -0.0534
      - - 0.0756
        - 0.0815
        - 0.0815
      - - 0.0597
        - 0.0496
        - 0.0496
      - - -0.1127
        - 0.0496
        - 0.0496
      - - -0.1127
        - 0.0496
        - 0.0496
    grow_px:
      outer:
      - - 0.6231
        - 0.6231
        - 0.6231
      - - 0.6231
        - 0.6231
        - 0.6231
      - - 0.203
        - 0.203
        - 0.203
      - - 0.1713
        - 0.1944
        - 0.1944
      - - 0.0461
        - 0.0976
        - 0.0976
      - - 0.0457
        - 0.0385
        - 0.0385
      inner:
      - - 0.102
        - 0.0635
        - 0.0635
      - - 0.0414
        - 0.0867
        - 0.0867
      - - 0.0271
        - 0.0147
        - 0.0147
      - - 0.0251
        - 0.037
        - 0.037
      - - 0.01
        - 0.037
        - 0.037
      - - 0.01
        - 0.037
        - 0.037
    detect_ms_by_range:
    - 106.02
    - 136.92
    - 231.9
    - 202.85
    - 124.08
    - 119.88
    counts:
      outer:
        in_view:
        - - 0
          - 0
          - 0
        - - 14
          - 4
          - 1
        - - 22
          - 8
          - 1
        - - 15
          - 15
          - 4
        - - 15
          - 12
          - 3
        - - 12
          - 8
          - 7
        found:
        - - 0
          - 0
          - 0
        - - 13
          - 4
          - 1
        - - 22
          - 6
          - 1
        - - 15
          - 15
          - 4
        - - 15
          - 12
          - 3
        - - 12
          - 8
          - 7
      inner:
        in_view:
        - - 31
          - 23
          - 6
        - - 31
          - 22
          - 5
        - - 24
          - 11
          - 4
        - - 16
          - 20
          - 6
        - - 15
          - 13
          - 4
        - - 5
          - 4
          - 4
        found:
        - - 31
          - 22
          - 6
        - - 31
          - 22
          - 5
        - - 24
          - 11
          - 4
        - - 16
          - 20
          - 6
        - - 8
          - 7
          - 4
        - - 0
          - 0
          - 1
  random:
    p_found:
      outer:
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      inner:
      - - 1.0
        - 0.9643
        - 0.9643
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 1.0
        - 1.0
        - 1.0
      - - 0.4167
        - 0.7143
        - 0.7143
      - - 0.4167
        - 0.7143
        - 0.7143
    sigma_px:
      outer:
      - - 0.084
        - 0.084
        - 0.084
      - - 0.084
        - 0.084
        - 0.084
      - - 0.0669
        - 0.0673
        - 0.0673
      - - 0.0518
        - 0.0492
        - 0.0492
      - - 0.0405
        - 0.0321
        - 0.0321
      - - 0.046
        - 0.0321
        - 0.0321
      inner:
      - - 0.0703
        - 0.082
        - 0.082
      - - 0.0474
        - 0.0453
        - 0.0453
      - - 0.0585
        - 0.0505
        - 0.0505
      - - 0.1044
        - 0.0962
        - 0.0962
      - - 0.1044
        - 0.1517
        - 0.1517
      - - 0.1044
        - 0.1517
        - 0.1517
    shift_px:
      outer:
      - - 0.024
        - 0.024
        - 0.024
      - - 0.024
        - 0.024
        - 0.024
      - - 0.0316
        - 0.0345
        - 0.0345
      - - 0.0176
        - 0.018
        - 0.018
      - - 0.0122
        - 0.0123
        - 0.0123
      - - 0.0168
        - 0.0123
        - 0.0123
      inner:
      - - 0.0211
        - 0.0263
        - 0.0263
      - - 0.0147
        - 0.012
        - 0.012
      - - 0.0249
        - 0.0248
        - 0.0248
      - - 0.1158
        - 0.1169
        - 0.1169
      - - 0.1158
        - 0.1658
        - 0.1658
      - - 0.1158
        - 0.1658
        - 0.1658
    grow_bias_px:
      outer:
      - - -0.2389
        - -0.2389
        - -0.2389
      - - -0.2389
        - -0.2389
        - -0.2389
      - - -0.0086
        - -0.0119
        - -0.0119
      - - 0.0135
        - -0.0173
        - -0.0173
      - - 0.0649
        - 0.0722
        - 0.0722
      - - 0.075
        - 0.0722
        - 0.0722
      inner:
      - - -0.0025
        - 0.0004
        - 0.0004
      - - -0.0329
        - -0.0388
        - -0.0388
      - - -0.0382
        - -0.0235
        - -0.0235
      - - -0.0806
        - -0.0611
        - -0.0611
      - - -0.0806
        - -0.1581
        - -0.1581
      - - -0.0806
        - -0.1581
        - -0.1581
    grow_px:
      outer:
      - - 0.6397
        - 0.6397
        - 0.6397
      - - 0.6397
        - 0.6397
        - 0.6397
      - - 0.1408
        - 0.2731
        - 0.2731
      - - 0.0697
        - 0.221
        - 0.221
      - - 0.0407
        - 0.045
        - 0.045
      - - 0.074
        - 0.045
        - 0.045
      inner:
      - - 0.1588
        - 0.1276
        - 0.1276
      - - 0.0362
        - 0.086
        - 0.086
      - - 0.0495
        - 0.0974
        - 0.0974
      - - 0.1856
        - 0.1547
        - 0.1547
      - - 0.1856
        - 0.1204
        - 0.1204
      - - 0.1856
        - 0.1204
        - 0.1204
    detect_ms_by_range:
    - 79.09
    - 108.32
    - 125.01
    - 125.32
    - 117.77
    - 88.06
    counts:
      outer:
        in_view:
        - - 0
          - 0
          - 0
        - - 15
          - 3
          - 1
        - - 21
          - 11
          - 2
        - - 16
          - 17
          - 2
        - - 12
          - 12
          - 3
        - - 9
          - 4
          - 1
        found:
        - - 0
          - 0
          - 0
        - - 15
          - 2
          - 1
        - - 21
          - 11
          - 1
        - - 16
          - 17
          - 2
        - - 12
          - 12
          - 3
        - - 9
          - 4
          - 1
      inner:
        in_view:
        - - 37
          - 28
          - 4
        - - 30
          - 22
          - 7
        - - 22
          - 15
          - 7
        - - 16
          - 20
          - 4
        - - 12
          - 14
          - 4
        - - 4
          - 1
          - 0
        found:
        - - 37
          - 27
          - 4
        - - 30
          - 22
          - 7
        - - 22
          - 15
          - 7
        - - 16
          - 20
          - 4
        - - 5
          - 10
          - 4
        - - 0
          - 0
          - 0
provenance:
  written_by: scripts/measure_camera_model.py
  command: scripts/measure_camera_model.py --samples 350 --degradations mild,clean,random --raw-out /tmp/h1s21/raw.json
  software_version: 0.1.0
  pad:
    dictionary: DICT_4X4_50
    board_size_m: 0.8
    markers:
    - id: 16
      role: outer
      size_m: 0.64
      center_m:
      - 0.0
      - 0.0
    - id: 0
      role: inner
      size_m: 0.108
      center_m:
      - 0.0
      - 0.0
    frame: 'pad: origin at the centre, x right, y toward the top of the sheet, z up; metres'
  camera:
    name: realsense_sr305_color
    width: 1280
    height: 720
    K:
    - - 948.839
      - 0.0
      - 639.5
    - - 0.0
      - 948.839
      - 359.5
    - - 0.0
      - 0.0
      - 1.0
    dist:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
  degradations:
  - mild
  - clean
  - random
  samples:
    mild:
      poses: 350
      markers_in_view: 363
      markers_found: 343
    clean:
      poses: 350
      markers_in_view: 385
      markers_found: 356
    random:
      poses: 350
      markers_in_view: 376
      markers_found: 357
  seed: 2026
  min_count: 8
  frame_period_s: 0.04
  rules: 'p_found and sigma_px per marker role on range_edges_m x angle_edges_deg; range: camera to pad centre (m); view angle:
    pad normal to line of sight (deg); sigma_px: 1.4826 x median absolute corner error per coordinate (px); a bin under min_count
    markers takes its nearest good bin'
  pose_error_check_m:
    mild:
      0-1:
        poses: 52
        rendered_found: 52
        rendered_median_m: 0.0005
        model_poses: 66
        model_found: 66
        model_median_m: 0.0008
      1-2:
        poses: 45
        rendered_found: 45
        rendered_median_m: 0.0014
        model_poses: 54
        model_found: 54
        model_median_m: 0.0013
      2-3.5:
        poses: 56
        rendered_found: 56
        rendered_median_m: 0.0035
        model_poses: 39
        model_found: 39
        model_median_m: 0.0037
      3.5-5.5:
        poses: 37
        rendered_found: 37
        rendered_median_m: 0.005
        model_poses: 43
        model_found: 43
        model_median_m: 0.0035
      5.5-8:
        poses: 36
        rendered_found: 36
        rendered_median_m: 0.008
        model_poses: 36
        model_found: 35
        model_median_m: 0.008
      8-14:
        poses: 20
        rendered_found: 20
        rendered_median_m: 0.0096
        model_poses: 17
        model_found: 16
        model_median_m: 0.0091
    clean:
      0-1:
        poses: 60
        rendered_found: 59
        rendered_median_m: 0.0004
        model_poses: 59
        model_found: 58
        model_median_m: 0.0004
      1-2:
        poses: 58
        rendered_found: 58
        rendered_median_m: 0.0023
        model_poses: 48
        model_found: 48
        model_median_m: 0.0016
      2-3.5:
        poses: 39
        rendered_found: 39
        rendered_median_m: 0.0031
        model_poses: 46
        model_found: 46
        model_median_m: 0.0032
      3.5-5.5:
        poses: 42
        rendered_found: 42
        rendered_median_m: 0.0063
        model_poses: 45
        model_found: 45
        model_median_m: 0.004
      5.5-8:
        poses: 32
        rendered_found: 32
        rendered_median_m: 0.007
        model_poses: 31
        model_found: 30
        model_median_m: 0.0069
      8-14:
        poses: 28
        rendered_found: 27
        rendered_median_m: 0.009
        model_poses: 26
        model_found: 26
        model_median_m: 0.0123
    random:
      0-1:
        poses: 69
        rendered_found: 68
        rendered_median_m: 0.0005
        model_poses: 80
        model_found: 80
        model_median_m: 0.0005
      1-2:
        poses: 59
        rendered_found: 59
        rendered_median_m: 0.0013
        model_poses: 44
        model_found: 44
        model_median_m: 0.0012
      2-3.5:
        poses: 44
        rendered_found: 44
        rendered_median_m: 0.0021
        model_poses: 52
        model_found: 52
        model_median_m: 0.0017
      3.5-5.5:
        poses: 40
        rendered_found: 40
        rendered_median_m: 0.0056
        model_poses: 35
        model_found: 35
        model_median_m: 0.0053
      5.5-8:
        poses: 30
        rendered_found: 30
        rendered_median_m: 0.009
        model_poses: 31
        model_found: 30
        model_median_m: 0.0055
      8-14:
        poses: 14
        rendered_found: 14
        rendered_median_m: 0.0129
        model_poses: 22
        model_found: 22
        model_median_m: 0.0156
  wall_s: 784.0
