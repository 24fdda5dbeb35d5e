# Defaults of every parameter of the ihpe_ros nodes (ros2 run ihpe_ros tracker --ros-args
# --params-file config/tracker.yaml). Names, ranges and descriptions: ihpe_ros/ros/tracker_node.py
# (PARAMETERS) and ihpe_ros/ros/gestures_node.py (GESTURE_PARAMETERS).
# '/**/': the nodes' parameters in any namespace (the launch file's namespace argument).
/**/hand_tracker:
  ros__parameters:
    reliable_qos: false          # read-only; false = sensor-data QoS (best effort, keep last)
    queue_depth: 1               # read-only; 1..100
    publish_debug_image: false
    smoothing: false             # One Euro filter on the joints
    smoothing_min_cutoff: 1.0    # Hz, 0.01..30
    smoothing_beta: 0.01         # 1/mm, 0..10
    smoothing_d_cutoff: 1.0      # Hz, 0.01..30
    diagnostics_period: 1.0      # read-only; s, 0.1..60
    log_throttle: 5.0            # s, 0..3600
    min_depth_m: 0.15            # read-only; m, 0.05..5
    max_depth_m: 1.2             # read-only; m, 0.1..10
    refine: true                 # read-only; false = cascade baseline only
    verify_fingers: true         # read-only; false = finger detector thresholds only
    learned_naming: true         # read-only; false = fingers named by Eq. 3 (nearest baseline)
    cascade_starts: 1            # read-only; 1..9 initial palms (5: 4-9 % less error, ~1.3 ms more)
    vote_radius_mm: 10.0         # read-only; mm, 2..50
    max_width: 400               # read-only; 0..4096 columns, wider images decimated (0: never)
    min_focal_px: 120.0          # read-only; px, 0..2000, decimate no further than this focal length
    model_dir: ''                # read-only; '' = models shipped with the package
    depth_unit_mm: 1.0           # read-only; mm per 16UC1 unit: 1 (D400), 0.125 (SR30x), 0.25 (L515)
/**/hand_gestures:
  ros__parameters:
    press_mm: 25.0               # 5..200
    release_mm: 45.0             # 5..300
    min_hold_frames: 2           # 1..100
    min_hold_ms: 60.0            # 0..5000
    zoom_min_frames: 2           # 1..100
    zoom_min_spread_mm: 60.0     # 1..300
    zoom_start_mm: 12.0          # 0..200
    zoom_follow_mm: 12.0         # 0..100
    zoom_grace_frames: 5         # 0..100
    zoom_median_frames: 3        # 1..30
    lost_grace_frames: 2         # 0..30
    max_gap_ms: 500.0            # 10..60000
